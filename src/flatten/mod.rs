//! Flattening: the plate outline and the mid-plane path directions θ1 (METHOD.md §1–2).
//!
//! Owns the parameterization pipeline from a prepared target (already scaled to the width
//! and subdivided) to the flat plate: Tutte initialisation ([`tutte`]), ARAP and anisotropic
//! local/global ([`local_global`]), the optional smoothing Newton ([`smoothing`]), the final
//! scaling to the width, θ1 per face and the counter-clockwise orientation convention.
//! [`scale_to_width`] is the scaling step of the preparation (§1).
//!
//! Departure from the reference, for speed: the anisotropic local/global runs until its
//! per-face singular values change by less than [`FlattenOptions::newton_handoff`] (1e-4)
//! and Newton on the same energy finishes it (local/global converges linearly: thousands
//! of iterations to reach 1e-8). `newton_handoff = 0` restores local/global alone. Both
//! local/global runs are Anderson-accelerated (safeguarded by the energy), which reaches the
//! same fixed points in far fewer iterations; `anderson_memory = 0` turns it off.

pub mod geometry;
pub mod local_global;
mod smoothing;
pub mod tutte;

use std::time::Instant;

use nalgebra::{Vector2, Vector3};

use crate::formats::report::Distortion;
use crate::mesh::{Topology, TriMesh};
use crate::{Error, Result};

use geometry::{big_direction, signed_area_2d, singular_values, SurfaceFrames};
use local_global::LocalGlobalSolver;
use smoothing::SmoothingEnergy;

/// Stage name used in errors.
const STAGE: &str = "flatten";

/// Settings of the flattening.
#[derive(Debug, Clone, PartialEq)]
pub struct FlattenOptions {
    /// Largest extent of the final plate (mm).
    pub width_mm: f64,
    /// Smoothing weight wD of paper eq. 12 (0 disables the smoothing Newton), in the units
    /// of the code that produced the paper's Table 1: relative to Σ_f ½A_f·(distortion)²
    /// with A_f the target's face areas in mm² at the flattening scale (largest extent =
    /// width). The energy minimized is that one divided by ½A (see [`smoothing`]), so the
    /// edge weight used is 2·wD/A. The later reference code divides by A instead, which
    /// makes the same wD about A/2 (10⁴ on the paper's models) times stronger.
    pub smoothing_wd: f64,
    /// Local/global convergence: largest per-face change of a singular value between
    /// iterations (reference: 1e-8).
    pub tolerance: f64,
    /// Iteration cap of each local/global run.
    pub max_iterations: usize,
    /// The anisotropic local/global hands over to Newton on the same energy (plus the
    /// smoothing term when wD > 0) once no singular value changes by more than this between
    /// iterations. Local/global converges linearly and needs thousands of iterations to
    /// reach `tolerance`; Newton finishes in a few. Set it ≤ `tolerance` to run
    /// local/global alone to `tolerance` (then Newton runs only when wD > 0).
    pub newton_handoff: f64,
    /// Newton convergence: Newton decrement −gᵀd/2 relative to the energy.
    pub newton_tolerance: f64,
    /// Iteration cap of the smoothing Newton.
    pub max_newton_iterations: usize,
    /// Memory of the Anderson acceleration of both local/global runs (0: plain
    /// iterations, as the reference). It reaches the same fixed points in 3–15× fewer
    /// iterations (ARAP on top.obj: 1586 → 95).
    pub anderson_memory: usize,
}

impl Default for FlattenOptions {
    fn default() -> Self {
        FlattenOptions {
            width_mm: 100.0,
            smoothing_wd: 0.0,
            tolerance: 1e-8,
            max_iterations: 20_000,
            newton_handoff: 1e-4,
            newton_tolerance: 1e-6,
            max_newton_iterations: 200,
            anderson_memory: 5,
        }
    }
}

/// Wall-clock seconds of each flattening step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlattenTimings {
    /// Tutte embedding.
    pub tutte_s: f64,
    /// ARAP local/global (targets 1, 1).
    pub arap_s: f64,
    /// Anisotropic local/global (targets 1/λ1, 1/λ2).
    pub anisotropic_s: f64,
    /// Smoothing Newton (0 when wD = 0; with wD = 0 the Newton finishing the anisotropic
    /// step is counted in `anisotropic_s`).
    pub smoothing_s: f64,
    /// Newton part of the above (finishing the anisotropic step, or the smoothing).
    pub newton_s: f64,
    /// The whole parameterization (the sum of the above plus bookkeeping).
    pub total_s: f64,
}

