//! Rest forms of a printed stack of layers (classical lamination with eigenstrains, written
//! on metrics): the rest metric ā and rest curvature B̄ a face takes when each of its layers
//! has its own path direction.
//!
//! Layer k (bottom first, equal thickness h/n, z from −h/2 to h/2) at angle ψ_k from the
//! face's θ1 has, at height z, the rest metric (path frame of θ1)
//! `g_k(z) = R(ψ_k) diag(λ1²(z), λ2²) R(ψ_k)ᵀ`, with `λ1²(z) = λ1² − 2·λ1·Δλ·z/h`: the
//! metric along the paths varies linearly through the thickness, the first-order reading of
//! METHOD.md's Δλ (lower layers shrink less). The plate's metric at height z is `ā + 2z·B̄`
//! (B̄ = ½∂g/∂z, the sign convention of the element's shape operator). Each layer's strain is
//! measured in its own frame, as the element measures the plate's, `ε = S·(Rᵀ(ā + 2zB̄ − g_k)R)`
//! in Voigt form with `S = diag(1/λ1², 1/λ2²)`, and weighed by the orthotropic norm C of the
//! material in that frame. Force and moment balance through the thickness is the stationarity
//! of `Σ_k ∫ εᵀCε dz` in (ā, B̄): a 6 × 6 symmetric positive definite system.
//!
//! A uniform stack (every ψ_k = 0) gives METHOD.md §3's forms exactly: ā = diag(λ1², λ2²),
//! B̄00 = −Δλ·λ1/h. A stack whose angle grows upward twists with B̄01 of the sign of
//! (λ1² − λ2²)·θ2: the top layer, shorter along its own paths, pulls the surface towards its
//! top side along the diagonal its paths lean to. METHOD.md §3 writes the opposite sign
//! (`docs/method.md`, laminate rest forms).

use super::dual::{Dual, Real};
use nalgebra::Matrix3;

/// A symmetric 2×2 form in the path frame of θ1, as `[x00, x11, x01]`.
pub type Sym2 = [f64; 3];

/// Rest metric and rest curvature of a face (path frame of θ1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestForms {
    /// Rest metric ā (dimensionless).
    pub metric: Sym2,
    /// Rest second fundamental form B̄ (mm⁻¹).
    pub curvature: Sym2,
}

impl RestForms {
    /// METHOD.md §3's forms of a plate whose layers all follow θ1.
    pub fn uniform(lam: &Laminate) -> Self {
        let (l1, l2) = (lam.lambda1, lam.lambda2);
        RestForms {
            metric: [l1 * l1, l2 * l2, 0.0],
            curvature: [-lam.delta_lambda * l1 / lam.thickness_mm, 0.0, 0.0],
        }
    }
}

/// The material constants of a stack, shared by every face.
#[derive(Debug, Clone, PartialEq)]
pub struct Laminate {
    /// Length ratio along the paths at mid-thickness.
    pub lambda1: f64,
    /// Length ratio across the paths.
    pub lambda2: f64,
    /// Through-thickness variation of λ1 (METHOD.md's Δλ).
    pub delta_lambda: f64,
    /// Simulation thickness h (mm).
    pub thickness_mm: f64,
    /// Orthotropic norm C of one layer in its own path frame (Voigt, 3×3).
    pub norm: Matrix3<f64>,
}

/// Height `t_k` of layer `k` (0-based) of `n` in the designed field θ1 + t_k·θ2.
pub use shrink_morph_geometry::layer_fraction;

impl Laminate {
    /// Rest forms of a face whose layers (bottom first) lie at `offsets_rad` from θ1.
    /// An empty stack has no rest forms: the uniform ones are returned.
    pub fn rest_forms(&self, offsets_rad: &[f64]) -> RestForms {
        if offsets_rad.is_empty() {
            return RestForms::uniform(self);
        }
        let (a, b) = self.solve(offsets_rad);
        RestForms {
            metric: a,
            curvature: b,
        }
    }

