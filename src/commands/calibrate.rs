//! `shrink-morph calibrate fit`: measurements in, material profile out.

use super::args::CalibrateFitArgs;
use crate::calibrate;
use crate::formats::write_atomic;
use crate::Result;

/// Fits a material from the measurements file and writes it as a profile.
pub fn fit(args: &CalibrateFitArgs, quiet: bool) -> Result<()> {
    let measurements = calibrate::read_measurements(&args.measurements)?;
    let outcome = calibrate::fit_material(&measurements, &args.measurements)?;
    for warning in &outcome.warnings {
        eprintln!("warning: {}: {warning}", args.measurements.display());
    }
    write_atomic(&args.output, |w| w.write_all(outcome.toml.as_bytes()))?;
    if !quiet {
        let s = &outcome.material.shrinkage;
        eprintln!(
            "fitted λ1 = {:.4}, λ2 = {:.4}, λ3 = {:.4}, Δλ = {:.5} → {}",
            s.lambda1,
            s.lambda2,
            s.lambda3,
            s.delta_lambda,
            args.output.display()
        );
    }
    Ok(())
}
