//! The `shrink-morph` executable: parses the command line, runs it, and turns every failure
//! (including a panic) into one `error:` line and the exit code of CONTRACT.md.

mod commands;
mod failure_log;

use clap::Parser;
use commands::args::Cli;
use std::process::ExitCode;

fn main() -> ExitCode {
    // A panic must never print a backtrace to a user: keep its message for one error line.
    std::panic::set_hook(Box::new(|_| {}));
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap formats usage errors itself ("error: …", exit 2) and help/version (exit 0).
            let _ = e.print();
            let code = e.exit_code() as u8;
            if code != 0 {
                let text = e.render().to_string();
                let first = text.lines().next().unwrap_or("");
                failure_log::record(code, first.trim_start_matches("error: "));
            }
            return ExitCode::from(code);
        }
    };
    match std::panic::catch_unwind(|| commands::run(&cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {e}");
            let code = e.exit_code() as u8;
            failure_log::record(code, &e.to_string());
            ExitCode::from(code)
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            let message = format!(
                "internal error (please report it): {}",
                what.replace('\n', " ")
            );
            eprintln!("error: {message}");
            failure_log::record(1, &message);
            ExitCode::from(1)
        }
    }
}
