//! The discrete shell model of METHOD.md §3 over a whole plate: rest data per face, bending
//! stencils, and the global energy W(x, θ2), its gradient, and the sparse Hessians
//! ∂²W/∂x² and ∂²W/∂x∂θ2 that the Newton solver and the inverse design stage assemble.

use super::element::{
    face_derivatives, face_energy, face_gradient_per_theta2, path_frame_shape_operator,
    ElementMaterial, FaceRest, RestStrains, StencilMatrix, StencilPositions, STENCIL_DOFS,
};
use super::laminate::Laminate;
use super::pattern::MixedPattern;
use crate::formats::plate::PlateError;
use crate::formats::PlateFile;
use crate::mesh::{Topology, TopologyError};
use crate::numerics::{Storage, SymmetricPattern};
use crate::profiles::Material;
use crate::{Error, Result};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector2, Vector3};
use rayon::prelude::*;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};

/// The θ2 (per vertex) some rest strains (per face) were computed for.
type CachedStrains = (Vec<f64>, Arc<Vec<RestStrains>>);

/// Faces per rayon task for per-face maps and sums.
const FACES_PER_TASK: usize = 256;

/// Faces per rayon task when each task owns a full-size accumulator (gradient or Hessian
/// values): a few tasks per thread, so that zeroing and summing accumulators stays cheap.
fn faces_per_accumulating_task(face_count: usize) -> usize {
    let tasks = 2 * rayon::current_num_threads().max(1);
    face_count.div_ceil(tasks).max(FACES_PER_TASK)
}

