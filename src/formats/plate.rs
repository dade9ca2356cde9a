//! `plate.json`: the flat plate, its path directions and optionally its material
//! (CONTRACT.md "Files"; θ convention of METHOD.md §3: θ(z) = θ1 + (z/h)·θ2).

use crate::profiles::Material;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Value of the `format` field.
pub const PLATE_FORMAT: &str = "shrink-morph-plate";
/// Current version of the plate format.
pub const PLATE_VERSION: u32 = 1;

/// A flat plate as stored in `plate.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlateFile {
    /// Always [`PLATE_FORMAT`].
    pub format: String,
    /// Format version, [`PLATE_VERSION`].
    pub version: u32,
    /// Plate positions (mm).
    pub vertices: Vec<[f64; 2]>,
    /// Counter-clockwise triangles, 0-based.
    pub faces: Vec<[usize; 3]>,
    /// Path direction at mid-thickness, one per face (radians; a line direction).
    pub theta1: Vec<f64>,
    /// Through-thickness rotation of the paths, one per vertex (radians).
    pub theta2: Vec<f64>,
    /// Material the plate was designed for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<Material>,
}

impl PlateFile {
    /// A plate with the current format tag and version.
    pub fn new(
        vertices: Vec<[f64; 2]>,
        faces: Vec<[usize; 3]>,
        theta1: Vec<f64>,
        theta2: Vec<f64>,
        material: Option<Material>,
    ) -> Self {
        PlateFile {
            format: PLATE_FORMAT.to_string(),
            version: PLATE_VERSION,
            vertices,
            faces,
            theta1,
            theta2,
            material,
        }
    }

    /// Path direction at mid-thickness per vertex, the field the trajectories follow: the
    /// faces' `theta1` averaged by doubled angles, weighted by face area.
    pub fn vertex_theta1(&self) -> Vec<f64> {
        crate::toolpaths::field::vertex_angles_from_faces(
            self.vertices.len(),
            &self.faces,
            &self.theta1,
            &self.face_areas(),
        )
    }

    /// Area of each face (mm²).
    pub fn face_areas(&self) -> Vec<f64> {
        shrink_morph_geometry::plate_face_areas(&self.vertices, &self.faces)
    }

    /// Reads and validates a plate file.
    pub fn read(path: &Path) -> Result<Self> {
        let plate: PlateFile = super::read_json(path)?;
        plate
            .validate()
            .map_err(|e| Error::input(path, e.to_string()))?;
        Ok(plate)
    }

    /// Writes the plate atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        super::write_json(path, self)
    }

    /// Checks tag, version, sizes, indices, finiteness and that every face is a proper
    /// counter-clockwise triangle.
    pub fn validate(&self) -> std::result::Result<(), PlateError> {
        if self.format != PLATE_FORMAT {
            return Err(PlateError::Format(self.format.clone()));
        }
        if self.version != PLATE_VERSION {
            return Err(PlateError::Version(self.version));
        }
        if self.vertices.is_empty() || self.faces.is_empty() {
            return Err(PlateError::Empty);
        }
        if self.theta1.len() != self.faces.len() {
            return Err(PlateError::Theta1Count {
                values: self.theta1.len(),
                faces: self.faces.len(),
            });
        }
        if self.theta2.len() != self.vertices.len() {
            return Err(PlateError::Theta2Count {
                values: self.theta2.len(),
                vertices: self.vertices.len(),
            });
        }
        if let Some(i) = self
            .vertices
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(PlateError::NonFiniteVertex(i));
        }
        if let Some(i) = self.theta1.iter().position(|t| !t.is_finite()) {
            return Err(PlateError::NonFiniteTheta1(i));
        }
        if let Some(i) = self.theta2.iter().position(|t| !t.is_finite()) {
            return Err(PlateError::NonFiniteTheta2(i));
        }
        let n = self.vertices.len();
        let extent = self.extent_mm().max(f64::MIN_POSITIVE);
        for (fi, f) in self.faces.iter().enumerate() {
            if let Some(&bad) = f.iter().find(|&&v| v >= n) {
                return Err(PlateError::VertexOutOfRange {
                    face: fi,
                    vertex: bad,
                    vertex_count: n,
                });
            }
            let [a, b, c] = f.map(|v| self.vertices[v]);
            let doubled_area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if doubled_area.abs() <= 1e-12 * extent * extent {
                return Err(PlateError::Degenerate(fi));
            }
            if doubled_area < 0.0 {
                return Err(PlateError::Clockwise(fi));
            }
        }
        Ok(())
    }

    /// Largest bounding-box extent of the plate (mm).
    pub fn extent_mm(&self) -> f64 {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &self.vertices {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (hi[0] - lo[0]).max(hi[1] - lo[1])
    }
}

