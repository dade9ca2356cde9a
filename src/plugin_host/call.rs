//! Calling plugins through the C ABI and validating what they return (part of the plugin
//! host, METHOD.md §6–7): finite coordinates inside the plate's bounding box plus a
//! tolerance, at least two points per curve, and a complete permutation.

use std::ffi::{c_char, CString};

use shrink_morph_plugin_api::{
    CurvesOutput, Ordering, OrderingInput, OrderingOutput, PluginDescriptor, TrajectoryInput,
    STATUS_OK,
};

use super::errors::InvalidOutput;
use super::load::c_string;
use super::PluginInfo;
use crate::{Error, Result};

/// One layer to turn into curves, as the pipeline has it.
#[derive(Debug, Clone, Copy)]
pub struct TrajectoryRequest<'a> {
    /// Flat plate vertex positions, mm.
    pub plate_vertices: &'a [[f64; 2]],
    /// Plate triangles, 0-based, counter-clockwise.
    pub faces: &'a [[usize; 3]],
    /// Line-field angle of this layer per vertex, radians (θ and θ + π are the same).
    pub field_angle_rad: &'a [f64],
    /// Distance between curves (nozzle width), mm.
    pub spacing_mm: f64,
    /// Layer number, 1 = bottom.
    pub layer_index: u32,
    /// Number of layers.
    pub layer_count: u32,
    /// Thickness of one layer, mm.
    pub layer_height_mm: f64,
    /// Height of the top of this layer, mm.
    pub layer_z_mm: f64,
    /// `key=value` options for the plugin.
    pub options: &'a str,
    /// Seed for the plugin's randomness.
    pub seed: u64,
}

/// A trajectory plugin ready to be called, from any thread.
#[derive(Debug, Clone)]
pub struct TrajectoryPlugin {
    info: PluginInfo,
    descriptor: &'static PluginDescriptor,
}

/// An ordering plugin ready to be called, from any thread.
#[derive(Debug, Clone)]
pub struct OrderingPlugin {
    info: PluginInfo,
    descriptor: &'static PluginDescriptor,
}

/// The options string as C needs it (usage error if it holds a NUL).
fn options_c_string(options: &str) -> Result<CString> {
    CString::new(options).map_err(|_| Error::usage("plugin options contain a NUL character"))
}

/// Takes the plugin's error message (if any) and frees it through the plugin.
fn take_error(descriptor: &PluginDescriptor, message: *mut c_char) -> String {
    // SAFETY: set by the plugin as a NUL-terminated string, or left null.
    let text = unsafe { c_string(message) };
    if !message.is_null() {
        if let Some(free_error) = descriptor.free_error {
            // SAFETY: handed back once, unchanged, to the plugin that allocated it.
            unsafe { free_error(message) };
        }
    }
    text.unwrap_or_else(|| "no error message".to_string())
}

/// Largest number of points or curves accepted from a plugin: far beyond any real layer,
/// and a guard against garbage lengths.
const MAX_ITEMS: usize = 1 << 32;

impl TrajectoryPlugin {
    pub(super) fn new(info: PluginInfo, descriptor: &'static PluginDescriptor) -> Self {
        TrajectoryPlugin { info, descriptor }
    }

    /// What the descriptor says about the plugin.
    pub fn info(&self) -> &PluginInfo {
        &self.info
    }

    fn stage(&self) -> String {
        format!("trajectory plugin `{}`", self.info.name)
    }

    /// Whether the plugin traces every layer of a plate in one call
    /// ([`TrajectoryPlugin::generate_layers`]), rather than layer by layer.
    pub fn traces_layers_together(&self) -> bool {
        self.descriptor.generate_layers.is_some()
    }

    /// Runs the plugin on one layer and returns its validated curves. A failing plugin or an
    /// invalid result is a computation error (exit 1) naming the plugin.
    pub fn generate(&self, request: &TrajectoryRequest<'_>) -> Result<Vec<Vec<[f64; 2]>>> {
        let stage = self.stage();
        let plate = PlateInput::new(request, &stage)?;
        let input = plate.input(request);
        let mut output = CurvesOutput::empty();
        let mut error: *mut c_char = std::ptr::null_mut();
        let generate = self.descriptor.generate.expect("checked when loaded");
        // SAFETY: input arrays live until after the call; output and error are writable.
        let status = unsafe { generate(&input, &mut output, &mut error) };
        if status != STATUS_OK {
            let message = take_error(self.descriptor, error);
            return Err(Error::computation(stage, format!("failed: {message}")));
        }
        self.take_curves(&mut output, request)
    }