/// Why a plate and a material give no shell model; face and vertex numbers are 0-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The `plate.json` itself is invalid.
    #[error(transparent)]
    Plate(#[from] PlateError),
    /// The plate's faces are not an oriented manifold.
    #[error("{0}")]
    Topology(TopologyError),
    /// The plate has no faces.
    #[error("the plate has no faces")]
    NoFaces,
    /// θ1 does not have one value per face.
    #[error("{values} θ1 values for {faces} faces (one per face expected)")]
    Theta1Count {
        /// θ1 values given.
        values: usize,
        /// Faces of the plate.
        faces: usize,
    },
    /// The topology given was built for other faces.
    #[error("the topology does not belong to these faces")]
    ForeignTopology,
    /// Vertex `.0` has a NaN or infinite coordinate.
    #[error("vertex {0} has a non-finite coordinate")]
    NonFiniteVertex(usize),
    /// A face refers to a vertex the plate does not have.
    #[error("face {face} refers to vertex {vertex}, but there are only {vertex_count} vertices")]
    VertexOutOfRange {
        /// The face.
        face: usize,
        /// The vertex it names.
        vertex: usize,
        /// Vertices of the plate.
        vertex_count: usize,
    },
    /// A material quantity (`name`: lambda1, lambda2, thickness, e1, e2) is not positive.
    #[error("material {name} must be positive, got {value}")]
    MaterialNotPositive {
        /// Which quantity.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The material's Δλ is not finite or its Poisson ratio not within (-1, 1).
    #[error("material delta_lambda must be finite and |nu| < 1")]
    MaterialDeltaOrNu,
    /// The material prints no layer.
    #[error("material layers must be at least 1")]
    MaterialLayers,
    /// θ1 of face `.0` is NaN or infinite.
    #[error("θ1 of face {0} is not finite")]
    NonFiniteTheta1(usize),
    /// Face `.0` has no positive area in the plate.
    #[error("face {0} is degenerate or clockwise (plate faces must be counter-clockwise)")]
    DegenerateOrClockwise(usize),
    /// Face `.0` has no usable rest form.
    #[error("face {0} is degenerate")]
    Degenerate(usize),
}

/// The plate model: everything about the energy that does not depend on the 3D positions or
/// on θ2.
#[derive(Debug)]
pub struct ShellModel {
    plate_positions: Vec<Vector2<f64>>,
    faces: Vec<[usize; 3]>,
    /// Vertex across the edge opposite each corner (`None` on the boundary).
    opposite: Vec<[Option<usize>; 3]>,
    rest: Vec<FaceRest>,
    material: ElementMaterial,
    /// The stack's constants; the designed rest forms are its layers at θ1 + t_k·θ2.
    laminate: Laminate,
    /// Number of layers of the plate.
    layers: usize,
    /// Rest strains per face of a plate whose layer angles are given (the printed plate),
    /// in place of the designed stack's: θ2 then plays no part.
    printed: Option<Arc<Vec<RestStrains>>>,
    /// The designed stack's rest strains per face at the last θ2 asked for: Newton solves
    /// evaluate the energy many times at one θ2.
    designed_cache: Mutex<Option<CachedStrains>>,
    /// Face whose vertices are held fixed.
    central_face: usize,
    /// θ1 per face (radians).
    theta1_rad: Vec<f64>,
    fixed_vertices: [usize; 3],
    /// Pattern of the full 3n × 3n Hessian (for [`ShellModel::hessian_xx`]), built on first use.
    full_pattern: OnceLock<SymmetricPattern>,
    /// Pattern of the full 3n × n mixed Hessian (for [`ShellModel::hessian_x_theta2`]).
    full_mixed_pattern: OnceLock<MixedPattern>,
}

impl ShellModel {
    /// Builds the model of a plate: positions (mm), counter-clockwise faces, their topology,
    /// θ1 per face (radians) and the material. Errors name the first bad face or value.
    pub fn new(
        plate_positions: &[Vector2<f64>],
        faces: &[[usize; 3]],
        topology: &Topology,
        theta1_rad: &[f64],
        material: &Material,
    ) -> Result<Self> {
        Self::build(plate_positions, faces, topology, theta1_rad, material)
            .map_err(|e| Error::computation("simulate", e.to_string()))
    }

    /// Builds the model of a `plate.json` read from `path`; problems are input errors on
    /// that file (exit code 2).
    pub fn from_plate(plate: &PlateFile, material: &Material, path: &Path) -> Result<Self> {
        Self::of_plate(plate, material).map_err(|e| Error::input(path, e.to_string()))
    }

    /// The model of a plate, or what is wrong with it.
    pub fn of_plate(
        plate: &PlateFile,
        material: &Material,
    ) -> std::result::Result<Self, ModelError> {
        plate.validate()?;
        let positions: Vec<Vector2<f64>> = plate
            .vertices
            .iter()
            .map(|p| Vector2::new(p[0], p[1]))
            .collect();
        let topology =
            Topology::build(positions.len(), &plate.faces).map_err(ModelError::Topology)?;
        Self::build(&positions, &plate.faces, &topology, &plate.theta1, material)
    }

    fn build(
        plate_positions: &[Vector2<f64>],
        faces: &[[usize; 3]],
        topology: &Topology,
        theta1_rad: &[f64],
        material: &Material,
    ) -> std::result::Result<Self, ModelError> {
        let n = plate_positions.len();
        if faces.is_empty() {
            return Err(ModelError::NoFaces);
        }
        if theta1_rad.len() != faces.len() {
            return Err(ModelError::Theta1Count {
                values: theta1_rad.len(),
                faces: faces.len(),
            });
        }
        if topology.face_neighbors.len() != faces.len() {
            return Err(ModelError::ForeignTopology);
        }
        if let Some(i) = plate_positions
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(ModelError::NonFiniteVertex(i));
        }
        let (element_material, laminate) = material_models(material)?;

        for (fi, face) in faces.iter().enumerate() {
            if let Some(&v) = face.iter().find(|&&v| v >= n) {
                return Err(ModelError::VertexOutOfRange {
                    face: fi,
                    vertex: v,
                    vertex_count: n,
                });
            }
        }
        let opposite: Vec<[Option<usize>; 3]> = (0..faces.len())
            .map(|f| {
                std::array::from_fn(|k| {
                    let g = topology.face_neighbors[f][k]?;
                    let (a, b) = (faces[f][(k + 1) % 3], faces[f][(k + 2) % 3]);
                    faces[g].iter().copied().find(|&v| v != a && v != b)
                })
            })
            .collect();
        let rest = rest_forms(
            plate_positions,
            faces,
            &opposite,
            theta1_rad,
            &element_material,
        )?;

        let central = central_face(plate_positions, faces);
        let fixed_vertices = faces[central];
        Ok(ShellModel {
            plate_positions: plate_positions.to_vec(),
            faces: faces.to_vec(),
            opposite,
            rest,
            material: element_material,
            laminate,
            layers: material.print.layers as usize,
            printed: None,
            designed_cache: Mutex::new(None),
            central_face: central,
            theta1_rad: theta1_rad.to_vec(),
            fixed_vertices,
            full_pattern: OnceLock::new(),
            full_mixed_pattern: OnceLock::new(),
        })
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.plate_positions.len()
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// The faces (same as the plate's).
    pub fn faces(&self) -> &[[usize; 3]] {
        &self.faces
    }

    /// Plate positions (mm).
    pub fn plate_positions(&self) -> &[Vector2<f64>] {
        &self.plate_positions
    }

    /// Simulation thickness h (mm).
    pub fn thickness_mm(&self) -> f64 {
        self.laminate.thickness_mm
    }

    /// Number of layers of the plate.
    pub fn layer_count(&self) -> usize {
        self.layers
    }

    /// Makes this the model of a plate whose layers follow the given directions instead of
    /// the designed θ1 + t_k·θ2: `angles_rad[f][k]` is the direction (radians, plate frame, a
    /// line direction) of layer k (bottom first) in face f, one per layer of the plate. θ2 no
    /// longer enters the energy (its mixed Hessian is zero).
    pub fn set_layer_angles(&mut self, angles_rad: &[Vec<f64>]) -> Result<()> {
        if angles_rad.len() != self.faces.len() {
            return Err(Error::computation(
                "simulate",
                format!(
                    "layer angles for {} faces, the plate has {}",
                    angles_rad.len(),
                    self.faces.len()
                ),
            ));
        }
        let mut strains = Vec::with_capacity(angles_rad.len());
        for (f, angles) in angles_rad.iter().enumerate() {
            if angles.len() != self.layers || angles.iter().any(|a| !a.is_finite()) {
                return Err(Error::computation(
                    "simulate",
                    format!(
                        "face {f} has {} layer angles (finite, one per layer: {} expected)",
                        angles.len(),
                        self.layers
                    ),
                ));
            }
            // A line direction: ψ and ψ + π give the same stack, so no wrapping is needed.
            let offsets: Vec<f64> = angles.iter().map(|a| a - self.theta1_rad[f]).collect();
            strains.push(
                self.material
                    .rest_strains(&self.laminate.rest_forms(&offsets)),
            );
        }
        self.printed = Some(Arc::new(strains));
        Ok(())
    }

    /// Rest strains of every face at the vertices' θ2 (the printed ones when layer angles
    /// are set).
    fn rest_strains(&self, theta2: &[f64]) -> Arc<Vec<RestStrains>> {
        if let Some(printed) = &self.printed {
            return Arc::clone(printed);
        }
        let mut cache = self
            .designed_cache
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if let Some((at, strains)) = cache.as_ref() {
            if at.as_slice() == theta2 {
                return Arc::clone(strains);
            }
        }
        let strains: Arc<Vec<RestStrains>> = Arc::new(
            (0..self.faces.len())
                .into_par_iter()
                .with_min_len(FACES_PER_TASK)
                .map(|f| {
                    let forms = self
                        .laminate
                        .designed(self.layers, self.face_theta2(f, theta2));
                    self.material.rest_strains(&forms.0)
                })
                .collect(),
        );
        *cache = Some((theta2.to_vec(), Arc::clone(&strains)));
        strains
    }

    /// The three vertices held fixed to remove rigid motions: those of the face whose
    /// centroid is nearest the centre of the plate's bounding box.
    pub fn fixed_vertices(&self) -> [usize; 3] {
        self.fixed_vertices
    }

    /// The face nearest the plate centre, whose vertices are held fixed.
    pub fn central_face(&self) -> usize {
        self.central_face
    }

    /// θ1 per face (radians).
    pub fn theta1(&self) -> &[f64] {
        &self.theta1_rad
    }

    /// The shrinkage ratios (λ1, λ2) along and across the paths.
    pub fn lambdas(&self) -> (f64, f64) {
        (self.laminate.lambda1, self.laminate.lambda2)
    }

    /// Stencil vertices of face `f` in slot order `[v0, v1, v2, o0, o1, o2]`.
    pub fn stencil_vertices(&self, f: usize) -> [Option<usize>; 6] {
        let [a, b, c] = self.faces[f];
        let [o0, o1, o2] = self.opposite[f];
        [Some(a), Some(b), Some(c), o0, o1, o2]
    }

    /// Global unknown (3·vertex + coordinate) of each stencil slot of every face, mapped by
    /// `dof`.
    pub(crate) fn stencil_dofs(
        &self,
        dof: impl Fn(usize) -> Option<usize> + Sync,
    ) -> Vec<[Option<usize>; STENCIL_DOFS]> {
        (0..self.faces.len())
            .map(|f| {
                let verts = self.stencil_vertices(f);
                std::array::from_fn(|a| verts[a / 3].and_then(|v| dof(3 * v + a % 3)))
            })
            .collect()
    }

    fn stencil_positions(&self, f: usize, x: &[Vector3<f64>]) -> StencilPositions {
        StencilPositions {
            corners: self.faces[f].map(|v| x[v]),
            opposite: self.opposite[f].map(|o| o.map(|v| x[v])),
        }
    }

    /// θ2 of face `f`: mean of its vertices' values.
    #[inline]
    fn face_theta2(&self, f: usize, theta2: &[f64]) -> f64 {
        let [a, b, c] = self.faces[f];
        (theta2[a] + theta2[b] + theta2[c]) / 3.0
    }

    /// An error unless `x` and `theta2` both hold one entry per vertex.
    pub(crate) fn check_sizes(&self, x: &[Vector3<f64>], theta2: &[f64]) -> Result<()> {
        let n = self.vertex_count();
        if x.len() != n || theta2.len() != n {
            return Err(Error::computation(
                "simulate",
                format!(
                    "{} positions and {} θ2 values for a plate of {n} vertices",
                    x.len(),
                    theta2.len()
                ),
            ));
        }
        Ok(())
    }

    /// Total energy W(x, θ2); θ2 per vertex (radians). Non-finite when a face degenerates.
    pub fn energy(&self, x: &[Vector3<f64>], theta2: &[f64]) -> Result<f64> {
        self.check_sizes(x, theta2)?;
        Ok(self.energy_unchecked(x, theta2))
    }

    pub(crate) fn energy_unchecked(&self, x: &[Vector3<f64>], theta2: &[f64]) -> f64 {
        let strains = self.rest_strains(theta2);
        (0..self.faces.len())
            .into_par_iter()
            .with_min_len(FACES_PER_TASK)
            .map(|f| {
                face_energy(
                    &self.rest[f],
                    &self.material,
                    &self.stencil_positions(f, x),
                    &strains[f],
                )
            })
            .sum()
    }

    /// Gradient ∂W/∂x, 3 entries per vertex (x, y, z), fixed vertices included.
    pub fn gradient(&self, x: &[Vector3<f64>], theta2: &[f64]) -> Result<Vec<f64>> {
        self.check_sizes(x, theta2)?;
        Ok(self.gradient_unchecked(x, theta2))
    }

    pub(crate) fn gradient_unchecked(&self, x: &[Vector3<f64>], theta2: &[f64]) -> Vec<f64> {
        let n3 = 3 * self.vertex_count();
        let strains = self.rest_strains(theta2);
        (0..self.faces.len())
            .into_par_iter()
            .with_min_len(faces_per_accumulating_task(self.faces.len()))
            .fold(
                || vec![0.0; n3],
                |mut acc, f| {
                    let d = face_derivatives(
                        &self.rest[f],
                        &self.material,
                        &self.stencil_positions(f, x),
                        &strains[f],
                        false,
                    );
                    for (slot, v) in self.stencil_vertices(f).iter().enumerate() {
                        if let Some(v) = v {
                            for c in 0..3 {
                                acc[3 * v + c] += d.gradient[3 * slot + c];
                            }
                        }
                    }
                    acc
                },
            )
            .reduce(|| vec![0.0; n3], add_into)
    }

    /// Assembles `Σ_f transform(H_f)` into `pattern`'s values, in parallel.
    pub(crate) fn assemble_hessian(
        &self,
        pattern: &SymmetricPattern,
        x: &[Vector3<f64>],
        theta2: &[f64],
        transform: impl Fn(StencilMatrix) -> StencilMatrix + Sync,
    ) -> Vec<f64> {
        self.assemble(pattern, x, theta2, transform, false).1
    }

    /// Assembles the full gradient (3n) and `Σ_f transform(H_f)` into `pattern`'s values in
    /// one parallel pass over the faces (the element Hessian pass yields the gradient too).
    pub(crate) fn assemble(
        &self,
        pattern: &SymmetricPattern,
        x: &[Vector3<f64>],
        theta2: &[f64],
        transform: impl Fn(StencilMatrix) -> StencilMatrix + Sync,
        with_gradient: bool,
    ) -> (Vec<f64>, Vec<f64>) {
        let nnz = pattern.nnz();
        let n3 = if with_gradient {
            3 * self.vertex_count()
        } else {
            0
        };
        let zero = || (vec![0.0; n3], vec![0.0; nnz]);
        let strains = self.rest_strains(theta2);
        (0..self.faces.len())
            .into_par_iter()
            .with_min_len(faces_per_accumulating_task(self.faces.len()))
            .fold(zero, |(mut grad, mut acc), f| {
                let d = face_derivatives(
                    &self.rest[f],
                    &self.material,
                    &self.stencil_positions(f, x),
                    &strains[f],
                    true,
                );
                if with_gradient {
                    for (slot, v) in self.stencil_vertices(f).iter().enumerate() {
                        if let Some(v) = v {
                            for c in 0..3 {
                                grad[3 * v + c] += d.gradient[3 * slot + c];
                            }
                        }
                    }
                }
                let h = transform(d.hessian);
                pattern.scatter_add::<STENCIL_DOFS>(f, |a, b| h[(a, b)], &mut acc);
                (grad, acc)
            })
            .reduce(zero, |(g1, h1), (g2, h2)| {
                (add_into(g1, g2), add_into(h1, h2))
            })
    }

    /// Hessian ∂²W/∂x² over all 3n unknowns (fixed vertices included), both triangles
    /// stored. The sparsity pattern is computed once per model.
    pub fn hessian_xx(
        &self,
        x: &[Vector3<f64>],
        theta2: &[f64],
    ) -> Result<SparseColMat<usize, f64>> {
        self.full_hessian(x, theta2, false)
    }

    /// [`ShellModel::hessian_xx`] with every element Hessian projected onto the PSD cone: the
    /// fallback when the exact Hessian cannot be factorized.
    pub fn hessian_xx_projected(
        &self,
        x: &[Vector3<f64>],
        theta2: &[f64],
    ) -> Result<SparseColMat<usize, f64>> {
        self.full_hessian(x, theta2, true)
    }

    fn full_hessian(
        &self,
        x: &[Vector3<f64>],
        theta2: &[f64],
        projected: bool,
    ) -> Result<SparseColMat<usize, f64>> {
        self.check_sizes(x, theta2)?;
        let pattern = self.full_pattern.get_or_init(|| {
            SymmetricPattern::new(
                3 * self.vertex_count(),
                &self.stencil_dofs(Some),
                Storage::Full,
            )
        });
        let values = if projected {
            self.assemble_hessian(pattern, x, theta2, |h| super::element::project_psd(&h))
        } else {
            self.assemble_hessian(pattern, x, theta2, |h| h)
        };
        let symbolic = SymbolicSparseColMat::new_checked(
            pattern.dimension(),
            pattern.dimension(),
            pattern.col_ptr().to_vec(),
            None,
            pattern.row_idx().to_vec(),
        );
        Ok(SparseColMat::new(symbolic, values))
    }

    /// Mixed Hessian ∂²W/∂x∂θ2 (3n × n: rows are position unknowns, columns vertices' θ2;
    /// θ2 enters each face through the mean of its three vertices).
    pub fn hessian_x_theta2(
        &self,
        x: &[Vector3<f64>],
        theta2: &[f64],
    ) -> Result<SparseColMat<usize, f64>> {
        self.check_sizes(x, theta2)?;
        let n = self.vertex_count();
        let pattern = self
            .full_mixed_pattern
            .get_or_init(|| self.mixed_pattern(3 * n, Some));
        let values = self.assemble_mixed(pattern, x, theta2);
        let symbolic = SymbolicSparseColMat::new_checked(
            3 * n,
            n,
            pattern.col_ptr.clone(),
            None,
            pattern.row_idx.clone(),
        );
        Ok(SparseColMat::new(symbolic, values))
    }

    /// Pattern of ∂²W/∂x∂θ2 with rows the position unknowns mapped by `dof` (`rows` of them;
    /// `None`: not a row) and columns the vertices' θ2.
    pub(crate) fn mixed_pattern(
        &self,
        rows: usize,
        dof: impl Fn(usize) -> Option<usize> + Sync,
    ) -> MixedPattern {
        MixedPattern::build(
            rows,
            self.vertex_count(),
            &self.stencil_dofs(dof),
            &self.faces,
        )
    }

    /// Values of ∂²W/∂x∂θ2 at `(x, θ2)` in `pattern` (one of [`ShellModel::mixed_pattern`]'s),
    /// in parallel; zero for a plate with given layer angles.
    pub(crate) fn assemble_mixed(
        &self,
        pattern: &MixedPattern,
        x: &[Vector3<f64>],
        theta2: &[f64],
    ) -> Vec<f64> {
        let nnz = pattern.nnz();
        if self.printed.is_some() {
            return vec![0.0; nnz];
        }
        // θ2 of a face is the mean of its corners'.
        let per_corner = [1.0 / 3.0; 3];
        (0..self.faces.len())
            .into_par_iter()
            .with_min_len(faces_per_accumulating_task(self.faces.len()))
            .fold(
                || vec![0.0; nnz],
                |mut acc, f| {
                    let slope = self
                        .laminate
                        .designed(self.layers, self.face_theta2(f, theta2))
                        .1;
                    let column = face_gradient_per_theta2(
                        &self.rest[f],
                        &self.material,
                        &self.stencil_positions(f, x),
                        &self.material.rest_strains(&slope),
                    );
                    pattern.scatter_add(f, column.as_slice(), per_corner, &mut acc);
                    acc
                },
            )
            .reduce(|| vec![0.0; nnz], add_into)
    }

    /// Deformation gradient F (3×2) of face `f` at positions `x`, in the face's path frame:
    /// its columns are the images of the unit path direction and of the direction across it.
    pub fn deformation_gradient(&self, f: usize, x: &[Vector3<f64>]) -> Matrix3x2<f64> {
        self.rest[f].deformation_gradient(&self.faces[f].map(|v| x[v]))
    }

    /// `FᵀΛF` of face `f` (2×2, path frame): the second fundamental form in plate coordinates,
    /// from the height fit of its stencil (positive when the surface curves away from its
    /// normal; on boundary faces, the part the stencil measures).
    pub fn pulled_back_shape_operator(&self, f: usize, x: &[Vector3<f64>]) -> Matrix2<f64> {
        path_frame_shape_operator(&self.rest[f], &self.stencil_positions(f, x))
    }

    /// Curvature of face `f` at `x` in the orthonormal frame of the deformed path directions
    /// (mm⁻¹): `[[κ_path, τ], [τ, κ_across]]`, from `FᵀΛF` divided by the stretches. Negative
    /// κ means the surface curves towards its normal (the plate's top side).
    pub fn path_frame_curvature(&self, f: usize, x: &[Vector3<f64>]) -> Matrix2<f64> {
        let fg = self.deformation_gradient(f, x);
        let s = Vector2::new(fg.column(0).norm(), fg.column(1).norm());
        let m = self.pulled_back_shape_operator(f, x);
        Matrix2::from_fn(|i, j| m[(i, j)] / (s[i] * s[j]))
    }

    /// Rest second fundamental form B̄ (path frame, mm⁻¹) of the designed stack for a face
    /// with mean θ2 `theta2_rad`.
    pub fn rest_second_form(&self, theta2_rad: f64) -> Matrix2<f64> {
        let [b00, b11, b01] = self.laminate.designed(self.layers, theta2_rad).0.curvature;
        Matrix2::new(b00, b01, b01, b11)
    }
}

/// Element-wise `a += b`, for reductions.
fn add_into(mut a: Vec<f64>, b: Vec<f64>) -> Vec<f64> {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
    a
}

/// Face whose centroid is nearest the centre of the bounding box of `positions`.
fn central_face(positions: &[Vector2<f64>], faces: &[[usize; 3]]) -> usize {
    let (mut lo, mut hi) = (
        Vector2::repeat(f64::INFINITY),
        Vector2::repeat(f64::NEG_INFINITY),
    );
    for f in faces {
        for &v in f {
            lo = lo.inf(&positions[v]);
            hi = hi.sup(&positions[v]);
        }
    }
    let centre = 0.5 * (lo + hi);
    let dist = |f: &[usize; 3]| {
        let c = (positions[f[0]] + positions[f[1]] + positions[f[2]]) / 3.0;
        (c - centre).norm_squared()
    };
    let nearest = faces.iter().map(dist).fold(f64::INFINITY, f64::min);
    // Ties (a centre on a vertex or an edge of a regular mesh) go to the lowest face index, with
    // a tolerance so that moving the plate rigidly does not change the choice.
    let tolerance = 1e-9 * (hi - lo).norm_squared();
    faces
        .iter()
        .position(|f| dist(f) <= nearest + tolerance)
        .unwrap_or(0)
}

/// The element material (rest metric factors, material norm, bending weight) and the
/// laminate of `material`, checked: positive shrink ratios, thickness and moduli, finite
/// Δλ, |ν| < 1 and at least one layer.
fn material_models(
    material: &Material,
) -> std::result::Result<(ElementMaterial, Laminate), ModelError> {
    let shrink = &material.shrinkage;
    let stiff = &material.stiffness;
    let thickness_mm = material.simulation_thickness_mm();
    let checks = [
        ("lambda1", shrink.lambda1),
        ("lambda2", shrink.lambda2),
        ("thickness", thickness_mm),
        ("e1", stiff.e1),
        ("e2", stiff.e2),
    ];
    if let Some((name, v)) = checks.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        return Err(ModelError::MaterialNotPositive { name, value: *v });
    }
    if !(shrink.delta_lambda.is_finite() && stiff.nu.is_finite() && stiff.nu.abs() < 1.0) {
        return Err(ModelError::MaterialDeltaOrNu);
    }

    let g = (stiff.e1 * stiff.e2).sqrt();
    let nu = stiff.nu;
    let norm = Matrix3::new(
        stiff.e1,
        nu * g,
        0.0,
        nu * g,
        stiff.e2,
        0.0,
        0.0,
        0.0,
        0.5 * (1.0 - nu) * g,
    ) / (1.0 - nu * nu);
    let (l1, l2) = (shrink.lambda1, shrink.lambda2);
    let element_material = ElementMaterial {
        inv_lambda1_sq: 1.0 / (l1 * l1),
        inv_lambda2_sq: 1.0 / (l2 * l2),
        norm,
        bending_weight_mm2: thickness_mm * thickness_mm / 3.0,
    };
    let laminate = Laminate {
        lambda1: l1,
        lambda2: l2,
        delta_lambda: shrink.delta_lambda,
        thickness_mm,
        norm,
    };
    if material.print.layers == 0 {
        return Err(ModelError::MaterialLayers);
    }
    Ok((element_material, laminate))
}

