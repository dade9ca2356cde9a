//! Fitting λ1, λ2, λ3 and Δλ from measured bars: λ = l/l0 per dimension, averaged, and
//! Δλ = h·λ3·λ1·κ with h the printed thickness and κ the curvature of the bent bar.

use super::{fnum, toml_string};
use crate::profiles::{self, Material};
use crate::{Error, Result};
use serde::Deserialize;
use std::fmt::Write;
use std::path::Path;

/// Contents of a measurements file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurements {
    /// Thickness of the printed bars before activation (mm).
    pub printed_thickness_mm: f64,
    /// Name of the fitted material (default: "Fitted PLA").
    #[serde(default)]
    pub name: Option<String>,
    /// Material profile whose print settings the bars were printed with (default
    /// `generic-pla`): its temperatures, layers and spacing are copied into the output.
    #[serde(default)]
    pub base_material: Option<String>,
    /// Measured bars.
    #[serde(rename = "sample")]
    pub samples: Vec<Sample>,
}

/// One measured bar. Curvature is given directly or as chord and sagitta of the arc.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sample {
    /// Length along the paths before heating (mm).
    pub length_before_mm: f64,
    /// Length along the paths after heating (mm).
    pub length_after_mm: f64,
    /// Width across the paths before (mm).
    pub width_before_mm: f64,
    /// Width across the paths after (mm).
    pub width_after_mm: f64,
    /// Thickness before (mm).
    pub thickness_before_mm: f64,
    /// Thickness after (mm).
    pub thickness_after_mm: f64,
    /// Curvature of the bent bar (1/mm).
    #[serde(default)]
    pub curvature_per_mm: Option<f64>,
    /// Chord of the bent bar's arc (mm), with `sagitta_mm`.
    #[serde(default)]
    pub chord_mm: Option<f64>,
    /// Height of the arc over its chord (mm), with `chord_mm`.
    #[serde(default)]
    pub sagitta_mm: Option<f64>,
}

/// A fitted material, its TOML text and the warnings raised on the way.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// The fitted material.
    pub material: Material,
    /// The profile as written, with the spread of each value in comments.
    pub toml: String,
    /// Doubts about the data that did not stop the fit.
    pub warnings: Vec<String>,
}

/// Reads a measurements file; errors name the file and line.
pub fn read_measurements(path: &Path) -> Result<Measurements> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
    toml::from_str(&text).map_err(|e| {
        let line = e
            .span()
            .map(|s| {
                format!(
                    "line {}: ",
                    text[..s.start.min(text.len())].matches('\n').count() + 1
                )
            })
            .unwrap_or_default();
        Error::input(
            path,
            format!("{line}{}", e.message().trim().replace('\n', " ")),
        )
    })
}

fn mean_and_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 {
        values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// Curvature of a circular arc from its chord and sagitta: R = (c²/4 + s²) / (2s).
pub fn curvature_from_chord(chord_mm: f64, sagitta_mm: f64) -> f64 {
    2.0 * sagitta_mm / (chord_mm * chord_mm / 4.0 + sagitta_mm * sagitta_mm)
}

/// Fits a material from measurements; `path` names the measurements file in errors.
pub fn fit_material(m: &Measurements, path: &Path) -> Result<FitOutcome> {
    let bad = |msg: String| Error::input(path, msg);
    if !(m.printed_thickness_mm.is_finite() && m.printed_thickness_mm > 0.0) {
        return Err(bad(format!(
            "printed_thickness_mm must be positive, got {}",
            m.printed_thickness_mm
        )));
    }
    if m.samples.is_empty() {
        return Err(bad("no [[sample]] given".into()));
    }
    let mut warnings = Vec::new();
    if m.samples.len() == 1 {
        warnings.push(
            "only one sample: the spread of the constants is unknown; measure at least three bars"
                .into(),
        );
    }
    let mut ratios = Vec::with_capacity(m.samples.len());
    for (i, s) in m.samples.iter().enumerate() {
        ratios.push(sample_ratios(i + 1, s, path, &mut warnings)?);
    }
    let h = m.printed_thickness_mm;
    let fit = Fit::of(&ratios, h);
    let (lambda1, lambda2) = (fit.lambda1.mean, fit.lambda2.mean);
    if lambda2 <= lambda1 {
        return Err(bad(format!(
            "the width ratio ({lambda2:.4}) is not larger than the length ratio ({lambda1:.4})"
        )));
    }
    let base_name = m.base_material.as_deref().unwrap_or("generic-pla");
    let base = profiles::load_material(base_name)?;
    let printed = base.printed_thickness_mm();
    if (printed - h).abs() > 0.05 * h {
        warnings.push(format!(
            "printed_thickness_mm is {h} but base material `{base_name}` prints {printed} mm: its print settings may not be those of the bars"
        ));
    }
    let t = profile_toml(m, path, base_name, &base, &fit);
    // Parsing our own output back guarantees it is a valid profile.
    let material = profiles::parse_material(&t, path)?;
    Ok(FitOutcome {
        material,
        toml: t,
        warnings,
    })
}

/// One bar's ratios after/before heating and its curvature.
struct Ratios {
    along: f64,
    across: f64,
    thickness: f64,
    curvature_per_mm: f64,
}

/// Checks sample `n` and returns its ratios; a width that shrank is a warning. Errors name
/// `path`.
fn sample_ratios(n: usize, s: &Sample, path: &Path, warnings: &mut Vec<String>) -> Result<Ratios> {
    let bad = |msg: String| Error::input(path, msg);
    for (key, v) in [
        ("length_before_mm", s.length_before_mm),
        ("length_after_mm", s.length_after_mm),
        ("width_before_mm", s.width_before_mm),
        ("width_after_mm", s.width_after_mm),
        ("thickness_before_mm", s.thickness_before_mm),
        ("thickness_after_mm", s.thickness_after_mm),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(format!("sample {n}: {key} must be positive, got {v}")));
        }
    }
    if s.length_after_mm >= s.length_before_mm {
        return Err(bad(format!(
            "sample {n}: length after ({} mm) is not shorter than before ({} mm): bars must shrink along their paths (was it measured across?)",
            s.length_after_mm, s.length_before_mm
        )));
    }
    if s.width_after_mm < s.width_before_mm {
        warnings.push(format!(
            "sample {n}: the width shrank ({} → {} mm); PLA usually grows across its paths",
            s.width_before_mm, s.width_after_mm
        ));
    }
    Ok(Ratios {
        along: s.length_after_mm / s.length_before_mm,
        across: s.width_after_mm / s.width_before_mm,
        thickness: s.thickness_after_mm / s.thickness_before_mm,
        curvature_per_mm: sample_curvature(n, s, path)?,
    })
}

