//! The typed error of the safe plugin functions ([`crate::TrajectoryFn`],
//! [`crate::OrderingFn`]). At the C boundary the glue turns it into the error message the ABI
//! carries: its `Display`, which is all a host ever sees.

use crate::OptionError;

/// Why a plugin call produced no result.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PluginError {
    /// The request breaks the ABI contract or the plugin's preconditions (null or malformed
    /// arrays, non-finite input, unknown or malformed options): the caller must change it.
    #[error("{0}")]
    InvalidRequest(String),
    /// The request was acceptable but the plugin could not compute a result for it.
    #[error("{0}")]
    Failed(String),
    /// The plugin panicked; the panic's message and location (set by the glue only).
    #[error("panicked: {0}")]
    Panicked(String),
}

impl From<OptionError> for PluginError {
    fn from(e: OptionError) -> Self {
        PluginError::InvalidRequest(e.0)
    }
}
