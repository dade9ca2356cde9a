//! The `stripes` trajectory plugin (the default) over the plugin ABI: one layer per call,
//! stripe patterns on the plate with the layer's line field.
//!
//! Options: `max_edge_spacings` (coarsest edge in spacings, default 4), `max_turn_deg`
//! (refine where the field turns more than this across an edge, default 3).

use crate::{stripe_curves, AngleField, StripeOptions, StripeRequest};
use shrink_morph_plugin_api::{Options, PluginError, TrajectoryRequest};

shrink_morph_plugin_api::trajectory_plugin! {
    name: "stripes",
    version: "0.1.0",
    description: "stripe patterns following the layer's field; options max_edge_spacings, max_turn_deg",
    generate: generate,
}

/// Option keys the plugin accepts.
pub const OPTION_KEYS: &[&str] = &["max_edge_spacings", "max_turn_deg"];

/// Generates one layer's curves.
pub fn generate(request: &TrajectoryRequest<'_>) -> Result<Vec<Vec<[f64; 2]>>, PluginError> {
    let options = Options::parse(request.options, OPTION_KEYS)?;
    let mut stripe_options = StripeOptions::default();
    if let Some(v) = options.f64("max_edge_spacings")? {
        stripe_options.max_edge_spacings = v;
    }
    if let Some(v) = options.f64("max_turn_deg")? {
        stripe_options.max_turn_deg = v;
    }
    let faces: Vec<[usize; 3]> = request
        .faces
        .iter()
        .map(|f| f.map(|i| i as usize))
        .collect();
    let result = stripe_curves(&StripeRequest {
        vertices: request.vertices,
        faces: &faces,
        field: AngleField::PerVertex(request.field_angle_rad),
        spacing_mm: request.spacing_mm,
        warm_start: None,
        options: stripe_options,
    })?;
    Ok(result.curves)
}