/// Sample `n`'s curvature, given directly or as chord and sagitta (not both); zero or
/// positive. Errors name `path`.
fn sample_curvature(n: usize, s: &Sample, path: &Path) -> Result<f64> {
    let bad = |msg: String| Error::input(path, msg);
    let k = match (s.curvature_per_mm, s.chord_mm, s.sagitta_mm) {
        (Some(k), None, None) => k,
        (None, Some(c), Some(h)) => {
            if !(c > 0.0 && h >= 0.0 && h < c) {
                return Err(bad(format!(
                    "sample {n}: chord_mm and sagitta_mm must satisfy 0 ≤ sagitta < chord"
                )));
            }
            curvature_from_chord(c, h)
        }
        (None, None, None) => {
            return Err(bad(format!(
                "sample {n}: give curvature_per_mm, or chord_mm and sagitta_mm"
            )))
        }
        _ => {
            return Err(bad(format!(
                "sample {n}: give either curvature_per_mm or chord_mm with sagitta_mm, not a mix"
            )))
        }
    };
    if !(k.is_finite() && k >= 0.0) {
        return Err(bad(format!(
            "sample {n}: curvature must be zero or positive, got {k}"
        )));
    }
    Ok(k)
}

/// Mean and standard deviation of one fitted quantity over the samples.
struct Spread {
    mean: f64,
    sd: f64,
}

impl Spread {
    fn of(values: impl Iterator<Item = f64>) -> Self {
        let values: Vec<f64> = values.collect();
        let (mean, sd) = mean_and_sd(&values);
        Spread { mean, sd }
    }
}

/// The fitted constants, with `h` the printed thickness (mm).
struct Fit {
    lambda1: Spread,
    lambda2: Spread,
    lambda3: Spread,
    curvature: Spread,
    h: f64,
    /// Δλ = h·λ3·λ1·κ.
    delta_lambda: f64,
}

impl Fit {
    fn of(ratios: &[Ratios], h: f64) -> Self {
        let lambda1 = Spread::of(ratios.iter().map(|r| r.along));
        let lambda2 = Spread::of(ratios.iter().map(|r| r.across));
        let lambda3 = Spread::of(ratios.iter().map(|r| r.thickness));
        let curvature = Spread::of(ratios.iter().map(|r| r.curvature_per_mm));
        let delta_lambda = h * lambda3.mean * lambda1.mean * curvature.mean;
        Fit {
            lambda1,
            lambda2,
            lambda3,
            curvature,
            h,
            delta_lambda,
        }
    }
}