/// Iteration counts and convergence of each step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlattenIterations {
    /// ARAP local/global iterations.
    pub arap: usize,
    /// True when ARAP met the tolerance.
    pub arap_converged: bool,
    /// Anisotropic local/global iterations.
    pub anisotropic: usize,
    /// True when the anisotropic local/global met the tolerance.
    pub anisotropic_converged: bool,
    /// Newton iterations (anisotropic finish plus smoothing).
    pub newton: usize,
    /// True when the last Newton run met its decrement tolerance (or no Newton ran).
    pub newton_converged: bool,
    /// True when Newton stopped on a stalled energy instead (see
    /// [`smoothing::NewtonReport::stalled`]).
    pub newton_stalled: bool,
}

/// The result of [`flatten`].
#[derive(Debug, Clone)]
pub struct Flattening {
    /// The target at the final scale, faces re-wound if the flattening mirrored it; the
    /// same vertices and faces as the plate.
    pub target: TriMesh,
    /// Plate position of each vertex (mm); faces are counter-clockwise.
    pub plate_positions: Vec<Vector2<f64>>,
    /// Path direction at mid-thickness per face (rad, in (−π/2, π/2], a line direction).
    pub theta1: Vec<f64>,
    /// |σ − target| statistics over faces, per singular value.
    pub distortion: Distortion,
    /// Factor applied to the input target to reach the final scale.
    pub final_scale: f64,
    /// True when every face was re-wound to make the plate counter-clockwise.
    pub rewound: bool,
    /// Seconds per step.
    pub timings: FlattenTimings,
    /// Iterations per step.
    pub iterations: FlattenIterations,
}

/// Scales `mesh` uniformly so its largest bounding-box extent is `width_mm` (METHOD.md §1
/// preparation). Errors on an empty or flat-to-a-point mesh or a non-positive width.
pub fn scale_to_width(mesh: &TriMesh, width_mm: f64) -> Result<TriMesh> {
    check_width(width_mm)?;
    let (lo, hi) = mesh.bounding_box();
    let extent = (hi - lo).max();
    if !(extent.is_finite() && extent > 0.0) {
        return Err(Error::computation(
            STAGE,
            "the target has no extent to scale (empty, a single point, or non-finite)",
        ));
    }
    let s = width_mm / extent;
    Ok(TriMesh::new(
        mesh.positions.iter().map(|p| p * s).collect(),
        mesh.faces.clone(),
    ))
}

fn check_width(width_mm: f64) -> Result<()> {
    if width_mm.is_finite() && width_mm > 0.0 {
        Ok(())
    } else {
        Err(Error::usage(format!(
            "--width must be a positive number of mm, got {width_mm}"
        )))
    }
}

fn check_options(lambda1: f64, lambda2: f64, options: &FlattenOptions) -> Result<()> {
    check_width(options.width_mm)?;
    if !(lambda1.is_finite() && lambda2.is_finite() && 0.0 < lambda1 && lambda1 < lambda2) {
        return Err(Error::usage(format!(
            "the material needs 0 < λ1 < λ2 (shrinking along the paths), got λ1 = {lambda1}, λ2 = {lambda2}"
        )));
    }
    if !(options.smoothing_wd.is_finite() && options.smoothing_wd >= 0.0) {
        return Err(Error::usage(format!(
            "--smoothing must be a non-negative number, got {}",
            options.smoothing_wd
        )));
    }
    if !(options.tolerance > 0.0 && options.newton_tolerance > 0.0) {
        return Err(Error::usage("flattening tolerances must be positive"));
    }
    Ok(())
}

/// Rejects a target without faces, with non-finite positions or with faces that refer to
/// missing vertices.
fn check_target(target: &TriMesh) -> Result<()> {
    let positions = &target.positions;
    if target.faces.is_empty() || positions.iter().any(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(Error::computation(
            STAGE,
            "the target must have faces and finite vertex positions",
        ));
    }
    if target.faces.iter().flatten().any(|&v| v >= positions.len()) {
        return Err(Error::computation(
            STAGE,
            "a face refers to a missing vertex",
        ));
    }
    Ok(())
}

/// Timings and iteration counts the flattening steps add to.
#[derive(Default)]
struct Counters {
    timings: FlattenTimings,
    iterations: FlattenIterations,
}

