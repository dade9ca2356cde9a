//! Typed errors of the library and the exit codes they map to (CONTRACT.md "Exit codes").
//!
//! Every error carries what a user needs on one line: the file (or option) at fault and the
//! problem. The binary prints `error: <Display>` and exits with [`Error::exit_code`].

use std::path::{Path, PathBuf};

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Every way shrink-morph can fail.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file given by the user is missing, unreadable or invalid (exit code 2).
    #[error("{}: {message}", path.display())]
    Input {
        /// The offending file.
        path: PathBuf,
        /// What is wrong with it, including the line or key where known.
        message: String,
    },
    /// The invocation itself is wrong: a bad option value, an unknown name (exit code 2).
    #[error("{0}")]
    Usage(String),
    /// The computation did not succeed: no convergence, a failing plugin (exit code 1).
    #[error("{stage}: {message}")]
    Computation {
        /// Pipeline stage that failed (`simulate`, `flatten`, plugin name, …).
        stage: String,
        /// What went wrong.
        message: String,
    },
}

impl Error {
    /// An invalid or unreadable input file.
    pub fn input(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::Input {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }

    /// A wrong invocation (bad option value, unknown profile name, …).
    pub fn usage(message: impl Into<String>) -> Self {
        Error::Usage(message.into())
    }

    /// A failed computation in `stage`.
    pub fn computation(stage: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Computation {
            stage: stage.into(),
            message: message.into(),
        }
    }

    /// An I/O failure on `path`, reading or writing; the user must fix the path (exit 2).
    pub fn io(path: impl AsRef<Path>, err: &std::io::Error) -> Self {
        let message = match err.kind() {
            std::io::ErrorKind::NotFound => "no such file or directory".to_string(),
            std::io::ErrorKind::PermissionDenied => "permission denied".to_string(),
            _ => err.to_string(),
        };
        Error::input(path, message)
    }

    /// Process exit code for this error: 2 for bad input or invocation, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input { .. } | Error::Usage(_) => 2,
            Error::Computation { .. } => 1,
        }
    }
}