/// The rest form of every face from its plate corners, θ1 and opposite vertices; an error
/// names the first face with a non-finite θ1 or that is degenerate or clockwise.
fn rest_forms(
    plate_positions: &[Vector2<f64>],
    faces: &[[usize; 3]],
    opposite: &[[Option<usize>; 3]],
    theta1_rad: &[f64],
    element_material: &ElementMaterial,
) -> std::result::Result<Vec<FaceRest>, ModelError> {
    let mut rest = Vec::with_capacity(faces.len());
    for (fi, face) in faces.iter().enumerate() {
        if !theta1_rad[fi].is_finite() {
            return Err(ModelError::NonFiniteTheta1(fi));
        }
        let p = face.map(|v| [plate_positions[v].x, plate_positions[v].y]);
        let doubled_area =
            (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
        if doubled_area.is_nan() || doubled_area <= 0.0 {
            return Err(ModelError::DegenerateOrClockwise(fi));
        }
        let opposite_plate = opposite[fi]
            .map(|o: Option<usize>| o.map(|v| [plate_positions[v].x, plate_positions[v].y]));
        let r = FaceRest::new(p, theta1_rad[fi], opposite_plate, element_material)
            .ok_or(ModelError::Degenerate(fi))?;
        rest.push(r);
    }
    Ok(rest)
}
