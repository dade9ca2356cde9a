//! Why a plugin library is refused, and why a plugin's returned value is rejected.

use super::PluginKind;
use shrink_morph_plugin_api::{
    ABI_VERSION, ENTRY_SYMBOL, KIND_ORDERING, KIND_TRAJECTORY, OLDEST_ABI_VERSION,
};
use std::path::PathBuf;

/// Why a plugin file was not loaded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RefusalReason {
    /// The system loader could not open it (its message attached).
    #[error("not a loadable shared library ({0})")]
    NotLoadable(String),
    /// It has no entry-point symbol.
    #[error("not a shrink-morph plugin: no `{ENTRY_SYMBOL}` symbol")]
    NoEntryPoint,
    /// The entry point returned a null descriptor.
    #[error("`{ENTRY_SYMBOL}` returned a null descriptor")]
    NullDescriptor,
    /// Built against another plugin ABI version.
    #[error("plugin ABI version {0}, but this shrink-morph supports versions {OLDEST_ABI_VERSION} to {ABI_VERSION}")]
    AbiVersion(u32),
    /// The descriptor's kind is neither trajectory nor ordering.
    #[error("unknown plugin kind {0} (expected {KIND_TRAJECTORY} = trajectory or {KIND_ORDERING} = ordering)")]
    UnknownKind(u32),
    /// The descriptor has no name.
    #[error("the descriptor has no name")]
    NoName,
    /// The name is empty, too long or has characters outside `[A-Za-z0-9._-]`.
    #[error("plugin name `{0}` is not 1 to 64 ASCII letters, digits, `-`, `_` or `.`")]
    BadName(String),
    /// The descriptor has no version string.
    #[error("plugin `{0}` has no version string")]
    NoVersion(String),
    /// A function its kind needs is missing from the descriptor.
    #[error("{kind} plugin `{name}` lacks one of its functions in the descriptor")]
    Incomplete {
        /// The plugin's kind.
        kind: PluginKind,
        /// The plugin's name.
        name: String,
    },
    /// An earlier file already provides a plugin of this name.
    #[error("duplicate plugin name `{name}`, already provided by {}", first.display())]
    Duplicate {
        /// The plugin's name.
        name: String,
        /// The file that provides it.
        first: PathBuf,
    },
}

/// A value a plugin returned that breaks the ABI's contract (the host checks every one).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidOutput {
    /// More curves or points than any plate could need.
    #[error("returned an implausible size ({curves} curves, {points} points)")]
    ImplausibleSize {
        /// Curves returned.
        curves: usize,
        /// Points returned.
        points: usize,
    },
    /// Null arrays with a non-zero curve count.
    #[error("returned curves with null arrays")]
    NullCurveArrays,
    /// The offsets do not start at 0 and end at the point count.
    #[error("returned curve offsets from {first} to {last} for {points} points")]
    OffsetRange {
        /// First offset.
        first: usize,
        /// Last offset.
        last: usize,
        /// Points returned.
        points: usize,
    },
    /// A curve with fewer than two points, or past the end.
    #[error(
        "returned curve {curve} with offsets {start}..{end} (every curve needs 2 points or more)"
    )]
    ShortCurve {
        /// Curve index.
        curve: usize,
        /// Its first offset.
        start: usize,
        /// Its end offset.
        end: usize,
    },
    /// A NaN or infinite coordinate.
    #[error("returned a non-finite coordinate (curve {curve}, point {point}: {xy:?})")]
    NonFinite {
        /// Curve index.
        curve: usize,
        /// Point index in the curve.
        point: usize,
        /// The coordinates (mm).
        xy: [f64; 2],
    },
    /// A point beyond the plate's bounding box and its tolerance.
    #[error(
        "returned a point outside the plate (curve {curve}, point {point}: [{:.3}, {:.3}] mm; \
         plate spans [{:.3}, {:.3}]–[{:.3}, {:.3}] mm)",
        xy[0], xy[1], low[0], low[1], high[0], high[1]
    )]
    OutsidePlate {
        /// Curve index.
        curve: usize,
        /// Point index in the curve.
        point: usize,
        /// The point (mm).
        xy: [f64; 2],
        /// The plate's bounding box, low corner (mm).
        low: [f64; 2],
        /// High corner (mm).
        high: [f64; 2],
    },
    /// The order does not cover the curves given.
    #[error("returned an order of {returned} curves for {expected}")]
    OrderLength {
        /// Entries returned.
        returned: usize,
        /// Curves given.
        expected: usize,
    },
    /// Null order or reversal arrays.
    #[error("returned null arrays")]
    NullOrderArrays,
    /// An order entry that is not a curve index.
    #[error("returned an invalid permutation: position {position} holds curve {curve} of {count}")]
    NotACurve {
        /// Position in the order.
        position: usize,
        /// The entry.
        curve: usize,
        /// Curves given.
        count: usize,
    },
    /// A curve ordered twice.
    #[error("returned an invalid permutation: curve {curve} appears twice (again at position {position})")]
    Repeated {
        /// The curve.
        curve: usize,
        /// Its second position.
        position: usize,
    },
    /// A reversal flag other than 0 or 1.
    #[error("returned reversal flag {flag} for curve {curve} (expected 0 or 1)")]
    ReversalFlag {
        /// The flag.
        flag: u8,
        /// The curve.
        curve: usize,
    },
}
