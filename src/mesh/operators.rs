//! Discrete operators on triangle meshes: per-face areas and corner cotangents, the cotangent
//! Laplacian and the lumped (barycentric) vertex mass (the areas, cotangents and masses come
//! from `shrink-morph-geometry`, shared with the stripes plugin). They are what the harmonic and ARAP
//! solves of flattening (METHOD.md §2), the inverse-design regularizer and masses (§4) and the
//! stripe-pattern mass matrix (§6) are assembled from.
//!
//! Every function is generic over the dimension `D` of the positions, so the same code serves
//! the 3D target (`&[Vector3<f64>]`) and the flat plate (`&[Vector2<f64>]`); the type is
//! inferred from the slice passed in.
//!
//! **Laplacian convention (positive semi-definite):**
//! `L = Σ_edges w_ij (e_i − e_j)(e_i − e_j)ᵀ` with `w_ij = ½ (cot α_ij + cot β_ij)`, α and β
//! the angles opposite edge ij in its (one or two) faces. So `L_ii = Σ_j w_ij`,
//! `L_ij = −w_ij`, `L·1 = 0`, and for a piecewise-linear function `u`,
//! `uᵀ L u = Σ_edges w_ij (u_i − u_j)² = ∫ |∇u|² dA` (the Dirichlet energy, no factor ½).
//! Its gradient with respect to `u` is `2 L u`.
//!
//! Faces must index into `positions` (the caller passes a validated mesh). A face of exactly
//! zero (or non-finite) area has no defined angles: its cotangents are taken as 0 so it adds
//! nothing to `L` rather than spreading infinities.

use faer::sparse::{SparseColMat, Triplet};
use nalgebra::SVector;
pub use shrink_morph_geometry::operators::{face_areas, face_cotangents, lumped_mass_from_areas};

/// Cotangent Laplacian (positive semi-definite convention of the module docs) assembled from
/// precomputed corner cotangents, for callers that already have them.
pub fn cotangent_laplacian_from_cotangents(
    vertex_count: usize,
    faces: &[[usize; 3]],
    cotangents: &[[f64; 3]],
) -> SparseColMat<usize, f64> {
    let mut triplets = Vec::with_capacity(faces.len() * 12);
    for (face, cot) in faces.iter().zip(cotangents) {
        for k in 0..3 {
            // Edge opposite corner k gets half the cotangent of the angle at corner k.
            let i = face[(k + 1) % 3];
            let j = face[(k + 2) % 3];
            let w = 0.5 * cot[k];
            triplets.push(Triplet::new(i, i, w));
            triplets.push(Triplet::new(j, j, w));
            triplets.push(Triplet::new(i, j, -w));
            triplets.push(Triplet::new(j, i, -w));
        }
    }
    sparse_from_triplets(vertex_count, vertex_count, &triplets)
}

/// Assembles a sparse matrix from `(row, col, value)` triplets, summing duplicates, with
/// sorted row indices in each column. Same result as faer's `try_new_from_triplets`, but a
/// bucket sort by column makes it several times faster on mesh-sized inputs (millions of
/// entries, a dozen per column). Panics if an index is out of range (a caller bug).
pub fn sparse_from_triplets(
    nrows: usize,
    ncols: usize,
    triplets: &[Triplet<usize, usize, f64>],
) -> SparseColMat<usize, f64> {
    let mut start = vec![0usize; ncols + 1];
    for t in triplets {
        assert!(t.row < nrows && t.col < ncols, "triplet index out of range");
        start[t.col + 1] += 1;
    }
    for j in 0..ncols {
        start[j + 1] += start[j];
    }
    let mut next = start.clone();
    let mut bucket = vec![(0usize, 0.0f64); triplets.len()];
    for t in triplets {
        bucket[next[t.col]] = (t.row, t.val);
        next[t.col] += 1;
    }
    let mut col_ptr = Vec::with_capacity(ncols + 1);
    let mut row_idx = Vec::with_capacity(triplets.len());
    let mut values = Vec::with_capacity(triplets.len());
    col_ptr.push(0);
    for j in 0..ncols {
        let column = &mut bucket[start[j]..start[j + 1]];
        column.sort_unstable_by_key(|&(row, _)| row);
        for &(row, value) in column.iter() {
            if row_idx.len() > col_ptr[j] && row_idx.last() == Some(&row) {
                *values.last_mut().expect("values parallel row_idx") += value;
            } else {
                row_idx.push(row);
                values.push(value);
            }
        }
        col_ptr.push(row_idx.len());
    }
    let symbolic =
        faer::sparse::SymbolicSparseColMat::new_checked(nrows, ncols, col_ptr, None, row_idx);
    SparseColMat::new(symbolic, values)
}

