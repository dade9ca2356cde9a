//! Per-face energy of the non-Euclidean plate model and its exact derivatives (METHOD.md §3).
//!
//! Each face owns one element: the membrane term on its three vertices and the bending term on
//! its *stencil*, the face plus the vertex opposite each interior edge (up to 18 unknowns).
//! Local slot order of a stencil: `[v0, v1, v2, o0, o1, o2]`, `ok` the vertex across the edge
//! opposite corner `k`.
//!
//! Derivation notes (why the formulas look simpler than the model statement):
//! - With `F = Σ_i x_i d_iᵀ` (3×2, path frame; `d_i` the rest gradient of the barycentric
//!   coordinate of vertex `i` in path-frame coordinates), `FᵀF` is quadratic in the positions,
//!   so the membrane strain has a constant Hessian per Voigt component.
//! - Shape operator (our departure from METHOD.md's Grinspun operator, see `docs/method.md`): the
//!   bending term needs `FᵀΛF`, the second fundamental form in plate coordinates. We take it
//!   as the Hessian of the quadratic height function over the plate that vanishes on the
//!   face's corners and passes through the opposite vertices, whose heights above the face
//!   plane are `−m_k` with `m_k = θ_k·h_k` (θ_k the signed dihedral angle of edge k, h_k the
//!   distance of the opposite vertex from that edge; to first order, and without the height's
//!   fold-over ambiguity past 90°). It is still a dihedral-angle operator, but its weights
//!   come from the actual position of each neighbour in the plate, so it reproduces any
//!   quadratic surface on any triangulation; Grinspun's `Σ_e θ_e ℓ_e/(2A) t̂ t̂ᵀ` is exact
//!   only when the edges follow the curvature directions (on a grid at 30° to a ribbon's
//!   paths it errs by ±50 % from face to face, and the minimizer trades that for 11 % of
//!   spurious curvature across the paths).
//!   The weights are rest constants per face, so `FᵀΛF = Σ_k m_k Q_k` is *linear* in the
//!   three measures, and only `m_k` (a function of four vertices) needs a Hessian: its
//!   gradient is written by hand below and differentiated once more with forward-mode
//!   [`Dual`] numbers.
//! - On a boundary face the missing neighbours leave some curvature modes unmeasured; they
//!   are left free (minimized out of the energy in the material norm), as Grinspun's operator
//!   leaves boundary edges out.
//!
//! Sign convention: `Λ` is positive when the surface curves away from its normal (convex seen
//! from the normal side, e.g. a sphere with outward normals), so it is the differential of the
//! normal: a surface that curves *towards* its normal has negative curvature.

use super::dual::{cross, dot, scale, sub, Dual, Real, V3};
use super::laminate::RestForms;
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

/// Number of unknowns of a face's stencil (6 vertices × 3 coordinates).
pub const STENCIL_DOFS: usize = 18;
/// Vector over a stencil's unknowns.
pub type StencilVector = SVector<f64, STENCIL_DOFS>;
/// Matrix over a stencil's unknowns.
pub type StencilMatrix = SMatrix<f64, STENCIL_DOFS, STENCIL_DOFS>;

/// Material constants shared by every element.
#[derive(Debug, Clone)]
pub struct ElementMaterial {
    /// 1/λ1² (the S of METHOD.md, path direction).
    pub inv_lambda1_sq: f64,
    /// 1/λ2² (across the path).
    pub inv_lambda2_sq: f64,
    /// Orthotropic material norm C (Voigt, 3×3).
    pub norm: Matrix3<f64>,
    /// Weight h²/3 of the bending term (mm²).
    pub bending_weight_mm2: f64,
}

impl ElementMaterial {
    /// Voigt vector (E00, E11, E01 + E10) of `S·X` for a symmetric 2×2 `X` given as
    /// `(x00, x11, x01)`.
    #[inline]
    pub fn voigt(&self, x00: f64, x11: f64, x01: f64) -> Vector3<f64> {
        Vector3::new(
            self.inv_lambda1_sq * x00,
            self.inv_lambda2_sq * x11,
            (self.inv_lambda1_sq + self.inv_lambda2_sq) * x01,
        )
    }

    /// The strains `S·ā` and `S·B̄` a face's rest forms set (or their derivatives, given
    /// derivatives: the map is linear).
    #[inline]
    pub fn rest_strains(&self, forms: &RestForms) -> RestStrains {
        let [a00, a11, a01] = forms.metric;
        let [b00, b11, b01] = forms.curvature;
        RestStrains {
            membrane: self.voigt(a00, a11, a01),
            bending: self.voigt(b00, b11, b01),
        }
    }
}

/// What a face's rest forms subtract from its strains: the membrane strain is
/// `S·FᵀF − S·ā`, the bending strain `S·FᵀΛF − S·B̄` (Voigt). The uniform stack's are
/// `(1, 1, 0)` and `S·diag(−Δλ·λ1/h, 0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestStrains {
    /// `S·ā` (Voigt).
    pub membrane: Vector3<f64>,
    /// `S·B̄` (Voigt, mm⁻¹).
    pub bending: Vector3<f64>,
}

