//! How far the printed plate lands when printing and filament deviate: seeded draws of white
//! direction noise per face and layer and of a scatter of λ1 and λ2, each solved warm-started
//! at the as-printed shape; the 90th percentile of their distances.

use super::plate_model;
use crate::formats::report::{distances, Distance};
use crate::formats::PlateFile;
use crate::mesh::TriMesh;
use crate::profiles::Material;
use crate::simulate::{EquilibriumSolver, NewtonOptions};
use crate::Result;
use nalgebra::Vector3;
use std::time::Instant;

/// Settings of the perturbed solves.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustnessOptions {
    /// Number of draws.
    pub draws: usize,
    /// Standard deviation of the direction noise, per face and layer (degrees).
    pub direction_noise_deg: f64,
    /// Half-width of the uniform scatter of λ1 and λ2 (fraction: 0.03 is ±3 %), one value of
    /// each per draw.
    pub lambda_scatter: f64,
    /// Seed of the draws (the same seed gives the same draws).
    pub seed: u64,
}

impl Default for RobustnessOptions {
    fn default() -> Self {
        RobustnessOptions {
            draws: 5,
            direction_noise_deg: 2.0,
            lambda_scatter: 0.03,
            seed: 1,
        }
    }
}

/// The perturbed solves' distances.
#[derive(Debug, Clone)]
pub struct Robustness {
    /// The settings used.
    pub options: RobustnessOptions,
    /// Distance of each draw.
    pub draws: Vec<Distance>,
    /// Draws whose solve converged within the bounds.
    pub converged_draws: usize,
    /// 90th percentile over the draws of the average and (separately) of the maximum.
    pub p90: Distance,
    /// Wall seconds of all draws.
    pub seconds: f64,
}

/// What the draws perturb.
pub(super) struct Inputs<'a> {
    pub target: &'a TriMesh,
    pub plate: &'a PlateFile,
    pub material: &'a Material,
    /// Printed angles per face and layer (radians).
    pub angles: &'a [Vec<f64>],
    /// The as-printed equilibrium, where every draw starts.
    pub start: &'a [Vector3<f64>],
    pub newton: &'a NewtonOptions,
}

/// Runs the draws with `solver`, the as-printed solve's: every draw's plate has the same
/// mesh, so its symbolic factorization serves them all.
pub(super) fn run(
    inputs: &Inputs<'_>,
    solver: &mut EquilibriumSolver,
    options: &RobustnessOptions,
) -> Result<Robustness> {
    let started = Instant::now();
    let mut rng = SplitMix64(options.seed);
    let sigma = options.direction_noise_deg.to_radians();
    let mut draws = Vec::with_capacity(options.draws);
    let mut converged_draws = 0;
    for _ in 0..options.draws {
        let mut material = inputs.material.clone();
        material.shrinkage.lambda1 *= 1.0 + options.lambda_scatter * rng.uniform();
        material.shrinkage.lambda2 *= 1.0 + options.lambda_scatter * rng.uniform();
        let angles: Vec<Vec<f64>> = inputs
            .angles
            .iter()
            .map(|face| face.iter().map(|a| a + sigma * rng.normal()).collect())
            .collect();
        let mut model = plate_model(inputs.plate, &material)?;
        model.set_layer_angles(&angles)?;
        let zero = vec![0.0; model.vertex_count()];
        let eq = solver.solve(&model, &zero, inputs.start, inputs.newton)?;
        converged_draws += usize::from(eq.converged);
        draws.push(distances(inputs.target, &eq.positions).1);
    }
    let p90 = Distance {
        avg_pct: percentile(draws.iter().map(|d| d.avg_pct).collect(), 0.9),
        max_pct: percentile(draws.iter().map(|d| d.max_pct).collect(), 0.9),
    };
    Ok(Robustness {
        options: options.clone(),
        draws,
        converged_draws,
        p90,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The `q` quantile of `values` by linear interpolation between order statistics (NaN when
/// empty).
fn percentile(mut values: Vec<f64>, q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let pos = q * (values.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    values[lo] + (pos - lo as f64) * (values[hi] - values[lo])
}

/// A small seeded generator (SplitMix64): reproducible draws without a dependency.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    fn unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [−1, 1].
    fn uniform(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }

    /// Standard normal (Box–Muller).
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.unit(), self.unit());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_interpolates_between_order_statistics() {
        let v = vec![5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(percentile(v.clone(), 0.0), 1.0);
        assert_eq!(percentile(v.clone(), 1.0), 5.0);
        assert!((percentile(v.clone(), 0.9) - 4.6).abs() < 1e-12);
        assert_eq!(percentile(vec![2.0], 0.9), 2.0);
        assert!(percentile(Vec::new(), 0.9).is_nan());
    }

    #[test]
    fn draws_are_reproducible_and_have_the_stated_moments() {
        let mut a = SplitMix64(7);
        let mut b = SplitMix64(7);
        let xs: Vec<f64> = (0..20000).map(|_| a.normal()).collect();
        assert!(xs
            .iter()
            .zip((0..20000).map(|_| b.normal()))
            .all(|(x, y)| *x == y));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        let us: Vec<f64> = (0..20000).map(|_| a.uniform()).collect();
        assert!(us.iter().all(|u| (-1.0..=1.0).contains(u)));
        let mean_u = us.iter().sum::<f64>() / us.len() as f64;
        assert!(mean_u.abs() < 0.03);
    }
}
