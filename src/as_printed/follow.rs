//! Paths that print the designed field: trace each layer, measure how far its printed curves
//! turn from the designed directions, turn the field given to the trajectory plugin the
//! other way by that much, and trace again; keep the paths whose printed plate lands
//! closest to the target.
//!
//! Why: evenly spaced curves cannot follow a field that spreads or bends exactly, and a
//! stripe pattern turns each layer's curves by up to a few degrees (more where stripes fork).
//! The turn differs from layer to layer, and what differs acts as an error in θ2. The part of
//! the turn that follows the field, not the forks, is much the same from one trace to the
//! next, so feeding it back cancels it (figures in docs/method.md, "Paths that print the
//! field").

use super::{check_target, draws, plate_model, settle, AsPrinted, AsPrintedOptions, Measured};
use crate::formats::report::Distance;
use crate::formats::PlateFile;
use crate::mesh::TriMesh;
use crate::plugin_host::{OrderingPlugin, TrajectoryPlugin};
use crate::profiles::Material;
use crate::simulate::{Equilibrium, EquilibriumSolver, NewtonOptions};
use crate::toolpaths::field::{designed_face_angles, wrap_line_angle};
use crate::toolpaths::{order, trace, Toolpaths, Traced};
use crate::{Error, Result};
use std::time::Instant;

/// Settings of [`follow_field`].
#[derive(Debug, Clone, PartialEq)]
pub struct FollowOptions {
    /// Most traces after the first (0: trace the designed field once, as `toolpaths` does).
    pub max_corrections: usize,
    /// Stop after this many traces in a row that land no closer than the best so far.
    pub patience: usize,
    /// Fraction of each measured turn fed back (0 < gain ≤ 1). Below 1, the correction
    /// settles more slowly but does not overshoot where a fork moves between traces.
    pub gain: f64,
}

/// Defaults chosen on the paper's models among gains 0.64, 0.8 and 1 (docs/method.md).
impl Default for FollowOptions {
    fn default() -> Self {
        FollowOptions {
            max_corrections: 8,
            patience: 3,
            gain: 0.64,
        }
    }
}

/// One trace of [`follow_field`].
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Distance of its printed plate to the target.
    pub distance: Distance,
    /// Area-weighted mean angle (degrees, over faces and layers) between its printed curves
    /// and the designed field.
    pub mean_turn_deg: f64,
}

/// The paths chosen by [`follow_field`] and their printed plate.
pub struct Followed {
    /// The chosen trace's ordered paths, with the trajectory plugin's time summed over every
    /// trace (only the chosen one is ordered).
    pub toolpaths: Toolpaths,
    /// The chosen paths' printed plate (with the robustness draws when asked for); its
    /// `seconds` are those of every trace's measurement and solve and of the draws.
    pub printed: AsPrinted,
    /// Every trace, in order: the first along the designed field.
    pub traces: Vec<Trace>,
    /// Index of the chosen trace in `traces`.
    pub chosen: usize,
}

/// What [`follow_field`] works on.
pub struct FollowInputs<'a> {
    /// The target (same vertices and faces as the plate).
    pub target: &'a TriMesh,
    /// The designed plate.
    pub plate: &'a PlateFile,
    /// Its material (layers, spacing, the laminate).
    pub material: &'a Material,
    /// The plugin that traces each layer.
    pub trajectory: &'a TrajectoryPlugin,
    /// The plugin that orders each layer's curves.
    pub ordering: &'a OrderingPlugin,
}

/// A trace that may be kept.
struct Candidate {
    traced: Traced,
    measured: Measured,
    equilibrium: Equilibrium,
    distance: Distance,
}

