//! The paths of a design's plate, corrected toward the field, and the plate as printed along
//! them (METHOD.md §6 and the as-printed model).

use super::observer::{Observer, Phase, Warning};
use super::{Design, DesignConfig};
use crate::as_printed::{
    self, AsPrinted, AsPrintedOptions, FollowInputs, FollowOptions, RobustnessOptions,
};
use crate::formats::report::{self, Report};
use crate::formats::PathsFile;
use crate::plugin_host::PluginRegistry;
use crate::profiles::Material;
use crate::Result;

/// Traces the paths of `design`'s plate with `config.paths`' plugins, correcting each
/// layer's field until its printed plate stops landing closer
/// ([`as_printed::follow_field`]), and records the chosen paths' printed plate in `design`
/// (its shape, the as-printed distance, every trace and, with `config.robustness`, the
/// perturbed draws). A solve that does not settle within its bounds is a warning to
/// `observer`, not an error. Fails on an unknown or failing plugin.
pub fn print_paths(
    design: &mut Design,
    material: &Material,
    config: &DesignConfig,
    observer: &dyn Observer,
) -> Result<PathsFile> {
    let registry =
        PluginRegistry::discover(&config.paths.plugin_dirs, &config.paths.plugin_search_path)?;
    let trajectory = registry.trajectory(&config.paths.trajectory)?;
    let ordering = registry.ordering(&config.paths.ordering)?;
    let follow = FollowOptions {
        max_corrections: config.path_corrections,
        ..FollowOptions::default()
    };
    let printed = AsPrintedOptions {
        robustness: config.robustness.then(RobustnessOptions::default),
        ..AsPrintedOptions::default()
    };
    observer.phase_started(Phase::Paths);
    let followed = as_printed::follow_field(
        &FollowInputs {
            target: &design.target,
            plate: &design.plate,
            material,
            trajectory: &trajectory,
            ordering: &ordering,
        },
        &printed,
        &follow,
        |trace| observer.trace(&trace.distance),
    )?;
    observer.phase_finished(Phase::Paths);
    for warning in unsettled(&followed.printed, &printed) {
        observer.warning(&warning);
    }
    let report = &mut design.report;
    report.timings_s.trajectories = followed.toolpaths.trajectory_s;
    report.timings_s.ordering = followed.toolpaths.ordering_s;
    record_as_printed(report, &followed.printed);
    if let Some(r) = report.as_printed.as_mut() {
        r.chosen_trace = followed.chosen;
        r.traces = followed
            .traces
            .iter()
            .map(|t| report::TraceReport {
                distance: t.distance.clone(),
                mean_turn_deg: t.mean_turn_deg,
            })
            .collect();
    }
    design.simulated_as_printed = Some(followed.printed.equilibrium.positions);
    // The model the paths were traced for: it was built from this plate before.
    let model = crate::simulate::ShellModel::of_plate(&design.plate, material)
        .map_err(|e| crate::Error::computation("as printed", e.to_string()))?;
    super::record_feasibility(design, &model, config);
    Ok(followed.toolpaths.paths)
}

/// The warnings of an as-printed solve (and its robustness draws) that stopped at their
/// bounds.
pub fn unsettled(printed: &AsPrinted, options: &AsPrintedOptions) -> Vec<Warning> {
    let mut warnings = Vec::new();
    if !printed.equilibrium.converged {
        warnings.push(Warning::AsPrintedUnsettled {
            max_iterations: options.newton.max_iterations,
            time_limit_s: options.newton.time_limit_s,
            iterations: printed.equilibrium.iterations,
        });
    }
    if let Some(r) = &printed.robustness {
        if r.converged_draws < r.draws.len() {
            warnings.push(Warning::RobustnessUnsettled {
                unsettled: r.draws.len() - r.converged_draws,
                draws: r.draws.len(),
            });
        }
    }
    warnings
}

/// Writes the as-printed figures of `printed` (distance, solve, timings, robustness draws)
/// into `report`.
fn record_as_printed(report: &mut Report, printed: &AsPrinted) {
    report.distance_as_printed = Some(printed.distance.clone());
    report.as_printed = Some(report::AsPrintedReport {
        faces_filled_from_nearest: printed.filled_per_layer.iter().sum(),
        filled_per_layer: printed.filled_per_layer.clone(),
        newton_iterations: printed.equilibrium.iterations,
        converged: printed.equilibrium.converged,
        stable: printed.equilibrium.stable,
        ..report::AsPrintedReport::default()
    });
    let robust_s = printed.robustness.as_ref().map_or(0.0, |r| r.seconds);
    report.timings_s.as_printed = printed.seconds - robust_s;
    report.timings_s.robustness = robust_s;
    report.robustness = printed
        .robustness
        .as_ref()
        .map(|r| report::RobustnessReport {
            draws: r.draws.len(),
            direction_noise_deg: r.options.direction_noise_deg,
            lambda_scatter_pct: 100.0 * r.options.lambda_scatter,
            seed: r.options.seed,
            p90: r.p90.clone(),
            distances: r.draws.clone(),
            converged_draws: r.converged_draws,
        });
}