/// The fitted profile: `fit`'s constants with their spread in comments, the stiffness and
/// print settings of `base` (named `base_name`).
fn profile_toml(
    m: &Measurements,
    path: &Path,
    base_name: &str,
    base: &Material,
    fit: &Fit,
) -> String {
    let name = m.name.clone().unwrap_or_else(|| "Fitted PLA".to_string());
    let p = &base.print;
    let h = fit.h;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Fitted by `shrink-morph calibrate fit` from {} sample(s) of {}.",
        m.samples.len(),
        path.display()
    );
    let _ = writeln!(t, "# Print settings copied from `{base_name}`: print with them, or the constants do not hold.");
    let _ = writeln!(t, "name = {}", toml_string(&name));
    let _ = writeln!(t, "calibrated = true\n\n[shrinkage]");
    for (key, spread) in [
        ("lambda1", &fit.lambda1),
        ("lambda2", &fit.lambda2),
        ("lambda3", &fit.lambda3),
    ] {
        let _ = writeln!(
            t,
            "{key} = {}  # standard deviation {:.5}",
            spread.mean, spread.sd
        );
    }
    let _ = writeln!(
        t,
        "# Δλ = h·λ3·λ1·κ with h = {h} mm and κ = {:.6}/mm (standard deviation {:.6})",
        fit.curvature.mean, fit.curvature.sd
    );
    let _ = writeln!(t, "delta_lambda = {}\n\n[stiffness]", fit.delta_lambda);
    let _ = writeln!(
        t,
        "e1 = {}\ne2 = {}\nnu = {}\n\n[print]",
        base.stiffness.e1, base.stiffness.e2, base.stiffness.nu
    );
    let _ = writeln!(
        t,
        "layers = {}\nlayer_height_mm = {}\npath_spacing_mm = {}",
        p.layers, p.layer_height_mm, p.path_spacing_mm
    );
    let _ = writeln!(
        t,
        "nozzle_temperature_c = {}\nfirst_layer_nozzle_temperature_c = {}",
        fnum(p.nozzle_temperature_c),
        fnum(p.first_layer_nozzle_temperature_c)
    );
    let _ = writeln!(
        t,
        "bed_temperature_c = {}\nflow = {}\ndensity_g_cm3 = {}",
        fnum(p.bed_temperature_c),
        fnum(p.flow),
        fnum(p.density_g_cm3)
    );
    let _ = writeln!(t, "# Activated thickness: printed thickness × λ3.");
    let _ = writeln!(t, "simulation_thickness_mm = {}", h * fit.lambda3.mean);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(l: f64, w: f64, t: f64, k: f64) -> Sample {
        Sample {
            length_before_mm: 80.0,
            length_after_mm: 80.0 * l,
            width_before_mm: 20.0,
            width_after_mm: 20.0 * w,
            thickness_before_mm: 0.8,
            thickness_after_mm: 0.8 * t,
            curvature_per_mm: Some(k),
            chord_mm: None,
            sagitta_mm: None,
        }
    }

    fn measurements(samples: Vec<Sample>) -> Measurements {
        Measurements {
            printed_thickness_mm: 0.8,
            name: None,
            base_material: None,
            samples,
        }
    }

    #[test]
    fn fits_the_paper_constants_back() {
        // κ such that Δλ = 0.8 · 1.52 · 0.58 · κ equals the paper's Δλ.
        let k = 0.0226764665509417 / (0.8 * 1.52 * 0.58);
        let m = measurements(vec![
            sample(0.57, 1.07, 1.51, k),
            sample(0.59, 1.09, 1.53, k),
            sample(0.58, 1.08, 1.52, k),
        ]);
        let out = fit_material(&m, Path::new("m.toml")).unwrap();
        let s = &out.material.shrinkage;
        assert!(
            (s.lambda1 - 0.58).abs() < 1e-12
                && (s.lambda2 - 1.08).abs() < 1e-12
                && (s.lambda3 - 1.52).abs() < 1e-12
        );
        assert!((s.delta_lambda - 0.0226764665509417).abs() < 1e-12);
        assert!((out.material.simulation_thickness_mm() - 0.8 * 1.52).abs() < 1e-12);
        assert!(out.toml.contains("standard deviation 0.01000"));
        assert!(out.warnings.is_empty(), "{:?}", out.warnings);
    }

    #[test]
    fn chord_and_sagitta_give_the_circle_curvature() {
        // A 31 mm radius arc over a 40 mm chord.
        let r: f64 = 31.0;
        let c = 40.0;
        let s = r - (r * r - c * c / 4.0).sqrt();
        assert!((curvature_from_chord(c, s) - 1.0 / r).abs() < 1e-12);
    }

    #[test]
    fn inconsistent_measurements_are_refused_or_warned() {
        let err = fit_material(
            &measurements(vec![sample(1.02, 1.08, 1.5, 0.03)]),
            Path::new("m.toml"),
        )
        .unwrap_err();
        assert!(err.to_string().contains("not shorter"), "{err}");
        assert_eq!(err.exit_code(), 2);
        let mut neg = sample(0.58, 1.08, 1.5, 0.03);
        neg.width_after_mm = -1.0;
        assert!(fit_material(&measurements(vec![neg]), Path::new("m.toml"))
            .unwrap_err()
            .to_string()
            .contains("width_after_mm"));
        let one = fit_material(
            &measurements(vec![sample(0.58, 1.08, 1.5, 0.03)]),
            Path::new("m.toml"),
        )
        .unwrap();
        assert!(one.warnings.iter().any(|w| w.contains("only one sample")));
        let mut mixed = sample(0.58, 1.08, 1.5, 0.03);
        mixed.chord_mm = Some(40.0);
        assert!(
            fit_material(&measurements(vec![mixed]), Path::new("m.toml"))
                .unwrap_err()
                .to_string()
                .contains("not a mix")
        );
    }
}
