//! `stripes`, the default trajectory plugin of shrink-morph (METHOD.md §6): for each layer's
//! line field θ_k on the flat plate it returns evenly spaced curves that follow the field,
//! using Stripe Patterns (Knöppel, Crane, Pinkall, Schröder 2015).
//!
//! Pipeline per layer: refine the plate where needed ([`StripeOptions`]), build the
//! line-field 1-form with frequency 1/spacing, find the smallest eigenvector of the stripe
//! energy against the mass matrix by inverse power iteration (one sparse Cholesky per layer
//! on a symbolic factorization shared by all layers, warm-started from the previous layer),
//! extract the isolines of its phase at multiples of 2π per triangle, chain them and simplify
//! them by Ramer–Douglas–Peucker.
//!
//! Resolution: stripes are linear inside a triangle, so a triangle holds several of them as
//! long as the phase is integrated along the edges (the 1-form, with the field angle linear
//! along each edge) rather than interpolated. The reference refines until every edge is
//! below the spacing (≈113 000 triangles for a 100 mm disc at 0.4 mm); we refine to edges of
//! at most 4 × spacing (1.6 mm, up to four stripes per triangle) and, locally, down to one
//! spacing wherever the field turns by more than 3° across an edge (near singularities and
//! where the field bends). On 100 mm plates that is 14 000–27 000 triangles, and every
//! synthetic case of `examples/stripes_bench.rs` (uniform, concentric, radial, smooth,
//! layered θ1 ± θ2/2) meets the quality targets; coarser (5 × spacing) starts to exceed 1 %
//! overlap, finer (2–3 × spacing) costs 2–4× the time for a few tenths of a degree.
//! Two further choices keep quality up at that resolution: an alignment-weighted
//! (anisotropic) energy, see [`StripeOptions::alignment_weight`], and shortening the
//! stripes that end at forks, see [`StripeOptions::fork_trim_spacings`].
//!
//! This crate is plain Rust: the plugin ABI wrapper calls [`StripeSolver`] or
//! [`stripe_curves`]; [`layer_quality`] measures a layer's curves, [`layer_svg`] draws one.

mod error;
pub mod field;
mod isolines;
mod mesh;
pub mod plugin;
pub mod quality;
mod solve;
mod spatial;
pub mod svg;
pub mod synthetic;

use std::time::Instant;

use rayon::prelude::*;

pub use error::StripeError;
pub use field::{layer_angle, line_angle_difference, vertex_angles_from_face_angles, AngleField};
pub use isolines::{polyline_length, simplify_polyline};
pub use quality::{layer_quality, Quality};
pub use svg::layer_svg;

use mesh::{refine, validate_plate, PlateMesh, RefineCriteria};
use solve::{one_form, IterationLimits, SpanningForest, StripeSystem, Workspace};

/// Tuning of the stripe solver. `Default` gives the documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct StripeOptions {
    /// Longest edge after refinement, as a multiple of the spacing (default 4).
    pub max_edge_spacings: f64,
    /// Refine edges across which the field turns by more than this (degrees, default 3)...
    pub max_turn_deg: f64,
    /// ...down to this edge length, as a multiple of the spacing (default 1).
    pub min_edge_spacings: f64,
    /// Most inverse iterations per layer (default 30).
    pub max_iterations: usize,
    /// Stop iterating when the Rayleigh quotient changes by less than this, relative
    /// (default 1e-4)...
    pub tolerance: f64,
    /// ...plus this fraction of ν² = (2π/spacing)², the energy of a phase gradient off by
    /// √(this) of ν (default 1e-5: 0.3 %). The iteration starts from a phase that follows
    /// the field exactly along a spanning tree and trades that alignment for even spacing:
    /// a larger value stops sooner, nearer the field (figures in docs/method.md, "The
    /// stripes' stopping rule").
    pub energy_tolerance: f64,
    /// How much more a phase drift along the stripes (misalignment) costs than one across
    /// them (uneven spacing), as a ratio of derivative weights; 1 is the isotropic energy of
    /// the paper (default 2).
    pub alignment_weight: f64,
    /// Ramer–Douglas–Peucker tolerance in mm (default 0.01).
    pub simplify_tolerance_mm: f64,
    /// A stripe ending inside the plate (at a fork, beside its two neighbours) is shortened
    /// by this many spacings so the nozzle does not deposit twice there (default 1).
    pub fork_trim_spacings: f64,
    /// Curves shorter than this many spacings are dropped (default 1).
    pub min_curve_spacings: f64,
}

