//! commands: one module per `shrink-morph` subcommand (CONTRACT.md "Commands").

pub mod plugins;
