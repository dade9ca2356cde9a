//! The `shrink-morph` executable: parses the command line, runs it, and turns every failure
//! (including a panic) into one `error:` line and the exit code of CONTRACT.md.

use clap::Parser;
use shrink_morph::commands::{self, args::Cli};
use std::process::ExitCode;

fn main() -> ExitCode {
    // A panic must never print a backtrace to a user: keep its message for one error line.
    std::panic::set_hook(Box::new(|_| {}));
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap formats usage errors itself ("error: …", exit 2) and help/version (exit 0).
            let _ = e.print();
            return ExitCode::from(e.exit_code() as u8);
        }
    };
    match std::panic::catch_unwind(|| commands::run(&cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            eprintln!(
                "error: internal error (please report it): {}",
                what.replace('\n', " ")
            );
            ExitCode::from(1)
        }
    }
}