/// Rest data of one face, from the plate.
#[derive(Debug, Clone, Copy)]
pub struct FaceRest {
    /// Rest area in the plate (mm²).
    pub area_mm2: f64,
    /// `d[i]`: gradient of the barycentric coordinate of corner `i` with respect to
    /// path-frame coordinates (mm⁻¹); `F = Σ_i x_i d[i]ᵀ`.
    pub d: [[f64; 2]; 3],
    /// `Q_k`: second fundamental form (path frame) per unit flap measure of corner `k`,
    /// `FᵀΛF = Σ_k m_k Q_k` (mm⁻²); zero for boundary edges.
    curvature_basis: [Matrix2<f64>; 3],
    /// Columns: Voigt vectors of `S·Q_k`, so the bending strain is `Σ_k m_k β_k − S·B̄`.
    bending_basis: Matrix3<f64>,
    /// Material norm of the bending strain with the modes the stencil cannot measure removed
    /// (the full norm C on interior faces).
    bending_norm: Matrix3<f64>,
}

/// Relative size below which a singular value of a face's height-fit system counts as zero
/// (the curvature mode it controls is then unmeasured, as on boundary faces).
const FIT_RELATIVE_TOLERANCE: f64 = 1e-6;

impl FaceRest {
    /// Rest data of the plate triangle `p` with path direction `theta1_rad` and the plate
    /// positions of the vertices opposite its corners (`None` across boundary edges); `None`
    /// when the triangle is degenerate.
    pub fn new(
        p: [[f64; 2]; 3],
        theta1_rad: f64,
        opposite: [Option<[f64; 2]>; 3],
        mat: &ElementMaterial,
    ) -> Option<Self> {
        let e1 = [p[1][0] - p[0][0], p[1][1] - p[0][1]];
        let e2 = [p[2][0] - p[0][0], p[2][1] - p[0][1]];
        let det = e1[0] * e2[1] - e1[1] * e2[0];
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let edges = Matrix2::new(e1[0], e2[0], e1[1], e2[1]);
        let inv = edges.try_inverse()?;
        let (s, c) = theta1_rad.sin_cos();
        // Columns of R(θ1): path direction and the direction across it.
        let rot = Matrix2::new(c, -s, s, c);
        let m = inv * rot;
        // Rows of [[−1, −1], [1, 0], [0, 1]] · M.
        let d1 = [m[(0, 0)], m[(0, 1)]];
        let d2 = [m[(1, 0)], m[(1, 1)]];
        let d0 = [-d1[0] - d2[0], -d1[1] - d2[1]];
        let d = [d0, d1, d2];
        let barycentric = |q: [f64; 2]| {
            let l = inv * Vector2::new(q[0] - p[0][0], q[1] - p[0][1]);
            [1.0 - l.x - l.y, l.x, l.y]
        };
        let (curvature_basis, bending_basis, bending_norm) =
            height_fit(&d, opposite.map(|o| o.map(barycentric)), mat);
        Some(FaceRest {
            area_mm2: 0.5 * det.abs(),
            d,
            curvature_basis,
            bending_basis,
            bending_norm,
        })
    }

    /// Deformation gradient F (3×2, path frame) of the face at positions `x`.
    pub fn deformation_gradient(&self, x: &[Vector3<f64>; 3]) -> nalgebra::Matrix3x2<f64> {
        let mut f = nalgebra::Matrix3x2::zeros();
        for (xi, di) in x.iter().zip(self.d.iter()) {
            for (a, &da) in di.iter().enumerate() {
                f.column_mut(a).axpy(da, xi, 1.0);
            }
        }
        f
    }

    /// Constant matrices K⁽ᶜ⁾ with membrane strain ε_c = Σ_ij (x_i·x_j) K⁽ᶜ⁾_ij − δ_c.
    #[inline]
    fn membrane_basis(&self, mat: &ElementMaterial) -> [Matrix3<f64>; 3] {
        let d = &self.d;
        let shear = 0.5 * (mat.inv_lambda1_sq + mat.inv_lambda2_sq);
        let k0 = Matrix3::from_fn(|i, j| mat.inv_lambda1_sq * d[i][0] * d[j][0]);
        let k1 = Matrix3::from_fn(|i, j| mat.inv_lambda2_sq * d[i][1] * d[j][1]);
        let k2 = Matrix3::from_fn(|i, j| shear * (d[i][0] * d[j][1] + d[i][1] * d[j][0]));
        [k0, k1, k2]
    }
}