    /// Runs the plugin on every layer of one plate (`requests` share the plate, spacing and
    /// options, bottom layer first) and returns each layer's validated curves, in order: in
    /// one call when the plugin has the entry point for it, else layer by layer. Errors as
    /// [`TrajectoryPlugin::generate`], and when the requests do not share one plate.
    pub fn generate_layers(
        &self,
        requests: &[TrajectoryRequest<'_>],
    ) -> Result<Vec<Vec<Vec<[f64; 2]>>>> {
        let (Some(generate_layers), Some(first)) =
            (self.descriptor.generate_layers, requests.first())
        else {
            return requests.iter().map(|r| self.generate(r)).collect();
        };
        let stage = self.stage();
        let same_plate = requests.iter().all(|r| {
            r.plate_vertices == first.plate_vertices
                && r.faces == first.faces
                && r.spacing_mm.to_bits() == first.spacing_mm.to_bits()
                && r.options == first.options
        });
        if !same_plate {
            return Err(Error::computation(
                stage,
                "the layers given together do not share one plate, spacing and options",
            ));
        }
        let plate = PlateInput::new(first, &stage)?;
        for request in requests {
            plate.check_field(request, &stage)?;
        }
        let inputs: Vec<TrajectoryInput> = requests.iter().map(|r| plate.input(r)).collect();
        let mut outputs = vec![CurvesOutput::empty(); requests.len()];
        let mut error: *mut c_char = std::ptr::null_mut();
        // SAFETY: the inputs' arrays live until after the call; `outputs` holds one writable
        // output per input, `error` is writable.
        let status = unsafe {
            generate_layers(
                inputs.as_ptr(),
                inputs.len(),
                outputs.as_mut_ptr(),
                &mut error,
            )
        };
        if status != STATUS_OK {
            let message = take_error(self.descriptor, error);
            return Err(Error::computation(stage, format!("failed: {message}")));
        }
        // Every output is taken (and freed) before the first invalid one is reported.
        let taken: Vec<Result<Vec<Vec<[f64; 2]>>>> = outputs
            .iter_mut()
            .zip(requests)
            .map(|(output, request)| self.take_curves(output, request))
            .collect();
        taken.into_iter().collect()
    }

    /// Copies and frees one output the plugin filled for `request`, then validates it.
    fn take_curves(
        &self,
        output: &mut CurvesOutput,
        request: &TrajectoryRequest<'_>,
    ) -> Result<Vec<Vec<[f64; 2]>>> {
        let stage = self.stage();
        let copied = copy_curves(output);
        let free_curves = self.descriptor.free_curves.expect("checked when loaded");
        // SAFETY: the output the plugin filled, handed back once and unchanged.
        unsafe { free_curves(output) };
        let curves = copied.map_err(|m| Error::computation(&stage, m.to_string()))?;
        check_inside_plate(&curves, request.plate_vertices, request.spacing_mm)
            .map_err(|m| Error::computation(&stage, m.to_string()))?;
        Ok(curves)
    }
}

/// A request's plate in the ABI's layout: checked indices, interleaved coordinates and the
/// options as a C string.
struct PlateInput {
    faces_u32: Vec<u32>,
    vertices_xy: Vec<f64>,
    options: CString,
}

impl PlateInput {
    /// Checks `request`'s field length and face indices and converts its plate.
    fn new(request: &TrajectoryRequest<'_>, stage: &str) -> Result<Self> {
        let n = request.plate_vertices.len();
        let mut faces_u32 = Vec::with_capacity(3 * request.faces.len());
        for face in request.faces {
            for &v in face {
                if v >= n || v > u32::MAX as usize {
                    return Err(Error::computation(
                        stage,
                        format!("a face refers to vertex {v} of {n}"),
                    ));
                }
                faces_u32.push(v as u32);
            }
        }
        let plate = PlateInput {
            faces_u32,
            vertices_xy: request.plate_vertices.iter().flatten().copied().collect(),
            options: options_c_string(request.options)?,
        };
        plate.check_field(request, stage)?;
        Ok(plate)
    }

