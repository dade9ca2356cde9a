//! Calibration (METHOD.md "Calibration", paper §4): test bars to print, and fitting a
//! material profile from the bars measured after activation.

pub mod fit;

pub use fit::{fit_material, read_measurements, FitOutcome, Measurements, Sample};