    /// Rest forms of the designed stack of `layers` layers at θ1 + t_k·θ2, and their
    /// derivatives with respect to θ2 (exact, forward mode).
    pub fn designed(&self, layers: usize, theta2_rad: f64) -> (RestForms, RestForms) {
        let n = layers.max(1);
        let theta2 = Dual::<1>::variable(theta2_rad, 0);
        let psi: Vec<Dual<1>> = (0..n).map(|k| theta2 * layer_fraction(k, n)).collect();
        let (a, b) = self.solve(&psi);
        let value = |v: [Dual<1>; 3]| v.map(|x| x.re);
        let slope = |v: [Dual<1>; 3]| v.map(|x| x.eps[0]);
        (
            RestForms {
                metric: value(a),
                curvature: value(b),
            },
            RestForms {
                metric: slope(a),
                curvature: slope(b),
            },
        )
    }

    /// Stationary point of the stack energy in (ā, B̄) for layer angles `psi` (bottom first).
    fn solve<T: Real>(&self, psi: &[T]) -> ([T; 3], [T; 3]) {
        let n = psi.len();
        let h = self.thickness_mm;
        let s = [
            1.0 / (self.lambda1 * self.lambda1),
            1.0 / (self.lambda2 * self.lambda2),
        ];
        // Voigt strain of the layer's own rest metric at height z: e0 + z·e1.
        let e0 = [1.0, 1.0, 0.0];
        let e1 = [-2.0 * self.delta_lambda / (self.lambda1 * h), 0.0, 0.0];
        let zero = T::constant(0.0);
        let mut m = [[zero; 6]; 6];
        let mut r = [zero; 6];
        for (k, &angle) in psi.iter().enumerate() {
            let lo = -0.5 * h + h * k as f64 / n as f64;
            let hi = lo + h / n as f64;
            // ∫1, ∫z, ∫z² over the layer.
            let m0 = hi - lo;
            let m1 = 0.5 * (hi * hi - lo * lo);
            let m2 = (hi * hi * hi - lo * lo * lo) / 3.0;
            let l = strain_map(angle, s);
            // CL (3×3) and P = LᵀCL.
            let cl: [[T; 3]; 3] = std::array::from_fn(|i| {
                std::array::from_fn(|j| {
                    (0..3).fold(zero, |acc, q| acc + l[q][j] * self.norm[(i, q)])
                })
            });
            for i in 0..3 {
                for j in 0..3 {
                    let p = (0..3).fold(zero, |acc, q| acc + l[q][i] * cl[q][j]);
                    m[i][j] = m[i][j] + p * m0;
                    m[i][3 + j] = m[i][3 + j] + p * (2.0 * m1);
                    m[3 + i][j] = m[3 + i][j] + p * (2.0 * m1);
                    m[3 + i][3 + j] = m[3 + i][3 + j] + p * (4.0 * m2);
                }
                // (CL)ᵀ e integrated: Lᵀ C (m0·e0 + m1·e1) and 2 Lᵀ C (m1·e0 + m2·e1).
                for q in 0..3 {
                    r[i] = r[i] + cl[q][i] * (m0 * e0[q] + m1 * e1[q]);
                    r[3 + i] = r[3 + i] + cl[q][i] * (2.0 * (m1 * e0[q] + m2 * e1[q]));
                }
            }
        }
        let u = solve_spd6(m, r);
        ([u[0], u[1], u[2]], [u[3], u[4], u[5]])
    }
}

/// The linear map from a symmetric form X (path frame of θ1, `[x00, x11, x01]`) to the Voigt
/// strain `S·(RᵀXR)` of a layer at angle `psi` (rows: strain components).
fn strain_map<T: Real>(psi: T, s: [f64; 2]) -> [[T; 3]; 3] {
    let (sn, cs) = psi.sin_cos();
    let (cc, ss, sc) = (cs * cs, sn * sn, sn * cs);
    // Y = RᵀXR with R's columns the layer's path direction (c, s) and (−s, c).
    let y = [
        [cc, ss, sc * 2.0],
        [ss, cc, -(sc * 2.0)],
        [-sc, sc, cc - ss],
    ];
    let weight = [s[0], s[1], s[0] + s[1]];
    std::array::from_fn(|i| y[i].map(|v| v * weight[i]))
}