/// The height fit of a face, all in rest (path-frame) coordinates: `z(u) = Σ_j c_j φ_j(u)`
/// with `φ_j = λ_{j+1} λ_{j+2}` (the quadratics that vanish on the corners, λ barycentric),
/// `M c = z` at the opposite vertices (`M_kj = φ_j(o_k)`), and `FᵀΛF = −∇²z = −Σ_j c_j H_j`,
/// `H_j = d_{j+1} d_{j+2}ᵀ + d_{j+2} d_{j+1}ᵀ`. The heights are `z_k = −m_k` to first order
/// (`m_k = θ_k·h_k`, h_k the distance of the opposite vertex from the edge), so
/// `FᵀΛF = Σ_j (M⁺m)_j H_j`. Returns `Q_k` (the curvature per unit `m_k`), the Voigt columns
/// of `S·Q_k`, and the bending norm with the modes the stencil does not measure removed.
fn height_fit(
    d: &[[f64; 2]; 3],
    opposite_barycentric: [Option<[f64; 3]>; 3],
    mat: &ElementMaterial,
) -> ([Matrix2<f64>; 3], Matrix3<f64>, Matrix3<f64>) {
    let dv = d.map(|x| Vector2::new(x[0], x[1]));
    let hess: [Matrix2<f64>; 3] = std::array::from_fn(|j| {
        let (a, b) = (dv[(j + 1) % 3], dv[(j + 2) % 3]);
        a * b.transpose() + b * a.transpose()
    });
    let mut fit = Matrix3::zeros();
    for (k, o) in opposite_barycentric.iter().enumerate() {
        if let Some(l) = o {
            for j in 0..3 {
                fit[(k, j)] = l[(j + 1) % 3] * l[(j + 2) % 3];
            }
        }
    }
    // Pseudo-inverse of M; the right singular vectors it drops span the unmeasured modes.
    let svd = fit.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        // nalgebra returns both when asked; were it not to, nothing is measured.
        return ([Matrix2::zeros(); 3], Matrix3::zeros(), Matrix3::zeros());
    };
    let sigma_max = svd.singular_values.max();
    let mut pinv = Matrix3::zeros();
    let mut free = Vec::new();
    for i in 0..3 {
        let sigma = svd.singular_values[i];
        let v = v_t.row(i).transpose();
        if sigma > 0.0 && sigma > FIT_RELATIVE_TOLERANCE * sigma_max {
            pinv += v * u.column(i).transpose() / sigma;
        } else {
            free.push(v);
        }
    }
    let curvature_of = |c: &Vector3<f64>| c[0] * hess[0] + c[1] * hess[1] + c[2] * hess[2];
    let q: [Matrix2<f64>; 3] = std::array::from_fn(|k| curvature_of(&pinv.column(k).into_owned()));
    let voigt = |m: &Matrix2<f64>| mat.voigt(m[(0, 0)], m[(1, 1)], m[(0, 1)]);
    let basis = Matrix3::from_columns(&q.map(|m| voigt(&m)));
    let mut norm = mat.norm;
    if !free.is_empty() {
        // Energy minimized over the free modes' amplitudes: C − C Φ (ΦᵀCΦ)⁻¹ ΦᵀC.
        let columns: Vec<Vector3<f64>> = free.iter().map(|c| voigt(&curvature_of(c))).collect();
        let modes = nalgebra::Matrix3xX::from_columns(&columns);
        let c_modes = mat.norm * &modes;
        let gram = modes.transpose() * &c_modes;
        if let Some(inv) = gram.try_inverse() {
            let reduced = mat.norm - &c_modes * inv * c_modes.transpose();
            norm = 0.5 * (reduced + reduced.transpose());
        }
    }
    (q, basis, norm)
}

/// Positions of a face's stencil, in slot order; missing opposite vertices (boundary edges)
/// are `None`.
#[derive(Debug, Clone, Copy)]
pub struct StencilPositions {
    /// Face corners.
    pub corners: [Vector3<f64>; 3],
    /// Vertex across the edge opposite each corner.
    pub opposite: [Option<Vector3<f64>>; 3],
}

/// Stencil slots of the flap of corner `k`, the four vertices that define its measure
/// `m_k = θ_k · h_k`, seen from the neighbour: the edge as the neighbour runs it, the opposite
/// vertex, then the corner.
#[inline]
fn flap(k: usize) -> [usize; 4] {
    [(k + 2) % 3, (k + 1) % 3, 3 + k, k]
}

/// `s = θ · 2A/ℓ` and its gradient for the hinge `x = [x0, x1, x2, x3]`: edge x0→x1 as run
/// by the face (x0, x1, x2), x3 the opposite vertex of the neighbour (x1, x0, x3); θ the
/// signed dihedral angle, 2A/ℓ the height of x2 over the edge.
fn hinge_value_and_gradient<T: Real>(x: &[V3<T>; 4]) -> (T, [V3<T>; 4]) {
    let one = T::constant(1.0);
    let e = sub(&x[1], &x[0]);
    let n1 = cross(&e, &sub(&x[2], &x[0]));
    let n2 = cross(&sub(&x[0], &x[1]), &sub(&x[3], &x[1]));
    let ee = dot(&e, &e);
    let len = ee.sqrt();
    let n1n1 = dot(&n1, &n1);
    let n2n2 = dot(&n2, &n2);
    // atan2 of sin and cos of the angle, both scaled by |N1||N2||e|.
    let theta = dot(&cross(&n1, &n2), &e).atan2(dot(&n1, &n2) * len);
    let area2 = n1n1.sqrt();
    let height = area2 / len;

    // Dihedral angle: moving an opposite vertex along its face normal rotates that face about
    // the edge; the edge vertices share the opposite ones' gradients by their projections.
    let g2 = scale(&n1, -len / n1n1);
    let g3 = scale(&n2, -len / n2n2);
    let t2 = dot(&sub(&x[2], &x[0]), &e) / ee;
    let t3 = dot(&sub(&x[3], &x[0]), &e) / ee;
    let mut g0 = [T::constant(0.0); 3];
    let mut g1 = [T::constant(0.0); 3];
    for c in 0..3 {
        g0[c] = -((one - t2) * g2[c]) - (one - t3) * g3[c];
        g1[c] = -(t2 * g2[c]) - t3 * g3[c];
    }

    // Height 2A/ℓ: ∂|N|/∂x_i = N̂ × (x_{i−1} − x_{i+1}) around the face, ∂ℓ/∂x1 = ê.
    let unit_n = scale(&n1, one / area2);
    let da = [
        cross(&unit_n, &sub(&x[2], &x[1])),
        cross(&unit_n, &sub(&x[0], &x[2])),
        cross(&unit_n, &sub(&x[1], &x[0])),
    ];
    let dlen1 = scale(&e, one / len);
    let inv_len = one / len;
    let h_over_len = height / len;
    let mut grad = [[T::constant(0.0); 3]; 4];
    for c in 0..3 {
        let dh0 = da[0][c] * inv_len + h_over_len * dlen1[c];
        let dh1 = da[1][c] * inv_len - h_over_len * dlen1[c];
        let dh2 = da[2][c] * inv_len;
        grad[0][c] = height * g0[c] + theta * dh0;
        grad[1][c] = height * g1[c] + theta * dh1;
        grad[2][c] = height * g2[c] + theta * dh2;
        grad[3][c] = height * g3[c];
    }
    (theta * height, grad)
}

