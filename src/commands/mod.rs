//! The subcommands of CONTRACT.md: each parses nothing itself (see [`args`]) and calls the
//! pipeline stages in order. [`run`] dispatches one parsed command line.

pub mod args;
pub mod cache;
pub mod calibrate;
pub mod design;
pub mod plugins;
pub mod post_process;
pub mod progress;
pub mod report;
pub mod simulate;
pub mod toolpaths;

use args::{CalibrateCommand, Cli, Command};
use shrink_morph::{Error, Result};

/// Runs one parsed command line.
pub fn run(cli: &Cli) -> Result<()> {
    if let Some(threads) = cli.threads {
        if threads == 0 {
            return Err(Error::usage("--threads must be at least 1"));
        }
        // Only the first call can configure the global pool; a second one (tests calling
        // `run` repeatedly) keeps the existing pool, which is harmless.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global();
    }
    shrink_morph::on_pool_thread(|| match &cli.command {
        Command::Design(a) => design::run(a, cli.quiet),
        Command::Simulate(a) => simulate::run(a, cli.quiet).map(|_| ()),
        Command::Toolpaths(a) => toolpaths::run(a, cli.quiet),
        Command::PostProcess(a) => post_process::run(a, cli.quiet),
        Command::Calibrate(CalibrateCommand::Print(a)) => calibrate::print(a, cli.quiet),
        Command::Calibrate(CalibrateCommand::Fit(a)) => calibrate::fit(a, cli.quiet),
        Command::Plugins(a) => plugins::run(&a.plugin_dirs),
        Command::Report(a) => report::run(a, cli.quiet),
    })
}
