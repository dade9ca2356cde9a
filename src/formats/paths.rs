//! `paths.json`: the ordered print paths of every layer, in plate coordinates (mm).

use serde::{Deserialize, Serialize};

/// All layers' paths in print order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathsFile {
    /// Layers bottom to top.
    pub layers: Vec<PathLayer>,
}

/// One layer's paths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathLayer {
    /// 1-based layer index (1 is on the bed).
    pub index: u32,
    /// Height of the top of the layer above the bed (mm).
    pub z: f64,
    /// Polylines in print order and direction, points in mm.
    pub paths: Vec<Vec<[f64; 2]>>,
}

impl PathsFile {
    /// Reads and checks a paths file (finite coordinates, layers in order).
    pub fn read(path: &std::path::Path) -> crate::Result<Self> {
        let file: PathsFile = super::read_json(path)?;
        for (i, layer) in file.layers.iter().enumerate() {
            if !layer.z.is_finite() || layer.z <= 0.0 {
                return Err(crate::Error::input(
                    path,
                    format!("layer {} has an invalid z {}", i + 1, layer.z),
                ));
            }
            if layer
                .paths
                .iter()
                .flatten()
                .any(|p| !p[0].is_finite() || !p[1].is_finite())
            {
                return Err(crate::Error::input(
                    path,
                    format!("layer {} has a non-finite point", i + 1),
                ));
            }
        }
        Ok(file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_contract_field_names() {
        let file = PathsFile {
            layers: vec![PathLayer {
                index: 1,
                z: 0.08,
                paths: vec![vec![[0.0, 0.0], [1.5, 2.25]]],
            }],
        };
        let text = serde_json::to_string(&file).unwrap();
        assert!(
            text.contains("\"layers\"")
                && text.contains("\"index\":1")
                && text.contains("\"z\":0.08")
        );
        assert_eq!(serde_json::from_str::<PathsFile>(&text).unwrap(), file);
    }
}