/// Solves the symmetric positive definite 6×6 system `m·u = r` (Gaussian elimination; no
/// pivoting is needed for a positive definite matrix).
fn solve_spd6<T: Real>(mut m: [[T; 6]; 6], mut r: [T; 6]) -> [T; 6] {
    for c in 0..6 {
        let pivot = m[c];
        for row in c + 1..6 {
            let f = m[row][c] / pivot[c];
            for (x, p) in m[row].iter_mut().zip(&pivot).skip(c) {
                *x = *x - f * *p;
            }
            r[row] = r[row] - f * r[c];
        }
    }
    let mut u = [T::constant(0.0); 6];
    for c in (0..6).rev() {
        let tail = (c + 1..6).fold(T::constant(0.0), |acc, j| acc + m[c][j] * u[j]);
        u[c] = (r[c] - tail) / m[c][c];
    }
    u
}

#[cfg(test)]
mod tests {
    use super::*;

    /// METHOD.md's default material.
    fn laminate() -> Laminate {
        let (e1, e2, nu) = (10.0f64, 1.0f64, 0.4f64);
        let g = (e1 * e2).sqrt();
        #[rustfmt::skip]
        let norm = Matrix3::new(
            e1, nu * g, 0.0,
            nu * g, e2, 0.0,
            0.0, 0.0, 0.5 * (1.0 - nu) * g,
        ) / (1.0 - nu * nu);
        Laminate {
            lambda1: 0.58,
            lambda2: 1.08,
            delta_lambda: 0.0226764665509417,
            thickness_mm: 1.218,
            norm,
        }
    }

