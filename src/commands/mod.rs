//! The subcommands of CONTRACT.md: each parses nothing itself (see [`args`]) and calls the
//! pipeline stages in order. [`run`] dispatches one parsed command line.

pub mod args;
pub mod cache;
pub mod calibrate;
pub mod design;
pub mod plugins;
pub mod post_process;
pub mod simulate;
pub mod toolpaths;

use crate::{Error, Result};
use args::{CalibrateCommand, Cli, Command};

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
    on_pool_thread(|| match &cli.command {
        Command::Design(a) => design::run(a, cli.quiet),
        Command::Simulate(a) => simulate::run(a, cli.quiet).map(|_| ()),
        Command::Toolpaths(a) => toolpaths::run(a, cli.quiet),
        Command::PostProcess(a) => post_process::run(a, cli.quiet),
        Command::Calibrate(CalibrateCommand::Print(a)) => calibrate::print(a, cli.quiet),
        Command::Calibrate(CalibrateCommand::Fit(a)) => calibrate::fit(a, cli.quiet),
        Command::Plugins(a) => plugins::run(&a.plugin_dirs),
    })
}

/// Runs `work` on a worker thread of rayon's global pool and returns its result (a panic in
/// it resumes on the caller). Every stage splits its per-element loops with rayon, thousands
/// of loops per design. Called from outside the pool, each loop hands its work to the pool
/// and sleeps until it is done (a futex wake and wait, tens of µs on this VM); from a worker
/// it starts at once on the calling thread. Measured on the saddle, alternating runs:
/// flattening 0.0169–0.0195 s → 0.0144–0.0157 s, θ2 optimization 4.30–4.47 s → 3.67–3.78 s.
///
/// It first makes the allocator keep freed memory ([`keep_freed_memory`]).
pub fn on_pool_thread<R: Send>(work: impl FnOnce() -> R + Send) -> R {
    keep_freed_memory();
    // `scope` runs its closure on a worker, injecting it into the global pool when the
    // calling thread is not one.
    rayon::scope(|_| work())
}

/// Makes glibc's allocator keep freed memory for reuse instead of returning each large block
/// to the system. By default a block of 128 KiB or more is mapped on allocation and unmapped
/// on free (the threshold adapts only gradually), so the buffers that every Newton iteration
/// allocates anew (per-task Hessian accumulators, right-hand sides) are faulted in page by
/// page each time. Measured on the saddle's flattening, single runs: 4049 → 2134 page
/// faults, 0.0175–0.0236 s → 0.0163–0.0197 s. Done once per process; elsewhere than glibc
/// it does nothing.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // Blocks up to 64 MiB come from the heap; up to 256 MiB of free heap is kept.
            // SAFETY: mallopt only changes allocator parameters; it is called before the
            // work it tunes, and glibc serializes it against concurrent allocations.
            unsafe {
                libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
                libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
            }
        });
    }
}