impl Default for StripeOptions {
    fn default() -> Self {
        StripeOptions {
            max_edge_spacings: 4.0,
            max_turn_deg: 3.0,
            min_edge_spacings: 1.0,
            max_iterations: 30,
            tolerance: 1e-4,
            energy_tolerance: 1e-5,
            alignment_weight: 2.0,
            simplify_tolerance_mm: 0.01,
            fork_trim_spacings: 1.0,
            min_curve_spacings: 1.0,
        }
    }
}

/// One layer's request: the plate, its field and the spacing.
#[derive(Debug, Clone)]
pub struct StripeRequest<'a> {
    /// Plate vertex positions, mm.
    pub vertices: &'a [[f64; 2]],
    /// Plate triangles.
    pub faces: &'a [[usize; 3]],
    /// The layer's line field (θ ≡ θ + π), per vertex or per face.
    pub field: AngleField<'a>,
    /// Distance between neighbouring curves (the nozzle width), mm.
    pub spacing_mm: f64,
    /// The previous layer's [`StripeResult::solution`] on the same plate, if any. Ignored
    /// (and reported in the stats) when it does not fit this layer's refined plate.
    pub warm_start: Option<&'a [f64]>,
    /// Solver tuning.
    pub options: StripeOptions,
}

/// Counts and timings of one layer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StripeStats {
    /// Vertices of the refined plate the stripes were computed on.
    pub refined_vertices: usize,
    /// Faces of the refined plate.
    pub refined_faces: usize,
    /// Inverse iterations done.
    pub iterations: usize,
    /// Final Rayleigh quotient of the stripe energy, mm⁻² (0 for a curl-free field).
    pub eigenvalue: f64,
    /// Faces around a zero of the solution (stripe forks or ends).
    pub zero_faces: usize,
    /// Faces where the line field is singular.
    pub field_singular_faces: usize,
    /// True when the iteration started from a previous layer's solution.
    pub warm_started: bool,
    /// Seconds spent refining and setting up the system (0 when reused).
    pub setup_seconds: f64,
    /// Seconds spent in the eigen-solve.
    pub solve_seconds: f64,
    /// Seconds spent extracting, chaining and simplifying curves.
    pub extract_seconds: f64,
}

/// One layer's curves.
#[derive(Debug, Clone)]
pub struct StripeResult {
    /// Polylines in plate coordinates (mm); closed curves repeat their first point.
    pub curves: Vec<Vec<[f64; 2]>>,
    /// The stripe solution ψ on the refined plate, to warm-start the next layer.
    pub solution: Vec<f64>,
    /// Counts and timings.
    pub stats: StripeStats,
}

/// A plate prepared for stripes: refined once, with its sparse pattern and symbolic
/// factorization; solves layer after layer, each warm-started from the previous one.
pub struct StripeSolver {
    mesh: PlateMesh,
    /// For each refined vertex beyond the input ones, the two vertices it is the midpoint of.
    parents: Vec<[usize; 2]>,
    input_vertices: usize,
    input_faces: Vec<[usize; 3]>,
    input_positions: Vec<[f64; 2]>,
    system: StripeSystem,
    forest: SpanningForest,
    spacing_mm: f64,
    options: StripeOptions,
    previous: Option<Vec<f64>>,
    setup_seconds: f64,
}