    fn close(a: &Sym2, b: &Sym2, tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn uniform_stack_gives_the_linear_model_exactly() {
        let lam = laminate();
        let uniform = RestForms::uniform(&lam);
        for n in [1, 2, 10, 30] {
            let forms = lam.rest_forms(&vec![0.0; n]);
            assert!(
                close(&forms.metric, &uniform.metric, 1e-12),
                "{n}: {forms:?}"
            );
            assert!(
                close(&forms.curvature, &uniform.curvature, 1e-12),
                "{n}: {forms:?}"
            );
            let (designed, _) = lam.designed(n, 0.0);
            assert!(close(&designed.metric, &uniform.metric, 1e-12));
        }
        // A ribbon with parallel paths curls along them at Δλ/(λ1·h) (METHOD.md §3 (b)).
        let kappa = -uniform.curvature[0] / uniform.metric[0];
        assert!((kappa - 0.0226764665509417 / (0.58 * 1.218)).abs() < 1e-12);
    }

    #[test]
    fn a_stack_turned_as_a_whole_turns_its_forms() {
        // Every layer at the same φ: the uniform forms rotated by φ.
        let lam = laminate();
        let phi = 0.6f64;
        let forms = lam.rest_forms(&[phi; 10]);
        let (s, c) = phi.sin_cos();
        let rotate = |d: [f64; 2]| {
            [
                c * c * d[0] + s * s * d[1],
                s * s * d[0] + c * c * d[1],
                s * c * (d[0] - d[1]),
            ]
        };
        let (l1, l2) = (0.58f64, 1.08f64);
        assert!(close(&forms.metric, &rotate([l1 * l1, l2 * l2]), 1e-12));
        let b00 = -0.0226764665509417 * l1 / 1.218;
        assert!(close(&forms.curvature, &rotate([b00, 0.0]), 1e-12));
    }

    #[test]
    fn antisymmetric_pair_twists_like_the_closed_form() {
        // [−φ / +φ] with Δλ = 0: by symmetry the metric is diagonal and B̄ a pure twist. To
        // first order in φ every layer weighs strains alike, and the twist is the
        // least-squares slope of a step ±(λ1² − λ2²)·φ of the shear metric between the
        // halves: B̄01 = 3(λ1² − λ2²)·φ/(2h).
        let mut lam = laminate();
        lam.delta_lambda = 0.0;
        let (l1, l2, h) = (0.58f64, 1.08f64, 1.218f64);
        for phi in [0.001f64, 0.01, -0.003] {
            let forms = lam.rest_forms(&[-phi, phi]);
            let expected = 3.0 * (l1 * l1 - l2 * l2) * phi / (2.0 * h);
            let b = forms.curvature;
            assert!(b[0].abs() < 1e-12 && b[1].abs() < 1e-12, "{b:?}");
            assert!(forms.metric[2].abs() < 1e-12);
            assert!(
                (b[2] - expected).abs() < 2e-3 * expected.abs(),
                "φ {phi}: {} vs {expected}",
                b[2]
            );
        }
    }

    #[test]
    fn small_theta2_follows_the_linear_model_to_first_order() {
        // METHOD.md §3: |B̄01| = θ2·|λ2² − λ1²|/(2h) for θ(z) = θ1 + (z/h)·θ2. Sampled at the
        // layers' mid-heights, the least-squares slope of the staircase is (1 − 1/n²) of it.
        // The designed stack spans θ1 ± θ2/2 between the first and last layers' middles, a
        // slope n/(n−1) steeper: (n+1)/n of the linear model.
        let lam = laminate();
        let (l1, l2, h) = (0.58f64, 1.08f64, 1.218f64);
        let per_theta2 = (l2 * l2 - l1 * l1) / (2.0 * h);
        let n = 10;
        let nf = n as f64;
        let theta2 = 1e-3;
        let mid: Vec<f64> = (0..n)
            .map(|k| ((k as f64 + 0.5) / nf - 0.5) * theta2)
            .collect();
        let sampled = lam.rest_forms(&mid).curvature[2];
        let expected = -theta2 * per_theta2 * (1.0 - 1.0 / (nf * nf));
        assert!(
            (sampled - expected).abs() < 1e-4 * expected.abs(),
            "{sampled} vs {expected}"
        );
        // The exact slope at θ2 = 0, and the stack at 0.1 rad within 1 %.
        let staircase = per_theta2 * (nf + 1.0) / nf;
        let (_, slope) = lam.designed(n, 0.0);
        assert!((slope.curvature[2] + staircase).abs() < 1e-9 * staircase);
        let (designed, _) = lam.designed(n, 0.1);
        let twist = designed.curvature[2];
        assert!(
            (twist + 0.1 * staircase).abs() < 1e-2 * 0.1 * staircase,
            "{twist}"
        );
        // B̄00 and the metric change at second order only.
        let uniform = RestForms::uniform(&lam);
        let (b0, a0) = (
            designed.curvature[0] / uniform.curvature[0],
            designed.metric[0] / uniform.metric[0],
        );
        assert!((b0 - 1.0).abs() < 2e-3, "{b0}");
        assert!((a0 - 1.0).abs() < 5e-3, "{a0}");
    }

    #[test]
    fn theta2_derivatives_match_finite_differences() {
        let lam = laminate();
        for theta2 in [-1.0, -0.3, 0.0, 0.2, 0.9] {
            let (_, slope) = lam.designed(10, theta2);
            let step = 1e-6;
            let (plus, _) = lam.designed(10, theta2 + step);
            let (minus, _) = lam.designed(10, theta2 - step);
            for i in 0..3 {
                let fd_a = (plus.metric[i] - minus.metric[i]) / (2.0 * step);
                let fd_b = (plus.curvature[i] - minus.curvature[i]) / (2.0 * step);
                assert!((fd_a - slope.metric[i]).abs() < 1e-7, "θ2 {theta2} a{i}");
                assert!((fd_b - slope.curvature[i]).abs() < 1e-7, "θ2 {theta2} b{i}");
            }
        }
    }

    #[test]
    fn report_the_departure_from_the_linear_model_at_one_radian() {
        // Printed with --nocapture: the numbers `docs/method.md` quotes.
        let lam = laminate();
        let (l1, l2, h) = (0.58f64, 1.08f64, 1.218f64);
        let (designed, _) = lam.designed(10, 1.0);
        let linear_twist = (l2 * l2 - l1 * l1) / (2.0 * h);
        let uniform = RestForms::uniform(&lam);
        let a = designed.metric;
        eprintln!(
            "θ2 = 1 rad, 10 layers: |B̄01| {:.4} vs linear {:.4} ({:.3}×); B̄00 {:.5} vs {:.5}; \
             ā00 {:.4} vs {:.4} (λ along {:.4}), ā11 {:.4} vs {:.4} (λ across {:.4})",
            designed.curvature[2].abs(),
            linear_twist,
            designed.curvature[2].abs() / linear_twist,
            designed.curvature[0],
            uniform.curvature[0],
            a[0],
            uniform.metric[0],
            a[0].sqrt(),
            a[1],
            uniform.metric[1],
            a[1].sqrt()
        );
        // The spread layers weaken the anisotropy: the metric along θ1 grows, across shrinks.
        assert!(a[0] > uniform.metric[0] && a[1] < uniform.metric[1]);
        assert!(designed.curvature[2].abs() < linear_twist);
    }
}