/// `s = θ·2A/ℓ` of a hinge (see [`hinge_value_and_gradient`]).
pub fn hinge_value(x: &[Vector3<f64>; 4]) -> f64 {
    hinge_angle(x) * (x[1] - x[0]).cross(&(x[2] - x[0])).norm() / (x[1] - x[0]).norm()
}

/// Signed dihedral angle of a hinge (radians), positive when the two faces fold away from
/// their normals.
pub fn hinge_angle(x: &[Vector3<f64>; 4]) -> f64 {
    let e = x[1] - x[0];
    let n1 = e.cross(&(x[2] - x[0]));
    let n2 = (x[0] - x[1]).cross(&(x[3] - x[1]));
    n1.cross(&n2).dot(&e).atan2(n1.dot(&n2) * e.norm())
}

/// Value, gradient (12) and exact Hessian (12×12) of `s = θ·2A/ℓ` for a hinge.
pub fn hinge_derivatives(x: &[Vector3<f64>; 4]) -> (f64, SVector<f64, 12>, SMatrix<f64, 12, 12>) {
    let mut xd = [[Dual::<12>::constant(0.0); 3]; 4];
    for (a, xa) in x.iter().enumerate() {
        for c in 0..3 {
            xd[a][c] = Dual::variable(xa[c], 3 * a + c);
        }
    }
    let (s, grad) = hinge_value_and_gradient(&xd);
    let mut g = SVector::<f64, 12>::zeros();
    let mut h = SMatrix::<f64, 12, 12>::zeros();
    for (a, ga) in grad.iter().enumerate() {
        for (c, gac) in ga.iter().enumerate() {
            let row = 3 * a + c;
            g[row] = gac.re;
            for (col, v) in gac.eps.iter().enumerate() {
                h[(row, col)] = *v;
            }
        }
    }
    // The Hessian is symmetric in exact arithmetic; average out rounding.
    let h = 0.5 * (h + h.transpose());
    (s.re, g, h)
}

/// Gradient (12) of `s = θ·2A/ℓ` for a hinge.
pub fn hinge_gradient(x: &[Vector3<f64>; 4]) -> SVector<f64, 12> {
    let xr: [V3<f64>; 4] = x.map(|p| [p.x, p.y, p.z]);
    let (_, grad) = hinge_value_and_gradient(&xr);
    SVector::from_fn(|i, _| grad[i / 3][i % 3])
}

/// Flap positions for corner `k` of a stencil, if the edge is interior.
#[inline]
fn flap_positions(pos: &StencilPositions, k: usize) -> Option<[Vector3<f64>; 4]> {
    let o = pos.opposite[k]?;
    let [a, b, _, c] = flap(k);
    Some([pos.corners[a], pos.corners[b], o, pos.corners[c]])
}

/// The three flap measures `m_k = θ_k·h_k` of a face (0 on boundary edges):
/// `FᵀΛF = Σ_k m_k Q_k`.
pub fn face_flap_measures(pos: &StencilPositions) -> [f64; 3] {
    std::array::from_fn(|k| flap_positions(pos, k).map_or(0.0, |x| hinge_value(&x)))
}

/// Second fundamental form in the path frame, `FᵀΛF` (2×2, mm⁻¹ after division by the
/// squared stretches), of a face at `pos`.
pub fn path_frame_shape_operator(rest: &FaceRest, pos: &StencilPositions) -> Matrix2<f64> {
    let m = face_flap_measures(pos);
    (0..3).map(|k| m[k] * rest.curvature_basis[k]).sum()
}

/// Membrane strain (Voigt) of a face.
fn membrane_strain(
    rest: &FaceRest,
    mat: &ElementMaterial,
    x: &[Vector3<f64>; 3],
    strains: &RestStrains,
) -> Vector3<f64> {
    let f = rest.deformation_gradient(x);
    let g = f.transpose() * f;
    mat.voigt(g[(0, 0)], g[(1, 1)], g[(0, 1)]) - strains.membrane
}

