//! The commands of CONTRACT.md, one module each; `main.rs` parses the command line and
//! dispatches here.

pub mod simulate;