    /// An error unless `request` has one field angle per plate vertex.
    fn check_field(&self, request: &TrajectoryRequest<'_>, stage: &str) -> Result<()> {
        let n = self.vertices_xy.len() / 2;
        if request.field_angle_rad.len() != n {
            return Err(Error::computation(
                stage,
                format!(
                    "{} field angles given for {n} plate vertices",
                    request.field_angle_rad.len()
                ),
            ));
        }
        Ok(())
    }

    /// The ABI input of `request`'s layer on this plate, borrowing both.
    fn input(&self, request: &TrajectoryRequest<'_>) -> TrajectoryInput {
        TrajectoryInput {
            vertex_count: self.vertices_xy.len() / 2,
            vertices_xy: self.vertices_xy.as_ptr(),
            face_count: self.faces_u32.len() / 3,
            faces: self.faces_u32.as_ptr(),
            field_angle_rad: request.field_angle_rad.as_ptr(),
            spacing_mm: request.spacing_mm,
            layer_index: request.layer_index,
            layer_count: request.layer_count,
            layer_height_mm: request.layer_height_mm,
            layer_z_mm: request.layer_z_mm,
            options: self.options.as_ptr(),
            seed: request.seed,
        }
    }
}

/// Copies the plugin's curves after checking their layout and finiteness.
fn copy_curves(output: &CurvesOutput) -> std::result::Result<Vec<Vec<[f64; 2]>>, InvalidOutput> {
    let (curves, points) = (output.curve_count, output.point_count);
    if curves > MAX_ITEMS || points > MAX_ITEMS {
        return Err(InvalidOutput::ImplausibleSize { curves, points });
    }
    if curves == 0 {
        return Ok(Vec::new());
    }
    if output.offsets.is_null() || output.points_xy.is_null() {
        return Err(InvalidOutput::NullCurveArrays);
    }
    // SAFETY: the ABI gives `offsets` curve_count + 1 entries and `points_xy` 2 * point_count.
    let (offsets, xy) = unsafe {
        (
            std::slice::from_raw_parts(output.offsets, curves + 1),
            std::slice::from_raw_parts(output.points_xy, 2 * points),
        )
    };
    if offsets[0] != 0 || offsets[curves] != points {
        return Err(InvalidOutput::OffsetRange {
            first: offsets[0],
            last: offsets[curves],
            points,
        });
    }
    let mut result = Vec::with_capacity(curves);
    for i in 0..curves {
        let (a, b) = (offsets[i], offsets[i + 1]);
        if b < a + 2 || b > points {
            return Err(InvalidOutput::ShortCurve {
                curve: i,
                start: a,
                end: b,
            });
        }
        let curve: Vec<[f64; 2]> = (a..b).map(|k| [xy[2 * k], xy[2 * k + 1]]).collect();
        if let Some(k) = curve
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(InvalidOutput::NonFinite {
                curve: i,
                point: k,
                xy: curve[k],
            });
        }
        result.push(curve);
    }
    Ok(result)
}