/// Jacobian (3 × 9) of the membrane strain over the corners: `∂ε_c/∂x_i = 2 Σ_j K_ij x_j`.
fn membrane_jacobian(kmat: &[Matrix3<f64>; 3], x: &[Vector3<f64>; 3]) -> SMatrix<f64, 3, 9> {
    let mut jac = SMatrix::<f64, 3, 9>::zeros();
    for (c, kc) in kmat.iter().enumerate() {
        for i in 0..3 {
            let v = 2.0 * (kc[(i, 0)] * x[0] + kc[(i, 1)] * x[1] + kc[(i, 2)] * x[2]);
            for d in 0..3 {
                jac[(c, 3 * i + d)] = v[d];
            }
        }
    }
    jac
}

/// Energy of a face element (membrane + bending) with the rest strains of its rest forms.
pub fn face_energy(
    rest: &FaceRest,
    mat: &ElementMaterial,
    pos: &StencilPositions,
    strains: &RestStrains,
) -> f64 {
    let eps_m = membrane_strain(rest, mat, &pos.corners, strains);
    let m = face_flap_measures(pos);
    let eps_b = rest.bending_basis * Vector3::from(m) - strains.bending;
    rest.area_mm2
        * (eps_m.dot(&(mat.norm * eps_m))
            + mat.bending_weight_mm2 * eps_b.dot(&(rest.bending_norm * eps_b)))
}

/// Per-corner flap measures of a stencil and their gradients and Hessians.
struct StencilFlaps {
    m: [f64; 3],
    grad: [Option<SVector<f64, 12>>; 3],
    hess: [Option<SMatrix<f64, 12, 12>>; 3],
}

fn stencil_flaps(pos: &StencilPositions, want_hessian: bool) -> StencilFlaps {
    let mut out = StencilFlaps {
        m: [0.0; 3],
        grad: [None; 3],
        hess: [None; 3],
    };
    for k in 0..3 {
        if let Some(x) = flap_positions(pos, k) {
            if want_hessian {
                let (m, g, h) = hinge_derivatives(&x);
                out.m[k] = m;
                out.grad[k] = Some(g);
                out.hess[k] = Some(h);
            } else {
                out.m[k] = hinge_value(&x);
                out.grad[k] = Some(hinge_gradient(&x));
            }
        }
    }
    out
}

/// Scatters a flap gradient (12) into stencil slots.
#[inline]
fn scatter_flap_vector(k: usize, g: &SVector<f64, 12>, out: &mut StencilVector, weight: f64) {
    for (a, slot) in flap(k).iter().enumerate() {
        for c in 0..3 {
            out[3 * slot + c] += weight * g[3 * a + c];
        }
    }
}

/// Energy, gradient and (optionally) Hessian of a face element over its stencil.
pub struct FaceDerivatives {
    /// Energy of the element.
    pub energy: f64,
    /// Gradient over the 18 stencil unknowns (zeros for missing opposite vertices).
    pub gradient: StencilVector,
    /// Hessian over the stencil (zeros when not requested).
    pub hessian: StencilMatrix,
}

/// Energy and exact derivatives of a face element (membrane on the corners, bending on the
/// stencil) with the rest strains of its rest forms.
pub fn face_derivatives(
    rest: &FaceRest,
    mat: &ElementMaterial,
    pos: &StencilPositions,
    strains: &RestStrains,
    want_hessian: bool,
) -> FaceDerivatives {
    let area = rest.area_mm2;
    let mut gradient = StencilVector::zeros();
    let mut hessian = StencilMatrix::zeros();

    // Membrane: ε_c = Σ_ij (x_i·x_j) K_ij − δ_c, W = A εᵀCε.
    let x = &pos.corners;
    let kmat = rest.membrane_basis(mat);
    let eps_m = membrane_strain(rest, mat, x, strains);
    let stress_m = mat.norm * eps_m;
    let jac = membrane_jacobian(&kmat, x);
    let grad_m = 2.0 * area * jac.transpose() * stress_m;
    gradient.fixed_rows_mut::<9>(0).copy_from(&grad_m);
    let mut energy = area * eps_m.dot(&stress_m);
    if want_hessian {
        let mut h9 = 2.0 * area * jac.transpose() * mat.norm * jac;
        // Σ_c (Cε)_c ∇²ε_c with ∇²ε_c = 2 K_c ⊗ I3.
        let kw = stress_m[0] * kmat[0] + stress_m[1] * kmat[1] + stress_m[2] * kmat[2];
        for i in 0..3 {
            for j in 0..3 {
                let v = 4.0 * area * kw[(i, j)];
                for d in 0..3 {
                    h9[(3 * i + d, 3 * j + d)] += v;
                }
            }
        }
        hessian.fixed_view_mut::<9, 9>(0, 0).copy_from(&h9);
    }

    // Bending: ε = B m − S B̄, W = w A εᵀC_fε, quadratic in the flap measures m.
    let flaps = stencil_flaps(pos, want_hessian);
    let basis = &rest.bending_basis;
    let norm = &rest.bending_norm;
    let eps_b = basis * Vector3::from(flaps.m) - strains.bending;
    let weight = mat.bending_weight_mm2 * area;
    energy += weight * eps_b.dot(&(norm * eps_b));
    let dw_dm = 2.0 * weight * basis.transpose() * norm * eps_b;
    let mut columns = [StencilVector::zeros(); 3];
    for k in 0..3 {
        if let Some(g) = &flaps.grad[k] {
            scatter_flap_vector(k, g, &mut columns[k], 1.0);
            gradient += dw_dm[k] * columns[k];
        }
    }
    if want_hessian {
        let d2w_dm2 = 2.0 * weight * basis.transpose() * norm * basis;
        let gmat = SMatrix::<f64, STENCIL_DOFS, 3>::from_columns(&columns);
        hessian += gmat * d2w_dm2 * gmat.transpose();
        for k in 0..3 {
            if let Some(h) = &flaps.hess[k] {
                let slots = flap(k);
                for (a, sa) in slots.iter().enumerate() {
                    for (b, sb) in slots.iter().enumerate() {
                        let mut block = hessian.fixed_view_mut::<3, 3>(3 * sa, 3 * sb);
                        block += dw_dm[k] * h.fixed_view::<3, 3>(3 * a, 3 * b);
                    }
                }
            }
        }
    }
    FaceDerivatives {
        energy,
        gradient,
        hessian,
    }
}

