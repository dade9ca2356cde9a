//! `simulated.ply`: the simulated shape with a per-vertex colour for its distance to the
//! target, readable by MeshLab and Blender (ASCII PLY, `red green blue` uchar properties).

use crate::mesh::TriMesh;
use crate::Result;
use std::path::Path;

/// Colour of `t` in [0, 1] on a blue → green → yellow → red ramp.
pub fn ramp(t: f64) -> [u8; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let stops = [
        [49.0, 54.0, 149.0],
        [69.0, 171.0, 117.0],
        [253.0, 231.0, 37.0],
        [215.0, 48.0, 39.0],
    ];
    let x = t * 3.0;
    let i = (x.floor() as usize).min(2);
    let f = x - i as f64;
    let mut c = [0u8; 3];
    for k in 0..3 {
        c[k] = (stops[i][k] + f * (stops[i + 1][k] - stops[i][k])).round() as u8;
    }
    c
}

/// Writes `mesh` coloured by `values` per vertex, mapping `range.0..range.1` onto the ramp.
pub fn write_colored_ply(
    path: &Path,
    mesh: &TriMesh,
    values: &[f64],
    range: (f64, f64),
    comment: &str,
) -> Result<()> {
    super::write_atomic(path, |w| {
        writeln!(w, "ply\nformat ascii 1.0")?;
        writeln!(w, "comment {}", comment.replace('\n', " "))?;
        writeln!(
            w,
            "comment colour range {} to {} mm (blue to red)",
            range.0, range.1
        )?;
        writeln!(w, "element vertex {}", mesh.vertex_count())?;
        writeln!(w, "property double x\nproperty double y\nproperty double z")?;
        writeln!(
            w,
            "property uchar red\nproperty uchar green\nproperty uchar blue"
        )?;
        writeln!(w, "property double quality")?;
        writeln!(w, "element face {}", mesh.face_count())?;
        writeln!(w, "property list uchar int vertex_indices\nend_header")?;
        let span = (range.1 - range.0).max(f64::MIN_POSITIVE);
        for (p, v) in mesh.positions.iter().zip(values) {
            let [r, g, b] = ramp((v - range.0) / span);
            writeln!(w, "{} {} {} {r} {g} {b} {v}", p.x, p.y, p.z)?;
        }
        for f in &mesh.faces {
            writeln!(w, "3 {} {} {}", f[0], f[1], f[2])?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn ply_has_header_counts_and_colours() {
        let mesh = TriMesh::new(
            vec![
                Vector3::zeros(),
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2]],
        );
        let dir = std::env::temp_dir().join(format!("sm-ply-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.ply");
        write_colored_ply(&path, &mesh, &[0.0, 0.5, 1.0], (0.0, 1.0), "test").unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("element vertex 3") && text.contains("element face 1"));
        assert!(text.contains("0 0 0 49 54 149 0"), "{text}");
        assert!(text.contains("0 1 0 215 48 39 1"));
        assert!(text.trim_end().ends_with("3 0 1 2"));
        assert_eq!(ramp(0.5), [161, 201, 77]);
    }
}