impl StripeSolver {
    /// Prepares `vertices`/`faces` for stripes `spacing_mm` apart. `refinement_fields` (per
    /// vertex or face) are the layers' fields or a representative subset: the plate is
    /// refined wherever any of them turns quickly, so every layer shares one refined plate.
    pub fn new(
        vertices: &[[f64; 2]],
        faces: &[[usize; 3]],
        spacing_mm: f64,
        refinement_fields: &[AngleField<'_>],
        options: StripeOptions,
    ) -> Result<Self, StripeError> {
        let start = Instant::now();
        validate_plate(vertices, faces)?;
        check_options(spacing_mm, &options)?;
        let mut fields = Vec::with_capacity(refinement_fields.len());
        for f in refinement_fields {
            fields.push(field::vertex_angles(vertices, faces, *f)?);
        }
        let mesh = PlateMesh::new(vertices.to_vec(), faces.to_vec())?;
        let criteria = RefineCriteria {
            max_edge_mm: options.max_edge_spacings * spacing_mm,
            max_turn_rad: options.max_turn_deg.to_radians(),
            min_edge_mm: options.min_edge_spacings * spacing_mm,
        };
        let (mesh, parents) = refine(mesh, fields, criteria)?;
        let system = StripeSystem::new(&mesh)?;
        let forest = SpanningForest::new(&mesh);
        Ok(StripeSolver {
            forest,
            mesh,
            parents,
            input_vertices: vertices.len(),
            input_faces: faces.to_vec(),
            input_positions: vertices.to_vec(),
            system,
            spacing_mm,
            options,
            previous: None,
            setup_seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// Vertices and faces of the refined plate.
    pub fn refined_plate(&self) -> (&[[f64; 2]], &[[usize; 3]]) {
        (&self.mesh.positions, &self.mesh.faces)
    }

    /// Starts the next layer from `solution` (a previous [`StripeResult::solution`] of this
    /// solver), or from scratch with `None`.
    pub fn set_warm_start(&mut self, solution: Option<Vec<f64>>) -> Result<(), StripeError> {
        if let Some(s) = &solution {
            self.check_warm_start(s)?;
        }
        self.previous = solution;
        Ok(())
    }

    /// An error unless `solution` is finite and has two values per refined vertex.
    fn check_warm_start(&self, solution: &[f64]) -> Result<(), StripeError> {
        let needed = 2 * self.mesh.positions.len();
        if solution.len() != needed || solution.iter().any(|v| !v.is_finite()) {
            return Err(StripeError::WarmStartMismatch {
                given: solution.len(),
                needed,
            });
        }
        Ok(())
    }

    /// Curves for one layer's `field`, warm-started from the previous layer solved by this
    /// solver (if any).
    pub fn solve_layer(&mut self, field: AngleField<'_>) -> Result<StripeResult, StripeError> {
        let previous = self.previous.take();
        let mut result = self.solve_layer_from(field, previous.as_deref())?;
        result.stats.setup_seconds = std::mem::take(&mut self.setup_seconds);
        self.previous = Some(result.solution.clone());
        Ok(result)
    }

    /// Curves for one layer's `field`, started from `warm_start` (a [`StripeResult::solution`]
    /// of this solver) or, with `None`, from scratch; the solver is left as it was, so
    /// several layers may be solved at once. Its stats count no setup time.
    pub fn solve_layer_from(
        &self,
        field: AngleField<'_>,
        warm_start: Option<&[f64]>,
    ) -> Result<StripeResult, StripeError> {
        self.solve_layer_in(field, warm_start, &mut self.system.workspace()?)
    }

    /// [`Self::solve_layer_from`] in `workspace` (one of this solver's system).
    fn solve_layer_in(
        &self,
        field: AngleField<'_>,
        warm_start: Option<&[f64]>,
        workspace: &mut Workspace,
    ) -> Result<StripeResult, StripeError> {
        let solve_start = Instant::now();
        let input_angles = field::vertex_angles(&self.input_positions, &self.input_faces, field)?;
        let angles = self.refined_angles(&input_angles);
        let form = one_form(&self.mesh, &angles, self.spacing_mm);
        if let Some(s) = warm_start {
            self.check_warm_start(s)?;
        }
        let warm_started = warm_start.is_some();
        let initial = match warm_start {
            Some(previous) => previous.to_vec(),
            None => self.forest.integrate(&self.mesh, &form),
        };
        let weights = if self.options.alignment_weight == 1.0 {
            self.mesh.cotangent_weights(None)
        } else {
            self.mesh
                .cotangent_weights(Some((&angles, self.options.alignment_weight)))
        };
        let solution = self.system.smallest_eigenvector(
            &self.mesh,
            &form,
            &weights,
            &initial,
            IterationLimits {
                max_iterations: self.options.max_iterations,
                tolerance: self.options.tolerance,
                absolute_tolerance: self.options.energy_tolerance
                    * (std::f64::consts::TAU / self.spacing_mm).powi(2),
            },
            workspace,
        )?;
        let solve_seconds = solve_start.elapsed().as_secs_f64();

        let extract_start = Instant::now();
        let extraction = isolines::extract_isolines(&self.mesh, &form, &solution.psi);
        let min_length = self.options.min_curve_spacings * self.spacing_mm;
        let trim = self.options.fork_trim_spacings * self.spacing_mm;
        let curves: Vec<Vec<[f64; 2]>> = extraction
            .polylines
            .iter()
            .zip(&extraction.ends_inside)
            .map(|(c, inside)| {
                if inside[0] || inside[1] {
                    isolines::trim_polyline(
                        c,
                        if inside[0] { trim } else { 0.0 },
                        if inside[1] { trim } else { 0.0 },
                    )
                } else {
                    c.clone()
                }
            })
            .filter(|c| c.len() >= 2 && polyline_length(c) >= min_length)
            .map(|c| simplify_polyline(&c, self.options.simplify_tolerance_mm))
            .collect();
        let stats = StripeStats {
            refined_vertices: self.mesh.positions.len(),
            refined_faces: self.mesh.faces.len(),
            iterations: solution.iterations,
            eigenvalue: solution.eigenvalue,
            zero_faces: extraction.zero_faces,
            field_singular_faces: extraction.field_singular_faces,
            warm_started,
            setup_seconds: 0.0,
            solve_seconds,
            extract_seconds: extract_start.elapsed().as_secs_f64(),
        };
        Ok(StripeResult {
            curves,
            solution: solution.psi,
            stats,
        })
    }

    /// Extends input vertex angles to the refined vertices, each midpoint taking the line
    /// angle halfway between its parents (as during refinement).
    fn refined_angles(&self, input: &[f64]) -> Vec<f64> {
        let mut angles = Vec::with_capacity(self.mesh.positions.len());
        angles.extend_from_slice(&input[..self.input_vertices]);
        for &[a, b] in &self.parents {
            let mid = angles[a] + 0.5 * line_angle_difference(angles[b], angles[a]);
            angles.push(mid);
        }
        angles
    }
}

fn check_options(spacing_mm: f64, options: &StripeOptions) -> Result<(), StripeError> {
    if !(spacing_mm.is_finite() && spacing_mm > 0.0) {
        return Err(StripeError::SolverSpacing(spacing_mm));
    }
    let positive = [
        ("max_edge_spacings", options.max_edge_spacings),
        ("min_edge_spacings", options.min_edge_spacings),
        ("max_turn_deg", options.max_turn_deg),
        ("alignment_weight", options.alignment_weight),
    ];
    for (name, value) in positive {
        if !(value.is_finite() && value > 0.0) {
            return Err(StripeError::OptionNotPositive { name, value });
        }
    }
    if options.min_edge_spacings > options.max_edge_spacings {
        return Err(StripeError::EdgeSpacingsCrossed);
    }
    if !(options.tolerance >= 0.0
        && options.energy_tolerance >= 0.0
        && options.simplify_tolerance_mm >= 0.0
        && options.fork_trim_spacings >= 0.0
        && options.min_curve_spacings >= 0.0)
    {
        return Err(StripeError::NegativeTolerance);
    }
    Ok(())
}

/// Curves for one layer. Builds a [`StripeSolver`] refined for this layer's field; a
/// `warm_start` from the previous layer is used when it fits the refined plate (same plate,
/// same refinement), otherwise ignored (`stats.warm_started` tells). For many layers of one
/// plate prefer [`stripe_layers`] or a [`StripeSolver`], which refine and analyse once.
pub fn stripe_curves(request: &StripeRequest<'_>) -> Result<StripeResult, StripeError> {
    let mut solver = StripeSolver::new(
        request.vertices,
        request.faces,
        request.spacing_mm,
        &[request.field],
        request.options.clone(),
    )?;
    if let Some(warm) = request.warm_start {
        // A misfit warm start (another plate or refinement) is not an error: start afresh.
        let _ = solver.set_warm_start(Some(warm.to_vec()));
    }
    solver.solve_layer(request.field)
}

/// Curves for every layer of one plate (`layer_fields[k]` is layer k+1's field), on one
/// refined plate refined for all of them, each layer warm-started from the one before.
pub fn stripe_layers(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
    layer_fields: &[AngleField<'_>],
    spacing_mm: f64,
    options: StripeOptions,
) -> Result<Vec<StripeResult>, StripeError> {
    let mut solver = StripeSolver::new(vertices, faces, spacing_mm, layer_fields, options)?;
    layer_fields
        .iter()
        .map(|field| solver.solve_layer(*field))
        .collect()
}

/// Curves for every layer of one plate as [`stripe_layers`], but every layer from scratch,
/// side by side on the thread pool: the result does not depend on the number of threads.
/// The first layer's stats carry the setup time.
pub fn stripe_layers_from_scratch(
    vertices: &[[f64; 2]],
    faces: &[[usize; 3]],
    layer_fields: &[AngleField<'_>],
    spacing_mm: f64,
    options: StripeOptions,
) -> Result<Vec<StripeResult>, StripeError> {
    let mut solver = StripeSolver::new(vertices, faces, spacing_mm, layer_fields, options)?;
    let setup_seconds = std::mem::take(&mut solver.setup_seconds);
    // One workspace per rayon job, reused by the layers it solves.
    let mut layers = layer_fields
        .par_iter()
        .map_init(
            || solver.system.workspace(),
            |workspace, &field| match workspace {
                Ok(w) => solver.solve_layer_in(field, None, w),
                Err(e) => Err(e.clone()),
            },
        )
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(first) = layers.first_mut() {
        first.stats.setup_seconds = setup_seconds;
    }
    Ok(layers)
}