/// Mixed derivative `∂²W_f/∂x∂θ2_f` of a face element over its stencil (θ2_f the face mean),
/// given the derivatives of its rest strains with respect to θ2_f.
pub fn face_gradient_per_theta2(
    rest: &FaceRest,
    mat: &ElementMaterial,
    pos: &StencilPositions,
    strains_per_theta2: &RestStrains,
) -> StencilVector {
    let area = rest.area_mm2;
    let mut out = StencilVector::zeros();
    // Membrane: ∂(2A Jᵀ C ε)/∂θ2 = −2A Jᵀ C ∂(S·ā)/∂θ2.
    let jac = membrane_jacobian(&rest.membrane_basis(mat), &pos.corners);
    let membrane = -2.0 * area * jac.transpose() * mat.norm * strains_per_theta2.membrane;
    out.fixed_rows_mut::<9>(0).copy_from(&membrane);
    // Bending: ∂(∂W/∂m)/∂θ2 = −2 w A Bᵀ C ∂(S·B̄)/∂θ2.
    let weight = mat.bending_weight_mm2 * area;
    let dstress = -2.0
        * weight
        * rest.bending_basis.transpose()
        * rest.bending_norm
        * strains_per_theta2.bending;
    for k in 0..3 {
        if let Some(x) = flap_positions(pos, k) {
            scatter_flap_vector(k, &hinge_gradient(&x), &mut out, dstress[k]);
        }
    }
    out
}