/// Every point must lie in the plate's bounding box grown by a tolerance: the larger of the
/// spacing and 0.1 % of the box diagonal.
fn check_inside_plate(
    curves: &[Vec<[f64; 2]>],
    plate_vertices: &[[f64; 2]],
    spacing_mm: f64,
) -> std::result::Result<(), InvalidOutput> {
    if curves.is_empty() {
        return Ok(());
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in plate_vertices {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let diagonal = (hi[0] - lo[0]).hypot(hi[1] - lo[1]);
    let spacing = if spacing_mm.is_finite() {
        spacing_mm.abs()
    } else {
        0.0
    };
    let tolerance_mm = spacing.max(1e-3 * diagonal);
    for (i, curve) in curves.iter().enumerate() {
        for (k, p) in curve.iter().enumerate() {
            let outside =
                (0..2).any(|a| p[a] < lo[a] - tolerance_mm || p[a] > hi[a] + tolerance_mm);
            if outside {
                return Err(InvalidOutput::OutsidePlate {
                    curve: i,
                    point: k,
                    xy: *p,
                    low: lo,
                    high: hi,
                });
            }
        }
    }
    Ok(())
}

impl OrderingPlugin {
    pub(super) fn new(info: PluginInfo, descriptor: &'static PluginDescriptor) -> Self {
        OrderingPlugin { info, descriptor }
    }

    /// What the descriptor says about the plugin.
    pub fn info(&self) -> &PluginInfo {
        &self.info
    }

    /// Chooses the print order and directions of `curves` starting from `start` (mm), and
    /// validates the permutation. A failing plugin or an invalid result is a computation
    /// error (exit 1) naming the plugin.
    pub fn order(
        &self,
        curves: &[Vec<[f64; 2]>],
        start: [f64; 2],
        options: &str,
        seed: u64,
    ) -> Result<Ordering> {
        let stage = format!("ordering plugin `{}`", self.info.name);
        let mut offsets = Vec::with_capacity(curves.len() + 1);
        let mut points_xy = Vec::new();
        offsets.push(0usize);
        for (i, curve) in curves.iter().enumerate() {
            if curve.is_empty() {
                return Err(Error::computation(
                    &stage,
                    format!("curve {i} has no point"),
                ));
            }
            points_xy.extend(curve.iter().flatten());
            offsets.push(points_xy.len() / 2);
        }
        let options = options_c_string(options)?;
        let input = OrderingInput {
            curve_count: curves.len(),
            offsets: offsets.as_ptr(),
            point_count: points_xy.len() / 2,
            points_xy: points_xy.as_ptr(),
            start_xy: start,
            options: options.as_ptr(),
            seed,
        };
        let mut output = OrderingOutput::empty();
        let mut error: *mut c_char = std::ptr::null_mut();
        let order = self.descriptor.order.expect("checked when loaded");
        // SAFETY: input arrays live until after the call; output and error are writable.
        let status = unsafe { order(&input, &mut output, &mut error) };
        if status != STATUS_OK {
            let message = take_error(self.descriptor, error);
            return Err(Error::computation(stage, format!("failed: {message}")));
        }
        let copied = copy_ordering(&output, curves.len());
        let free_ordering = self.descriptor.free_ordering.expect("checked when loaded");
        // SAFETY: the output the plugin filled, handed back once and unchanged.
        unsafe { free_ordering(&mut output) };
        copied.map_err(|m| Error::computation(stage, m.to_string()))
    }
}

/// Copies the plugin's ordering after checking it is a complete permutation.
fn copy_ordering(
    output: &OrderingOutput,
    n: usize,
) -> std::result::Result<Ordering, InvalidOutput> {
    if output.count != n {
        return Err(InvalidOutput::OrderLength {
            returned: output.count,
            expected: n,
        });
    }
    if n == 0 {
        return Ok(Ordering::default());
    }
    if output.order.is_null() || output.reversed.is_null() {
        return Err(InvalidOutput::NullOrderArrays);
    }
    // SAFETY: the ABI gives both arrays `count` entries.
    let (order, reversed) = unsafe {
        (
            std::slice::from_raw_parts(output.order, n),
            std::slice::from_raw_parts(output.reversed, n),
        )
    };
    let mut seen = vec![false; n];
    for (k, &c) in order.iter().enumerate() {
        if c >= n {
            return Err(InvalidOutput::NotACurve {
                position: k,
                curve: c,
                count: n,
            });
        }
        if std::mem::replace(&mut seen[c], true) {
            return Err(InvalidOutput::Repeated {
                curve: c,
                position: k,
            });
        }
    }
    if let Some(c) = reversed.iter().position(|&r| r > 1) {
        return Err(InvalidOutput::ReversalFlag {
            flag: reversed[c],
            curve: c,
        });
    }
    Ok(Ordering {
        order: order.to_vec(),
        reversed: reversed.iter().map(|&r| r == 1).collect(),
    })
}

/// The curves in print order, each pointing in its print direction.
pub fn apply_ordering(curves: &[Vec<[f64; 2]>], ordering: &Ordering) -> Vec<Vec<[f64; 2]>> {
    ordering
        .order
        .iter()
        .map(|&c| {
            let mut curve = curves[c].clone();
            if ordering.reversed[c] {
                curve.reverse();
            }
            curve
        })
        .collect()
}
