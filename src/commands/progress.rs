//! Progress reporting on stderr for long phases: indicatif bars and spinners, hidden with
//! `--quiet` or when stderr is not a terminal (slicers and CI capture it).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::Duration;

/// Creates progress indicators, or hidden ones when progress is off.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    visible: bool,
}

impl Progress {
    /// Progress shown unless `quiet` or stderr is not a terminal.
    pub fn new(quiet: bool) -> Self {
        Progress {
            visible: !quiet && std::io::stderr().is_terminal(),
        }
    }

    /// A bar counting `total` steps of a phase.
    pub fn bar(&self, phase: &str, total: u64) -> ProgressBar {
        let bar = ProgressBar::with_draw_target(Some(total), self.target());
        bar.set_style(
            ProgressStyle::with_template("{prefix:>14} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(phase.to_string());
        bar
    }

    /// A spinner for a phase of unknown length (iterative solves): set its message to the
    /// current iteration and residual.
    pub fn spinner(&self, phase: &str) -> ProgressBar {
        let spinner = ProgressBar::with_draw_target(None, self.target());
        spinner.set_style(
            ProgressStyle::with_template("{prefix:>14} {spinner} {msg} ({elapsed})")
                .expect("valid template"),
        );
        spinner.set_prefix(phase.to_string());
        spinner.enable_steady_tick(Duration::from_millis(120));
        spinner
    }

    fn target(&self) -> ProgressDrawTarget {
        if self.visible {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        }
    }
}