/// Traces `inputs.plate`'s layers, corrects their fields by the measured turn of the printed
/// curves until the printed plate stops landing closer (see [`FollowOptions`]), and returns
/// the closest trace with its printed plate. `on_trace` hears of each trace as it ends.
/// Errors: the plugins', a plate whose paths miss it, a target that does not match.
pub fn follow_field(
    inputs: &FollowInputs<'_>,
    printed: &AsPrintedOptions,
    options: &FollowOptions,
    mut on_trace: impl FnMut(&Trace),
) -> Result<Followed> {
    let started = Instant::now();
    check_options(options)?;
    let FollowInputs {
        target,
        plate,
        material,
        ..
    } = *inputs;
    check_target(target, plate)?;
    let layers = material.print.layers as usize;
    let designed = designed_face_angles(plate, layers);
    let areas = plate.face_areas();
    let mut corrections = vec![vec![0.0; plate.vertices.len()]; layers];
    let mut solver: Option<EquilibriumSolver> = None;
    let mut trajectory_s = 0.0;
    let mut traces = Vec::new();
    let mut best: Option<(usize, Candidate)> = None;
    for round in 0..=options.max_corrections {
        let fed = (round > 0).then_some(corrections.as_slice());
        let candidate = trace_and_settle(inputs, fed, &mut solver, &printed.newton)?;
        trajectory_s += candidate.traced.trajectory_s;
        let turns = turns(&candidate.measured.angles, &designed);
        let trace = Trace {
            distance: candidate.distance.clone(),
            mean_turn_deg: mean_abs_deg(&turns, &areas),
        };
        on_trace(&trace);
        traces.push(trace);
        add_turns(&mut corrections, &turns, plate, &areas, -options.gain);
        let closer = best
            .as_ref()
            .is_none_or(|(_, b)| candidate.distance.avg_pct < b.distance.avg_pct);
        if closer {
            best = Some((round, candidate));
        } else if round - best.as_ref().map_or(0, |b| b.0) >= options.patience {
            break;
        }
    }
    let (chosen, best) = best.expect("the designed field is traced at least once");
    let solved_s = started.elapsed().as_secs_f64() - trajectory_s;
    // Only the kept trace is ordered: the printed directions do not depend on the order.
    let toolpaths = order(best.traced, plate, inputs.ordering)?;
    let draws_started = Instant::now();
    let solver = solver.as_mut().expect("a solve ran");
    let robustness = draws(
        target,
        plate,
        material,
        &best.measured,
        &best.equilibrium,
        solver,
        printed,
    )?;
    Ok(Followed {
        toolpaths: Toolpaths {
            trajectory_s,
            ..toolpaths
        },
        printed: AsPrinted {
            equilibrium: best.equilibrium,
            distance: best.distance,
            filled_per_layer: best.measured.filled_per_layer,
            seconds: solved_s + draws_started.elapsed().as_secs_f64(),
            robustness,
        },
        traces,
        chosen,
    })
}

/// Traces `inputs.plate` with the field `corrections` (none for the designed field),
/// measures the printed directions and solves the printed plate from the target, with
/// `solver` (made on first use, then reused: every trace has the plate's mesh).
fn trace_and_settle(
    inputs: &FollowInputs<'_>,
    corrections: Option<&[Vec<f64>]>,
    solver: &mut Option<EquilibriumSolver>,
    newton: &NewtonOptions,
) -> Result<Candidate> {
    let (plate, material) = (inputs.plate, inputs.material);
    let traced = trace(plate, material, inputs.trajectory, corrections, |_| {})?;
    let measured = super::measure(plate_model(plate, material)?, plate, &traced.paths)
        .map_err(|m| Error::computation("as-printed", m.to_string()))?;
    let solver = match solver {
        Some(s) => s,
        None => solver.insert(EquilibriumSolver::new(&measured.model)?),
    };
    let (equilibrium, distance) = settle(solver, &measured, inputs.target, newton)?;
    Ok(Candidate {
        traced,
        measured,
        equilibrium,
        distance,
    })
}

fn check_options(options: &FollowOptions) -> Result<()> {
    if !(options.gain > 0.0 && options.gain <= 1.0) {
        return Err(Error::computation(
            "as-printed",
            format!(
                "the correction gain must be in (0, 1], got {}",
                options.gain
            ),
        ));
    }
    if options.patience == 0 {
        return Err(Error::computation(
            "as-printed",
            "the correction patience must be at least 1",
        ));
    }
    Ok(())
}

/// Signed turn (radians, in (−π/2, π/2]) of each face's printed direction from the designed
/// one, per layer.
fn turns(printed: &[Vec<f64>], designed: &[Vec<f64>]) -> Vec<Vec<f64>> {
    printed
        .iter()
        .zip(designed)
        .map(|(p, d)| {
            p.iter()
                .zip(d)
                .map(|(a, b)| wrap_line_angle(a - b))
                .collect()
        })
        .collect()
}