/// The plate of the local/global stages: Tutte embedding, isometric ARAP, then the
/// anisotropic local/global solve for `lambdas` (λ1, λ2) up to the Newton hand-off,
/// centred and aligned.
fn local_global_plate(
    target: &TriMesh,
    frames: &SurfaceFrames,
    loops: &Topology,
    (lambda1, lambda2): (f64, f64),
    options: &FlattenOptions,
    counters: &mut Counters,
) -> Result<Vec<Vector2<f64>>> {
    let positions = &target.positions;
    let Counters {
        timings,
        iterations,
    } = counters;
    let t = Instant::now();
    let mut plate = tutte::tutte_embedding(positions, &target.faces, &loops.boundary_loops)
        .map_err(|e| Error::computation(STAGE, format!("Tutte embedding: {e}")))?;
    timings.tutte_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let mut solver = LocalGlobalSolver::new(frames, positions.len())
        .map_err(|e| Error::computation(STAGE, format!("cotangent Laplacian: {e}")))?;
    solver.set_anderson_memory(options.anderson_memory);
    let arap = solver.solve(
        &mut plate,
        1.0,
        1.0,
        options.tolerance,
        options.max_iterations,
    );
    iterations.arap = arap.iterations;
    iterations.arap_converged = arap.converged;
    timings.arap_s = t.elapsed().as_secs_f64();

    // Consistent orientation, then the aspect change that starts the anisotropic solve with
    // paths along x.
    center_and_align(positions, &mut plate);
    for p in &mut plate {
        p.x /= lambda1;
        p.y /= lambda2;
    }
    let t = Instant::now();
    let lg_tolerance = options.tolerance.max(options.newton_handoff);
    let aniso = solver.solve(
        &mut plate,
        1.0 / lambda1,
        1.0 / lambda2,
        lg_tolerance,
        options.max_iterations,
    );
    iterations.anisotropic = aniso.iterations;
    iterations.anisotropic_converged = aniso.converged;
    timings.anisotropic_s = t.elapsed().as_secs_f64();
    center_and_align(positions, &mut plate);
    Ok(plate)
}

/// The Newton stages after the local/global ones, on `plate` in place: finishing the
/// anisotropic map (distortion only, when the hand-off tolerance is looser than the
/// tolerance), then the smoothing (when wD > 0).
fn newton_stages(
    target: &TriMesh,
    topology: &Topology,
    frames: &SurfaceFrames,
    plate: &mut [Vector2<f64>],
    (lambda1, lambda2): (f64, f64),
    options: &FlattenOptions,
    counters: &mut Counters,
) -> Result<()> {
    let positions = &target.positions;
    let Counters {
        timings,
        iterations,
    } = counters;
    // Newton, first finishing the anisotropic step (distortion only, as converged
    // local/global would), then the smoothing from that converged map, as the reference
    // orders them.
    let weights = if options.smoothing_wd > 0.0 {
        geometry::dual_cotan_weights(
            positions,
            &target.faces,
            &topology.edges,
            &topology.edge_faces,
        )
    } else {
        Vec::new()
    };
    // wD in the paper's units (see `FlattenOptions::smoothing_wd`).
    let normalized_wd = 2.0 * options.smoothing_wd / frames.total_area();
    let stages = [
        (0.0, options.newton_handoff > options.tolerance),
        (normalized_wd, options.smoothing_wd > 0.0),
    ];
    for (wd, wanted) in stages {
        if !wanted {
            continue;
        }
        let t = Instant::now();
        let energy = SmoothingEnergy::new(
            frames,
            &topology.edge_faces,
            &weights,
            wd,
            1.0 / lambda1,
            1.0 / lambda2,
        );
        let newton = energy
            .minimize(
                plate,
                options.newton_tolerance,
                options.max_newton_iterations,
            )
            .map_err(|e| Error::computation(STAGE, format!("Newton (wD = {wd}): {e}")))?;
        iterations.newton += newton.iterations;
        iterations.newton_converged = newton.converged;
        iterations.newton_stalled = newton.stalled;
        let seconds = t.elapsed().as_secs_f64();
        timings.newton_s += seconds;
        if wd > 0.0 {
            timings.smoothing_s = seconds;
        } else {
            timings.anisotropic_s += seconds;
            iterations.anisotropic_converged = newton.converged;
        }
    }

    Ok(())
}