/// Projects a symmetric matrix onto the cone of positive semi-definite matrices (negative
/// eigenvalues clamped to zero).
pub fn project_psd(h: &StencilMatrix) -> StencilMatrix {
    // Most elements are already positive (semi-)definite: a Cholesky attempt (≈ n³/6 flops)
    // is much cheaper than the eigen decomposition, and rows of absent stencil vertices are
    // zero, so a tiny relative shift lets semi-definite elements pass unchanged.
    let scale = h.diagonal().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let shifted = h + StencilMatrix::identity() * (1e-12 * scale + f64::MIN_POSITIVE);
    if nalgebra::Cholesky::new(shifted).is_some() {
        return *h;
    }
    let eig = nalgebra::SymmetricEigen::new(*h);
    if eig.eigenvalues.iter().all(|&l| l >= 0.0) {
        return *h;
    }
    let mut out = StencilMatrix::zeros();
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 0.0 {
            let v = eig.eigenvectors.column(i);
            out += l * v * v.transpose();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small deterministic generator for perturbations.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        }
        fn vec(&mut self, scale: f64) -> Vector3<f64> {
            Vector3::new(self.next(), self.next(), self.next()) * scale
        }
    }

    fn material() -> ElementMaterial {
        let (e1, e2, nu) = (10.0f64, 1.0f64, 0.4f64);
        let g = (e1 * e2).sqrt();
        let norm = Matrix3::new(
            e1,
            nu * g,
            0.0,
            nu * g,
            e2,
            0.0,
            0.0,
            0.0,
            0.5 * (1.0 - nu) * g,
        ) / (1.0 - nu * nu);
        let (l1, l2, h) = (0.58f64, 1.08f64, 1.218f64);
        ElementMaterial {
            inv_lambda1_sq: 1.0 / (l1 * l1),
            inv_lambda2_sq: 1.0 / (l2 * l2),
            norm,
            bending_weight_mm2: h * h / 3.0,
        }
    }

    /// Rest strains of the designed 10-layer stack at `theta2` and their θ2 derivatives.
    fn strains(theta2: f64) -> (RestStrains, RestStrains) {
        let mat = material();
        let laminate = crate::simulate::laminate::Laminate {
            lambda1: 0.58,
            lambda2: 1.08,
            delta_lambda: 0.0226764665509417,
            thickness_mm: 1.218,
            norm: mat.norm,
        };
        let (forms, slope) = laminate.designed(10, theta2);
        (mat.rest_strains(&forms), mat.rest_strains(&slope))
    }

    /// A face with its three neighbours, flat in the plate, then bent and perturbed.
    fn stencil(rng: &mut Lcg, boundary: [bool; 3]) -> (FaceRest, StencilPositions) {
        let plate = [[0.0, 0.0], [1.1, 0.1], [0.4, 0.9]];
        // Neighbours in the plate: each corner reflected across its opposite edge, moved a bit.
        let opposite_plate = std::array::from_fn(|k| {
            let (a, b, c) = (plate[(k + 1) % 3], plate[(k + 2) % 3], plate[k]);
            (!boundary[k]).then(|| {
                [
                    a[0] + b[0] - c[0] + 0.1 * rng.next(),
                    a[1] + b[1] - c[1] + 0.1 * rng.next(),
                ]
            })
        });
        let rest = FaceRest::new(plate, 0.37, opposite_plate, &material()).unwrap();
        let corners = plate.map(|p| Vector3::new(p[0], p[1], 0.0) + rng.vec(0.1));
        let opposite = std::array::from_fn(|k| {
            if boundary[k] {
                return None;
            }
            let a = corners[(k + 1) % 3];
            let b = corners[(k + 2) % 3];
            // Reflect the corner across the opposite edge, lift it out of plane.
            let mid = 0.5 * (a + b);
            Some(2.0 * mid - corners[k] + Vector3::new(0.0, 0.0, 0.3) + rng.vec(0.15))
        });
        (rest, StencilPositions { corners, opposite })
    }

    fn pack(pos: &StencilPositions) -> StencilVector {
        let mut v = StencilVector::zeros();
        for k in 0..3 {
            v.fixed_rows_mut::<3>(3 * k).copy_from(&pos.corners[k]);
            if let Some(o) = pos.opposite[k] {
                v.fixed_rows_mut::<3>(9 + 3 * k).copy_from(&o);
            }
        }
        v
    }

    fn unpack(v: &StencilVector, like: &StencilPositions) -> StencilPositions {
        let p = |s: usize| Vector3::new(v[3 * s], v[3 * s + 1], v[3 * s + 2]);
        StencilPositions {
            corners: [p(0), p(1), p(2)],
            opposite: std::array::from_fn(|k| like.opposite[k].map(|_| p(3 + k))),
        }
    }

    fn max_abs<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
        m.iter().fold(0.0f64, |a, b| a.max(b.abs()))
    }

    #[test]
    fn hinge_gradient_and_hessian_match_finite_differences() {
        let mut rng = Lcg(7);
        for trial in 0..20 {
            let base = [
                Vector3::new(0.0, 0.0, 0.0),
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(0.4, 0.8, 0.0),
                Vector3::new(0.6, -0.9, 0.0),
            ];
            let x: [Vector3<f64>; 4] = base.map(|p| p + rng.vec(0.3));
            let (s, g, h) = hinge_derivatives(&x);
            assert!((s - hinge_value(&x)).abs() < 1e-14);
            let step = 1e-6;
            for i in 0..12 {
                let mut xp = x;
                let mut xm = x;
                xp[i / 3][i % 3] += step;
                xm[i / 3][i % 3] -= step;
                let fd = (hinge_value(&xp) - hinge_value(&xm)) / (2.0 * step);
                assert!(
                    (fd - g[i]).abs() < 1e-7,
                    "trial {trial} grad {i}: {fd} vs {}",
                    g[i]
                );
                let fd_g = (hinge_gradient(&xp) - hinge_gradient(&xm)) / (2.0 * step);
                for j in 0..12 {
                    assert!(
                        (fd_g[j] - h[(j, i)]).abs() < 1e-6 * (1.0 + h[(j, i)].abs()),
                        "trial {trial} hess ({j},{i}): {} vs {}",
                        fd_g[j],
                        h[(j, i)]
                    );
                }
            }
        }
    }

    #[test]
    fn hinge_angle_sign_is_positive_when_folding_away_from_normals() {
        // Face (x0, x1, x2) has normal +z; the neighbour's vertex below the plane makes the
        // pair convex seen from +z.
        let x = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.5, 1.0, 0.0),
            Vector3::new(0.5, -1.0, -0.2),
        ];
        assert!(hinge_angle(&x) > 0.0);
        let mut up = x;
        up[3].z = 0.2;
        assert!(hinge_angle(&up) < 0.0);
        assert!((hinge_angle(&x) - 0.2f64.atan()).abs() < 1e-12);
    }

    #[test]
    fn height_fit_reproduces_quadratic_surfaces_on_irregular_triangles() {
        // Any surface z = ½ uᵀ K u + linear over the plate: the fitted second form is −K
        // in the model's convention, whatever the triangle, its neighbours and θ1.
        let mat = material();
        let mut rng = Lcg(21);
        for trial in 0..20 {
            let plate: [[f64; 2]; 3] = [[0.0, 0.0], [1.0, 0.0], [0.3, 0.9]]
                .map(|p| [p[0] + 0.2 * rng.next(), p[1] + 0.2 * rng.next()]);
            let opposite_plate: [[f64; 2]; 3] = std::array::from_fn(|k| {
                let (a, b, c) = (plate[(k + 1) % 3], plate[(k + 2) % 3], plate[k]);
                [
                    a[0] + b[0] - c[0] + 0.3 * rng.next(),
                    a[1] + b[1] - c[1] + 0.3 * rng.next(),
                ]
            });
            let theta1 = 3.0 * rng.next();
            let rest = FaceRest::new(plate, theta1, opposite_plate.map(Some), &mat).unwrap();
            let k = Matrix2::new(0.3 * rng.next(), 0.1 * rng.next(), 0.0, 0.2 * rng.next());
            let k = k + k.transpose();
            let lift = |p: [f64; 2]| {
                let u = Vector2::new(p[0], p[1]);
                Vector3::new(p[0], p[1], 0.5 * u.dot(&(k * u)) + 0.2 * p[0] - 0.1 * p[1])
            };
            // Small amplitude so the surface stays close to its plate parameterization.
            let scale_z = |v: Vector3<f64>| Vector3::new(v.x, v.y, 1e-4 * v.z);
            let pos = StencilPositions {
                corners: plate.map(|p| scale_z(lift(p))),
                opposite: opposite_plate.map(|p| Some(scale_z(lift(p)))),
            };
            let (s, c) = theta1.sin_cos();
            let rot = Matrix2::new(c, -s, s, c);
            let expected = -1e-4 * rot.transpose() * k * rot;
            let got = path_frame_shape_operator(&rest, &pos);
            assert!(
                (got - expected).abs().max() < 1e-8 + 1e-3 * expected.abs().max(),
                "trial {trial}: {got} vs {expected}"
            );
        }
    }

    fn check_face_derivatives(boundary: [bool; 3], seed: u64) {
        let mat = material();
        let mut rng = Lcg(seed);
        for trial in 0..8 {
            let (rest, pos) = stencil(&mut rng, boundary);
            // Large enough that the laminate's metric departs from the uniform one.
            let theta2 = 0.9 * rng.next();
            let (st, slope) = strains(theta2);
            let d = face_derivatives(&rest, &mat, &pos, &st, true);
            let d_nohess = face_derivatives(&rest, &mat, &pos, &st, false);
            assert!((d.energy - face_energy(&rest, &mat, &pos, &st)).abs() < 1e-12);
            assert!(max_abs(&(d.gradient - d_nohess.gradient)) < 1e-12);
            let x = pack(&pos);
            let step = 1e-6;
            let scale_g = max_abs(&d.gradient).max(1.0);
            let scale_h = max_abs(&d.hessian).max(1.0);
            for i in 0..STENCIL_DOFS {
                let present = i < 9 || pos.opposite[(i - 9) / 3].is_some();
                if !present {
                    assert_eq!(d.gradient[i], 0.0);
                    assert!(d.hessian.column(i).iter().all(|v| *v == 0.0));
                    continue;
                }
                let mut xp = x;
                let mut xm = x;
                xp[i] += step;
                xm[i] -= step;
                let (pp, pm) = (unpack(&xp, &pos), unpack(&xm, &pos));
                let fd = (face_energy(&rest, &mat, &pp, &st) - face_energy(&rest, &mat, &pm, &st))
                    / (2.0 * step);
                assert!(
                    (fd - d.gradient[i]).abs() < 1e-6 * scale_g,
                    "trial {trial} grad {i}: {fd} vs {}",
                    d.gradient[i]
                );
                let gp = face_derivatives(&rest, &mat, &pp, &st, false).gradient;
                let gm = face_derivatives(&rest, &mat, &pm, &st, false).gradient;
                let fd_col = (gp - gm) / (2.0 * step);
                for j in 0..STENCIL_DOFS {
                    assert!(
                        (fd_col[j] - d.hessian[(j, i)]).abs() < 1e-6 * scale_h,
                        "trial {trial} hess ({j},{i}): {} vs {}",
                        fd_col[j],
                        d.hessian[(j, i)]
                    );
                }
            }
            // Mixed derivative against a θ2 difference of the gradient.
            let mixed = face_gradient_per_theta2(&rest, &mat, &pos, &slope);
            let gp = face_derivatives(&rest, &mat, &pos, &strains(theta2 + step).0, false).gradient;
            let gm = face_derivatives(&rest, &mat, &pos, &strains(theta2 - step).0, false).gradient;
            let fd = (gp - gm) / (2.0 * step);
            assert!(
                max_abs(&(fd - mixed)) < 1e-6 * max_abs(&mixed).max(1.0),
                "trial {trial}: mixed derivative"
            );
            assert!(max_abs(&mixed) > 0.0 || boundary.iter().all(|b| *b));
        }
    }

    #[test]
    fn interior_face_derivatives_match_finite_differences() {
        check_face_derivatives([false, false, false], 11);
    }

    #[test]
    fn boundary_face_derivatives_match_finite_differences() {
        check_face_derivatives([true, false, false], 12);
        check_face_derivatives([false, true, true], 13);
        check_face_derivatives([true, true, true], 14);
    }

    #[test]
    fn psd_projection_clamps_negative_eigenvalues_only() {
        let mut rng = Lcg(3);
        let a = StencilMatrix::from_fn(|_, _| rng.next());
        let h = a + a.transpose();
        let p = project_psd(&h);
        let eig = nalgebra::SymmetricEigen::new(p);
        assert!(eig.eigenvalues.iter().all(|&l| l > -1e-10));
        // Positive directions are kept: vᵀ(P − H)v = 0 for eigenvectors of H with λ > 0.
        let eh = nalgebra::SymmetricEigen::new(h);
        for (i, &l) in eh.eigenvalues.iter().enumerate() {
            let v = eh.eigenvectors.column(i);
            let pv = (v.transpose() * p * v)[0];
            let expect = l.max(0.0);
            assert!((pv - expect).abs() < 1e-9, "{pv} vs {expect}");
        }
        let spd = a * a.transpose();
        assert_eq!(project_psd(&spd), spd);
    }
}