/// A unit square of two faces with the given θ1 (per face) and θ2 (per vertex), for tests.
/// What [`PlateFile::validate`] finds wrong with a plate; vertex and face numbers are 0-based.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlateError {
    /// The `format` tag is `.0`, not [`PLATE_FORMAT`].
    #[error("`format` is \"{0}\", expected \"{PLATE_FORMAT}\"")]
    Format(String),
    /// The file is of version `.0`, not [`PLATE_VERSION`].
    #[error("unsupported plate version {0} (this program reads version {PLATE_VERSION})")]
    Version(u32),
    /// The plate has no vertices or no faces.
    #[error("the plate has no vertices or no faces")]
    Empty,
    /// `theta1` does not have one value per face.
    #[error("`theta1` has {values} values but there are {faces} faces (one per face expected)")]
    Theta1Count {
        /// Values in `theta1`.
        values: usize,
        /// Faces of the plate.
        faces: usize,
    },
    /// `theta2` does not have one value per vertex.
    #[error(
        "`theta2` has {values} values but there are {vertices} vertices (one per vertex expected)"
    )]
    Theta2Count {
        /// Values in `theta2`.
        values: usize,
        /// Vertices of the plate.
        vertices: usize,
    },
    /// Vertex `.0` has a NaN or infinite coordinate.
    #[error("vertex {0} has a non-finite coordinate")]
    NonFiniteVertex(usize),
    /// θ1 of face `.0` is NaN or infinite.
    #[error("theta1 of face {0} is not finite")]
    NonFiniteTheta1(usize),
    /// θ2 of vertex `.0` is NaN or infinite.
    #[error("theta2 of vertex {0} is not finite")]
    NonFiniteTheta2(usize),
    /// A face refers to a vertex the plate does not have.
    #[error(
        "face {face} refers to vertex {vertex}, but there are only {vertex_count} vertices (0-based)"
    )]
    VertexOutOfRange {
        /// The face.
        face: usize,
        /// The vertex it names.
        vertex: usize,
        /// Vertices of the plate.
        vertex_count: usize,
    },
    /// Face `.0` has (numerically) zero area.
    #[error("face {0} is degenerate (zero area)")]
    Degenerate(usize),
    /// Face `.0` is clockwise.
    #[error("face {0} is clockwise; plate faces must be counter-clockwise")]
    Clockwise(usize),
}

#[cfg(test)]
pub(crate) fn unit_square(theta1: [f64; 2], theta2: [f64; 4]) -> PlateFile {
    PlateFile::new(
        vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        vec![[0, 1, 2], [0, 2, 3]],
        theta1.to_vec(),
        theta2.to_vec(),
        None,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> PlateFile {
        unit_square([0.1, -0.2], [0.0, 0.5, 0.25, -1.0])
    }

    #[test]
    fn json_round_trip_is_exact() {
        let plate = square();
        let text = serde_json::to_string(&plate).unwrap();
        let back: PlateFile = serde_json::from_str(&text).unwrap();
        assert_eq!(plate, back);
        back.validate().unwrap();
    }

    #[test]
    fn validation_names_each_problem() {
        let mut p = square();
        p.theta1.pop();
        assert!(p.validate().unwrap_err().to_string().contains("theta1"));
        let mut p = square();
        p.faces[1] = [0, 2, 9];
        assert!(p.validate().unwrap_err().to_string().contains("vertex 9"));
        let mut p = square();
        p.vertices[2][0] = f64::NAN;
        assert!(p.validate().unwrap_err().to_string().contains("non-finite"));
        let mut p = square();
        p.faces[0] = [0, 2, 1];
        assert!(p.validate().unwrap_err().to_string().contains("clockwise"));
        let mut p = square();
        p.vertices[2] = [0.5, 0.5];
        p.faces[0] = [0, 2, 2];
        assert!(p.validate().unwrap_err().to_string().contains("degenerate"));
        let mut p = square();
        p.version = 7;
        assert!(p.validate().unwrap_err().to_string().contains("version"));
    }
}