/// Flattens `target` (prepared: scaled to the width and subdivided; `topology` built from
/// its faces) into a plate whose in-plane shrinkage by (λ1 along θ1, λ2 across) reproduces
/// the target's metric as closely as possible (METHOD.md §2).
pub fn flatten(
    target: &TriMesh,
    topology: &Topology,
    lambda1: f64,
    lambda2: f64,
    options: &FlattenOptions,
) -> Result<Flattening> {
    check_options(lambda1, lambda2, options)?;
    let start = Instant::now();
    let positions = &target.positions;
    check_target(target)?;
    let frames = SurfaceFrames::new(positions, &target.faces)
        .map_err(|f| Error::computation(STAGE, format!("face {} has zero area", f + 1)))?;
    let mut loops = topology.clone();
    loops.sort_loops_by_length(|a, b| (positions[a] - positions[b]).norm());
    if loops.boundary_loops.is_empty() {
        return Err(Error::computation(
            STAGE,
            "the target is closed (no boundary loop): it cannot be flattened",
        ));
    }

    let mut counters = Counters::default();
    let mut plate = local_global_plate(
        target,
        &frames,
        &loops,
        (lambda1, lambda2),
        options,
        &mut counters,
    )?;
    counters.iterations.newton_converged = true;
    newton_stages(
        target,
        topology,
        &frames,
        &mut plate,
        (lambda1, lambda2),
        options,
        &mut counters,
    )?;

    // Final scale: the plate's largest extent is the width; the target follows.
    let extent = plate_extent(&plate);
    if !(extent.is_finite() && extent > 0.0) {
        return Err(Error::computation(STAGE, "the plate collapsed to a point"));
    }
    let final_scale = options.width_mm / extent;
    for p in &mut plate {
        *p *= final_scale;
    }
    let mut faces = target.faces.clone();
    let signed_total: f64 = faces.iter().map(|f| signed_area_2d(&plate, f)).sum();
    let rewound = signed_total < 0.0;
    if rewound {
        for f in &mut faces {
            f.swap(1, 2);
        }
    }
    let scaled = TriMesh::new(positions.iter().map(|p| p * final_scale).collect(), faces);
    let final_frames = SurfaceFrames::new(&scaled.positions, &scaled.faces)
        .map_err(|f| Error::computation(STAGE, format!("face {} has zero area", f + 1)))?;
    let theta1 = (0..final_frames.face_count())
        .map(|f| big_direction(final_frames.invariants(f, &plate)))
        .collect();
    let distortion = distortion_stats(&final_frames, &plate, lambda1, lambda2);
    if plate.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(Error::computation(
            STAGE,
            "the plate has non-finite positions",
        ));
    }
    let Counters {
        mut timings,
        iterations,
    } = counters;
    timings.total_s = start.elapsed().as_secs_f64();
    Ok(Flattening {
        target: scaled,
        plate_positions: plate,
        theta1,
        distortion,
        final_scale,
        rewound,
        timings,
        iterations,
    })
}

/// Largest bounding-box extent of plate positions.
pub fn plate_extent(plate: &[Vector2<f64>]) -> f64 {
    let mut lo = Vector2::repeat(f64::INFINITY);
    let mut hi = Vector2::repeat(f64::NEG_INFINITY);
    for p in plate {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (hi - lo).max()
}

/// Centers the plate and rotates it so that the vertex lying most in the +x direction from
/// the target's centroid lies on the plate's +x axis: the plate then keeps the target's
/// orientation, which fixes the direction of the aspect change.
fn center_and_align(positions: &[Vector3<f64>], plate: &mut [Vector2<f64>]) {
    let n = positions.len() as f64;
    let centroid_3d = positions.iter().sum::<Vector3<f64>>() / n;
    let anchor = positions
        .iter()
        .enumerate()
        .map(|(v, p)| {
            let d = p - centroid_3d;
            (v, d.x / d.norm().max(f64::MIN_POSITIVE))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(v, _)| v);
    let centroid_2d = plate.iter().sum::<Vector2<f64>>() / n;
    for p in plate.iter_mut() {
        *p -= centroid_2d;
    }
    let a = plate[anchor];
    let len = a.norm();
    if len == 0.0 {
        return;
    }
    let (c, s) = (a.x / len, a.y / len);
    for p in plate.iter_mut() {
        *p = Vector2::new(c * p.x + s * p.y, -s * p.x + c * p.y);
    }
}

/// Mean and max |σ_big − 1/λ1| and |σ_small − 1/λ2| over the faces of `frames` under
/// `plate` (unweighted, as the reference reports them).
pub fn distortion_stats(
    frames: &SurfaceFrames,
    plate: &[Vector2<f64>],
    lambda1: f64,
    lambda2: f64,
) -> Distortion {
    let mut d = Distortion::default();
    let n = frames.face_count().max(1) as f64;
    for f in 0..frames.face_count() {
        let (big, small) = singular_values(frames.invariants(f, plate));
        let eb = (big - 1.0 / lambda1).abs();
        let es = (small - 1.0 / lambda2).abs();
        d.big_mean += eb / n;
        d.small_mean += es / n;
        d.big_max = d.big_max.max(eb);
        d.small_max = d.small_max.max(es);
    }
    d
}

/// Dirichlet energy of the line field θ1 over interior edges, Σ_e w_e sin²(θ_f − θ_g), with
/// the dual cotangent weights of the target (the quantity the smoothing lowers).
pub fn theta_dirichlet_energy(target: &TriMesh, topology: &Topology, theta1: &[f64]) -> f64 {
    let weights = geometry::dual_cotan_weights(
        &target.positions,
        &target.faces,
        &topology.edges,
        &topology.edge_faces,
    );
    topology
        .edge_faces
        .iter()
        .zip(&weights)
        .map(|(ef, w)| match ef {
            [Some(f), Some(g)] => w * (theta1[*f] - theta1[*g]).sin().powi(2),
            _ => 0.0,
        })
        .sum()
}
