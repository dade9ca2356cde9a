//! The `stripes` trajectory plugin (the default) over the plugin ABI: one layer per
//! `generate` call, or every layer of a plate in one `generate_layers` call, which refines the
//! plate and analyses its system once for all layers and solves the layers side by side.
//!
//! Options: `max_edge_spacings` (coarsest edge in spacings, default 4), `max_turn_deg`
//! (refine where the field turns more than this across an edge, default 3).

use crate::{stripe_curves, stripe_layers_from_scratch, AngleField, StripeOptions, StripeRequest};
use shrink_morph_plugin_api::{Options, PluginError, TrajectoryRequest};

shrink_morph_plugin_api::trajectory_plugin! {
    name: "stripes",
    version: "0.1.0",
    description: "stripe patterns following the layer's field; options max_edge_spacings, max_turn_deg",
    generate: generate,
    generate_layers: generate_layers,
}

/// Option keys the plugin accepts.
pub const OPTION_KEYS: &[&str] = &["max_edge_spacings", "max_turn_deg"];

/// The solver settings of `options`.
fn stripe_options(options: &str) -> Result<StripeOptions, PluginError> {
    let options = Options::parse(options, OPTION_KEYS)?;
    let mut stripe_options = StripeOptions::default();
    if let Some(v) = options.f64("max_edge_spacings")? {
        stripe_options.max_edge_spacings = v;
    }
    if let Some(v) = options.f64("max_turn_deg")? {
        stripe_options.max_turn_deg = v;
    }
    Ok(stripe_options)
}

/// The plate's faces with `usize` indices.
fn faces_of(request: &TrajectoryRequest<'_>) -> Vec<[usize; 3]> {
    request
        .faces
        .iter()
        .map(|f| f.map(|i| i as usize))
        .collect()
}

/// Generates one layer's curves.
pub fn generate(request: &TrajectoryRequest<'_>) -> Result<Vec<Vec<[f64; 2]>>, PluginError> {
    let result = stripe_curves(&StripeRequest {
        vertices: request.vertices,
        faces: &faces_of(request),
        field: AngleField::PerVertex(request.field_angle_rad),
        spacing_mm: request.spacing_mm,
        warm_start: None,
        options: stripe_options(request.options)?,
    })?;
    Ok(result.curves)
}

/// Generates the curves of every layer of one plate (the ABI guarantees the requests share
/// the plate, spacing and options), on one refinement for all of them. Every layer starts
/// from scratch: started from a neighbouring layer's solution, the inverse iteration stops
/// (its Rayleigh quotient settled) while the curves still lean towards that layer's
/// direction, which evens out the layers' turn through the thickness and lands the printed
/// plate farther from the target (docs/method.md, "Paths that print the field").
pub fn generate_layers(
    requests: &[TrajectoryRequest<'_>],
) -> Result<Vec<Vec<Vec<[f64; 2]>>>, PluginError> {
    let Some(first) = requests.first() else {
        return Ok(Vec::new());
    };
    let fields: Vec<AngleField> = requests
        .iter()
        .map(|r| AngleField::PerVertex(r.field_angle_rad))
        .collect();
    let results = stripe_layers_from_scratch(
        first.vertices,
        &faces_of(first),
        &fields,
        first.spacing_mm,
        stripe_options(first.options)?,
    )?;
    Ok(results.into_iter().map(|r| r.curves).collect())
}