/// Cotangent Laplacian of the mesh (`positions.len()` square, positive semi-definite; see the
/// module docs for the exact convention).
pub fn cotangent_laplacian<const D: usize>(
    positions: &[SVector<f64, D>],
    faces: &[[usize; 3]],
) -> SparseColMat<usize, f64> {
    let cotangents = face_cotangents(positions, faces);
    cotangent_laplacian_from_cotangents(positions.len(), faces, &cotangents)
}

/// `matrix · values` for any per-vertex value type that is a vector space over f64.
fn sparse_times<T>(matrix: &SparseColMat<usize, f64>, values: &[T], zero: T) -> Vec<T>
where
    T: Copy + std::ops::AddAssign + std::ops::Mul<f64, Output = T>,
{
    assert_eq!(matrix.ncols(), values.len(), "matrix/vector size mismatch");
    let m = matrix.as_ref();
    let mut out = vec![zero; matrix.nrows()];
    for (j, &vj) in values.iter().enumerate() {
        for (&i, &weight) in m.row_idx_of_col_raw(j).iter().zip(m.val_of_col(j)) {
            out[i] += vj * weight;
        }
    }
    out
}

/// `A · points` for a sparse matrix and per-vertex points (each coordinate multiplied
/// separately), e.g. subdivided positions from a subdivision matrix.
pub fn sparse_times_points<const D: usize>(
    matrix: &SparseColMat<usize, f64>,
    points: &[SVector<f64, D>],
) -> Vec<SVector<f64, D>> {
    sparse_times(matrix, points, SVector::<f64, D>::zeros())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_support::{jittered_grid, TestRng};
    use crate::mesh::Topology;
    use nalgebra::{Vector2, Vector3};
    use shrink_morph_geometry::operators::lumped_mass;

    fn dense(matrix: &SparseColMat<usize, f64>) -> Vec<Vec<f64>> {
        let mut d = vec![vec![0.0; matrix.ncols()]; matrix.nrows()];
        for t in matrix.as_ref().triplet_iter() {
            d[t.row][t.col] += *t.val;
        }
        d
    }

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    #[test]
    fn equilateral_triangle_cotangents_and_area() {
        let p = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(0.5, 3f64.sqrt() / 2.0),
        ];
        let faces = [[0, 1, 2]];
        let cot = face_cotangents(&p, &faces)[0];
        for c in cot {
            assert!((c - 1.0 / 3f64.sqrt()).abs() < 1e-14, "{c}");
        }
        assert!((face_areas(&p, &faces)[0] - 3f64.sqrt() / 4.0).abs() < 1e-15);
        // A right angle at corner 0 has cotangent 0, the 45° corners have 1.
        let q = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(2.0, 0.0, 0.0),
            Vector3::new(0.0, 2.0, 0.0),
        ];
        let cot = face_cotangents(&q, &faces)[0];
        assert!(cot[0].abs() < 1e-15 && (cot[1] - 1.0).abs() < 1e-14);
        assert!((cot[2] - 1.0).abs() < 1e-14);
    }

    #[test]
    fn laplacian_is_symmetric_with_zero_row_sums() {
        let mesh = jittered_grid(6, 0.3, 1, |x, y| 0.3 * x * x - 0.2 * x * y + y);
        let l = dense(&cotangent_laplacian(&mesh.positions, &mesh.faces));
        let mut largest: f64 = 0.0;
        for (i, row) in l.iter().enumerate() {
            let row_sum: f64 = row.iter().sum();
            assert!(row_sum.abs() < 1e-12, "row {i} sums to {row_sum}");
            for (j, value) in row.iter().enumerate() {
                largest = largest.max(value.abs());
                assert!((value - l[j][i]).abs() < 1e-14, "L[{i}][{j}] ≠ L[{j}][{i}]");
            }
        }
        // Guard against a trivially zero matrix passing the checks above.
        assert!(largest > 0.5);
    }

    #[test]
    fn linear_functions_are_harmonic_at_interior_vertices() {
        let mesh = jittered_grid(7, 0.35, 2, |_, _| 0.0);
        let flat: Vec<Vector2<f64>> = mesh.positions.iter().map(|p| p.xy()).collect();
        let l = cotangent_laplacian(&flat, &mesh.faces);
        let boundary = Topology::build(mesh.vertex_count(), &mesh.faces)
            .unwrap()
            .boundary_vertex_mask(mesh.vertex_count());
        let u: Vec<f64> = flat.iter().map(|p| 2.0 * p.x - 3.0 * p.y + 0.7).collect();
        let lu = crate::numerics::mul_vec(&l, &u);
        for (v, value) in lu.iter().enumerate() {
            if !boundary[v] {
                assert!(value.abs() < 1e-12, "interior vertex {v}: (L u) = {value}");
            }
        }
        // On the boundary a linear function has a non-zero normal flux: the test above is
        // only meaningful if those rows differ from zero.
        assert!(lu
            .iter()
            .zip(&boundary)
            .any(|(value, &b)| b && value.abs() > 1e-3));
    }

    #[test]
    fn dirichlet_energy_of_a_linear_function_is_area_times_gradient_squared() {
        // Checks the ½ in the weights: uᵀLu = ∫|∇u|² exactly for u linear.
        let mesh = jittered_grid(5, 0.3, 3, |_, _| 0.0);
        let l = cotangent_laplacian(&mesh.positions, &mesh.faces);
        let u: Vec<f64> = mesh
            .positions
            .iter()
            .map(|p| 3.0 * p.x + 4.0 * p.y)
            .collect();
        let energy = dot(&u, &crate::numerics::mul_vec(&l, &u));
        assert!((energy - 25.0).abs() < 1e-11, "energy {energy}");
    }

    #[test]
    fn laplacian_is_positive_semi_definite_on_random_data() {
        let mesh = jittered_grid(5, 0.3, 4, |x, y| (x * 3.0).sin() * y);
        let l = cotangent_laplacian(&mesh.positions, &mesh.faces);
        let mut rng = TestRng::new(5);
        for _ in 0..20 {
            let u: Vec<f64> = (0..mesh.vertex_count())
                .map(|_| rng.uniform(-1.0, 1.0))
                .collect();
            assert!(dot(&u, &crate::numerics::mul_vec(&l, &u)) > 0.0);
        }
    }

    #[test]
    fn lumped_mass_sums_to_total_area() {
        let mesh = jittered_grid(6, 0.3, 6, |x, y| x * x + y * y);
        let mass = lumped_mass(&mesh.positions, &mesh.faces);
        let total: f64 = mass.iter().sum();
        assert!((total - mesh.total_area()).abs() < 1e-12 * total);
        assert!(mass.iter().all(|&m| m > 0.0));
        let areas = face_areas(&mesh.positions, &mesh.faces);
        for (f, a) in areas.iter().enumerate() {
            assert!((a - mesh.face_area(f)).abs() < 1e-12);
        }
    }

    #[test]
    fn dirichlet_energy_gradient_matches_finite_differences() {
        let mesh = jittered_grid(4, 0.3, 7, |x, y| 0.5 * x * y);
        let l = cotangent_laplacian(&mesh.positions, &mesh.faces);
        let mut rng = TestRng::new(8);
        let u: Vec<f64> = (0..mesh.vertex_count())
            .map(|_| rng.uniform(-1.0, 1.0))
            .collect();
        let energy = |x: &[f64]| dot(x, &crate::numerics::mul_vec(&l, x));
        let gradient: Vec<f64> = crate::numerics::mul_vec(&l, &u)
            .iter()
            .map(|g| 2.0 * g)
            .collect();
        let step = 1e-6;
        for i in 0..u.len() {
            let mut plus = u.clone();
            let mut minus = u.clone();
            plus[i] += step;
            minus[i] -= step;
            let fd = (energy(&plus) - energy(&minus)) / (2.0 * step);
            assert!(
                (fd - gradient[i]).abs() < 1e-6 * (1.0 + gradient[i].abs()),
                "vertex {i}: finite difference {fd}, analytic {}",
                gradient[i]
            );
        }
    }

    #[test]
    fn triplet_assembly_matches_faer_and_sums_duplicates() {
        let mut rng = TestRng::new(9);
        let triplets: Vec<_> = (0..500)
            .map(|_| {
                let row = (rng.next_u64() % 13) as usize;
                let col = (rng.next_u64() % 7) as usize;
                Triplet::new(row, col, rng.uniform(-1.0, 1.0))
            })
            .collect();
        let ours = sparse_from_triplets(13, 7, &triplets);
        let faers = SparseColMat::try_new_from_triplets(13, 7, &triplets).unwrap();
        assert_eq!(ours.symbolic().col_ptr(), faers.symbolic().col_ptr());
        assert_eq!(ours.symbolic().row_idx(), faers.symbolic().row_idx());
        for (a, b) in ours.val().iter().zip(faers.val()) {
            assert!((a - b).abs() < 1e-12);
        }
        // An empty column and an empty matrix are fine.
        let sparse =
            sparse_from_triplets(3, 3, &[Triplet::new(2, 0, 1.0), Triplet::new(2, 0, 2.0)]);
        assert_eq!(sparse.symbolic().col_ptr(), &[0, 1, 1, 1]);
        assert_eq!(sparse.val(), &[3.0]);
        assert_eq!(sparse_from_triplets(0, 0, &[]).compute_nnz(), 0);
    }

    #[test]
    fn zero_area_face_contributes_nothing() {
        let p = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(2.0, 0.0, 0.0),
        ];
        let faces = [[0, 1, 2]];
        assert_eq!(face_cotangents(&p, &faces)[0], [0.0; 3]);
        let l = cotangent_laplacian(&p, &faces);
        assert!(l.as_ref().triplet_iter().all(|t| *t.val == 0.0));
    }
}
