//! Calibration (METHOD.md "Calibration", paper §4): test bars to print ([`print`](mod@print)) and
//! fitting a material profile from the bars measured after activation ([`fit`]).

pub mod fit;
pub(crate) mod print;

pub use fit::{fit_material, read_measurements, FitOutcome, Measurements, Sample};
pub use print::{calibration_print, Bar, CalibrationPrint, CalibrationRequest};

/// A float that TOML reads as a float (always with a decimal point).
pub(crate) fn fnum(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{v:.1}")
    } else {
        format!("{v}")
    }
}

/// A TOML basic string.
pub(crate) fn toml_string(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}