fn mean_abs_deg(turns: &[Vec<f64>], areas: &[f64]) -> f64 {
    let total: f64 = areas.iter().sum();
    let sum: f64 = turns
        .iter()
        .zip(areas)
        .map(|(t, a)| a * t.iter().map(|x| x.abs()).sum::<f64>() / t.len().max(1) as f64)
        .sum();
    (sum / total).to_degrees()
}

/// Adds `scale` × each layer's turn, averaged to the vertices by face area, to
/// `corrections[k][v]`.
fn add_turns(
    corrections: &mut [Vec<f64>],
    turns: &[Vec<f64>],
    plate: &PlateFile,
    areas: &[f64],
    scale: f64,
) {
    let mut weight = vec![0.0; plate.vertices.len()];
    for (face, &a) in plate.faces.iter().zip(areas) {
        for &v in face {
            weight[v] += a;
        }
    }
    for (k, layer) in corrections.iter_mut().enumerate() {
        let mut sum = vec![0.0; plate.vertices.len()];
        for ((face, &a), t) in plate.faces.iter().zip(areas).zip(turns) {
            for &v in face {
                sum[v] += a * t[k];
            }
        }
        for ((c, s), w) in layer.iter_mut().zip(&sum).zip(&weight) {
            if *w > 0.0 {
                *c += scale * s / w;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> PlateFile {
        crate::formats::plate::unit_square([0.0; 2], [0.0; 4])
    }

    #[test]
    fn a_uniform_turn_is_fed_back_whole_at_every_vertex() {
        let plate = square();
        let areas = plate.face_areas();
        let turns = vec![vec![0.05, -0.02]; 2];
        let mut corrections = vec![vec![0.1; 4]; 2];
        add_turns(&mut corrections, &turns, &plate, &areas, -0.8);
        for (first, second) in corrections[0].iter().zip(&corrections[1]) {
            assert!((first - (0.1 - 0.8 * 0.05)).abs() < 1e-15);
            assert!((second - (0.1 + 0.8 * 0.02)).abs() < 1e-15);
        }
    }

    #[test]
    fn a_vertex_takes_the_area_weighted_turn_of_its_faces() {
        // Vertices 0 and 2 are shared, 1 and 3 are not; the second face is three times larger.
        let mut plate = square();
        plate.vertices[3] = [0.0, 3.0];
        let areas = plate.face_areas();
        assert!((areas[1] / areas[0] - 3.0).abs() < 1e-12);
        let turns = vec![vec![0.04], vec![0.0]];
        let mut corrections = vec![vec![0.0; 4]];
        add_turns(&mut corrections, &turns, &plate, &areas, 1.0);
        let expected = [0.01, 0.04, 0.01, 0.0];
        for (c, e) in corrections[0].iter().zip(expected) {
            assert!((c - e).abs() < 1e-15, "{c} vs {e}");
        }
    }

    #[test]
    fn turns_are_line_angles_and_their_mean_is_area_weighted() {
        let designed = vec![vec![1.5], vec![0.0]];
        // π/2 + 0.1 from 1.5 rad is the line 0.1 rad past vertical: a turn of about 0.17 rad.
        let printed = vec![vec![-1.5 + 0.03], vec![-0.02]];
        let t = turns(&printed, &designed);
        assert!((t[0][0] - (std::f64::consts::PI - 3.0 + 0.03)).abs() < 1e-12);
        assert!((t[1][0] + 0.02).abs() < 1e-15);
        let mean = mean_abs_deg(&t, &[1.0, 3.0]);
        assert!((mean - (t[0][0] + 3.0 * 0.02).to_degrees() / 4.0).abs() < 1e-12);
    }

    #[test]
    fn options_out_of_range_are_refused() {
        for (gain, patience) in [(0.0, 2), (1.5, 2), (f64::NAN, 2), (0.5, 0)] {
            let o = FollowOptions {
                gain,
                patience,
                ..FollowOptions::default()
            };
            assert!(check_options(&o).is_err(), "{o:?}");
        }
        assert!(check_options(&FollowOptions::default()).is_ok());
    }
}
