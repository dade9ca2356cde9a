//! A design directory read back for its report: `plate.json`, `paths.json`, `report.json`,
//! `target.obj`, `simulated.obj`, `simulated_initial.obj` and, when present,
//! `simulated_as_printed.obj`.

use super::DesignView;
use crate::formats::{self, PathsFile, PlateFile, Report};
use crate::mesh::{self, TriMesh};
use crate::{Error, Result};
use nalgebra::Vector3;
use std::path::Path;

/// The files of a design directory that its report shows.
#[derive(Debug, Clone)]
pub struct DesignFiles {
    /// `target.obj`.
    pub target: TriMesh,
    /// Positions of `simulated.obj`.
    pub simulated: Vec<Vector3<f64>>,
    /// Positions of `simulated_initial.obj`.
    pub simulated_initial: Vec<Vector3<f64>>,
    /// Positions of `simulated_as_printed.obj`, when the directory has it.
    pub simulated_as_printed: Option<Vec<Vector3<f64>>>,
    /// `plate.json`.
    pub plate: PlateFile,
    /// `paths.json`.
    pub paths: PathsFile,
    /// `report.json`.
    pub report: Report,
}

impl DesignFiles {
    /// Reads the files of `dir`. Fails, naming the file, when one is missing or invalid, or
    /// when a mesh does not have the plate's vertices and faces.
    pub fn read(dir: &Path) -> Result<Self> {
        let plate = PlateFile::read(&dir.join("plate.json"))?;
        let paths = PathsFile::read(&dir.join("paths.json"))?;
        let report: Report = formats::read_json(&dir.join("report.json"))?;
        let read_shape = |name: &str| -> Result<TriMesh> {
            let path = dir.join(name);
            let shape = mesh::read_obj(&path)?;
            if shape.vertex_count() != plate.vertices.len() || shape.faces != plate.faces {
                return Err(Error::input(
                    &path,
                    format!(
                        "{} vertices and {} faces, not those of plate.json ({} and {})",
                        shape.vertex_count(),
                        shape.face_count(),
                        plate.vertices.len(),
                        plate.faces.len()
                    ),
                ));
            }
            Ok(shape)
        };
        let target = read_shape("target.obj")?;
        let simulated = read_shape("simulated.obj")?.positions;
        let simulated_initial = read_shape("simulated_initial.obj")?.positions;
        let simulated_as_printed = if dir.join("simulated_as_printed.obj").exists() {
            Some(read_shape("simulated_as_printed.obj")?.positions)
        } else {
            None
        };
        Ok(DesignFiles {
            target,
            simulated,
            simulated_initial,
            simulated_as_printed,
            plate,
            paths,
            report,
        })
    }

    /// The page's view of these files, titled `name`.
    pub fn view<'a>(&'a self, name: &'a str) -> DesignView<'a> {
        DesignView {
            name,
            target: &self.target,
            simulated: &self.simulated,
            simulated_initial: &self.simulated_initial,
            simulated_as_printed: self.simulated_as_printed.as_deref(),
            plate: &self.plate,
            paths: &self.paths,
            report: &self.report,
        }
    }
}
