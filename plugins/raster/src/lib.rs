//! The `raster` trajectory plugin (METHOD.md §6, used for calibration bars and as a simple
//! strategy): straight, evenly spaced parallel lines at one angle, clipped to the plate.
//!
//! Options: `angle_deg` (line direction in degrees; default the mean of the layer's line
//! field, averaged as doubled angles weighted by area), `offset_mm` (shift of the whole
//! family across the lines, default 0: the family is centred on the plate), `min_length_mm`
//! (shorter pieces are dropped, default half the spacing).
//!
//! Clipping works on the triangles rather than on an outline polygon, so holes and
//! non-convex plates need no special case: each line is cut by every triangle it crosses and
//! the touching pieces are merged.

use shrink_morph_plugin_api::{Options, PluginError, TrajectoryRequest};

shrink_morph_plugin_api::trajectory_plugin! {
    name: "raster",
    version: "0.1.0",
    description: "parallel lines clipped to the plate; options angle_deg, offset_mm, min_length_mm",
    generate: generate,
}

/// Option keys the plugin accepts.
pub const OPTION_KEYS: &[&str] = &["angle_deg", "offset_mm", "min_length_mm"];

/// Generates the raster lines of one layer, each as a 2-point curve in the direction of the
/// lines, sorted across the plate then along each line.
pub fn generate(request: &TrajectoryRequest<'_>) -> Result<Vec<Vec<[f64; 2]>>, PluginError> {
    let options = Options::parse(request.options, OPTION_KEYS)?;
    let spacing_mm = request.spacing_mm;
    if !(spacing_mm.is_finite() && spacing_mm > 0.0) {
        return Err(PluginError::InvalidRequest(format!(
            "spacing {spacing_mm} mm is not a positive number"
        )));
    }
    if request.vertices.iter().flatten().any(|c| !c.is_finite()) {
        return Err(PluginError::InvalidRequest(
            "a plate vertex has a non-finite coordinate".to_string(),
        ));
    }
    let angle_rad = match options.f64("angle_deg")? {
        Some(deg) => deg.to_radians(),
        None => mean_line_angle(request)?,
    };
    let offset_mm = options.f64("offset_mm")?.unwrap_or(0.0);
    // Refuse line counts that could only exhaust memory (a 1 m plate at 0.1 µm spacing).
    let (s_lo, s_hi) =
        request
            .vertices
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let s = -p[0] * angle_rad.sin() + p[1] * angle_rad.cos();
                (lo.min(s), hi.max(s))
            });
    if (s_hi - s_lo) / spacing_mm > 1e7 {
        return Err(PluginError::InvalidRequest(format!(
            "spacing {spacing_mm} mm is too small for a plate {:.1} mm across",
            s_hi - s_lo
        )));
    }
    let min_length_mm = options.f64("min_length_mm")?.unwrap_or(0.5 * spacing_mm);
    Ok(raster_lines(
        request.vertices,
        request.faces,
        angle_rad,
        spacing_mm,
        offset_mm,
        min_length_mm,
    ))
}

/// Area-weighted mean of a line field given per vertex: averages e^{2iθ} (θ and θ + π are
/// the same line) and halves the angle of the result. 0 when the field cancels out.
pub fn mean_line_angle(request: &TrajectoryRequest<'_>) -> Result<f64, PluginError> {
    if request.field_angle_rad.iter().any(|a| !a.is_finite()) {
        return Err(PluginError::InvalidRequest(
            "the direction field has a non-finite angle".to_string(),
        ));
    }
    let (mut sum_cos, mut sum_sin) = (0.0, 0.0);
    for face in request.faces {
        let [a, b, c] = face.map(|v| request.vertices[v as usize]);
        let area = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs();
        for &v in face {
            let theta = request.field_angle_rad[v as usize];
            sum_cos += area * (2.0 * theta).cos();
            sum_sin += area * (2.0 * theta).sin();
        }
    }
    if sum_cos.hypot(sum_sin) <= 1e-12 * (sum_cos.abs() + sum_sin.abs() + 1e-300) {
        return Ok(0.0);
    }
    Ok(0.5 * sum_sin.atan2(sum_cos))
}

/// Lines of direction `angle_rad`, `spacing_mm` apart, centred on the plate and shifted by
/// `offset_mm`, clipped to the union of the triangles; pieces shorter than `min_length_mm`
/// are dropped.
pub fn raster_lines(
    vertices: &[[f64; 2]],
    faces: &[[u32; 3]],
    angle_rad: f64,
    spacing_mm: f64,
    offset_mm: f64,
    min_length_mm: f64,
) -> Vec<Vec<[f64; 2]>> {
    if vertices.is_empty() || faces.is_empty() {
        return Vec::new();
    }
    // `t` runs along the lines, `s` across them.
    let along = [angle_rad.cos(), angle_rad.sin()];
    let across = [-along[1], along[0]];
    let t_of: Vec<f64> = vertices
        .iter()
        .map(|p| p[0] * along[0] + p[1] * along[1])
        .collect();
    let s_of: Vec<f64> = vertices
        .iter()
        .map(|p| p[0] * across[0] + p[1] * across[1])
        .collect();
    let used = faces.iter().flatten().map(|&v| v as usize);
    let (s_min, s_max) = used.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(s_of[v]), hi.max(s_of[v]))
    });
    let extent = s_max - s_min;
    let line_count = ((extent / spacing_mm + 0.5).floor() as usize).max(1);
    let first_s = 0.5 * (s_min + s_max) - 0.5 * (line_count as f64 - 1.0) * spacing_mm + offset_mm;
    // With an offset, lines that leave the plate on one side reappear on the other.
    let k_lo = ((s_min - first_s) / spacing_mm).ceil() as i64;
    let k_hi = ((s_max - first_s) / spacing_mm).floor() as i64;
    if k_hi < k_lo {
        return Vec::new();
    }
    let line_s = |k: i64| first_s + k as f64 * spacing_mm;
    let mut pieces: Vec<Vec<[f64; 2]>> = vec![Vec::new(); (k_hi - k_lo + 1) as usize];

    for face in faces {
        let v = face.map(|i| i as usize);
        let f_min = v.iter().map(|&i| s_of[i]).fold(f64::INFINITY, f64::min);
        let f_max = v.iter().map(|&i| s_of[i]).fold(f64::NEG_INFINITY, f64::max);
        let first = (((f_min - first_s) / spacing_mm).ceil() as i64).max(k_lo);
        let last = (((f_max - first_s) / spacing_mm).floor() as i64).min(k_hi);
        for k in first..=last {
            let s = line_s(k);
            if let Some(interval) = face_interval(v, &s_of, &t_of, s) {
                pieces[(k - k_lo) as usize].push(interval);
            }
        }
    }

    let merge_eps = 1e-9 * (1.0 + extent);
    let mut curves = Vec::new();
    for (slot, intervals) in pieces.iter_mut().enumerate() {
        let s = line_s(k_lo + slot as i64);
        intervals.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let mut current: Option<[f64; 2]> = None;
        let mut emit = |iv: [f64; 2]| {
            if iv[1] - iv[0] >= min_length_mm {
                let point = |t: f64| [t * along[0] + s * across[0], t * along[1] + s * across[1]];
                curves.push(vec![point(iv[0]), point(iv[1])]);
            }
        };
        for iv in intervals.iter() {
            current = match current {
                Some(cur) if iv[0] <= cur[1] + merge_eps => Some([cur[0], cur[1].max(iv[1])]),
                Some(cur) => {
                    emit(cur);
                    Some(*iv)
                }
                None => Some(*iv),
            };
        }
        if let Some(cur) = current {
            emit(cur);
        }
    }
    curves
}

/// The `[t_start, t_end]` interval where the line `s = const` crosses a triangle, or `None`.
///
/// A vertex exactly on the line counts as above it, so every edge is either crossed or not,
/// and neighbouring triangles compute the crossing of a shared edge identically (the edge is
/// always interpolated from its lower-numbered vertex): their intervals touch exactly.
fn face_interval(v: [usize; 3], s_of: &[f64], t_of: &[f64], s: f64) -> Option<[f64; 2]> {
    let above = v.map(|i| s_of[i] >= s);
    if above[0] == above[1] && above[1] == above[2] {
        return None;
    }
    let mut ts = [0.0; 2];
    let mut found = 0;
    for k in 0..3 {
        let (a, b) = (v[k], v[(k + 1) % 3]);
        if above[k] != above[(k + 1) % 3] {
            let (a, b) = if a < b { (a, b) } else { (b, a) };
            let w = (s - s_of[a]) / (s_of[b] - s_of[a]);
            ts[found] = t_of[a] + w * (t_of[b] - t_of[a]);
            found += 1;
        }
    }
    Some([ts[0].min(ts[1]), ts[0].max(ts[1])])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w × h` rectangle split into `n × n` cells of two triangles each.
    fn grid(w: f64, h: f64, n: usize) -> (Vec<[f64; 2]>, Vec<[u32; 3]>) {
        let mut vertices = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                vertices.push([w * i as f64 / n as f64, h * j as f64 / n as f64]);
            }
        }
        let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
        let mut faces = Vec::new();
        for j in 0..n {
            for i in 0..n {
                faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (vertices, faces)
    }

    fn request<'a>(
        vertices: &'a [[f64; 2]],
        faces: &'a [[u32; 3]],
        field: &'a [f64],
        options: &'a str,
    ) -> TrajectoryRequest<'a> {
        TrajectoryRequest {
            vertices,
            faces,
            field_angle_rad: field,
            spacing_mm: 0.5,
            layer_index: 1,
            layer_count: 2,
            layer_height_mm: 0.08,
            layer_z_mm: 0.08,
            options,
            seed: 0,
        }
    }

    #[test]
    fn horizontal_lines_fill_a_rectangle_with_one_merged_segment_per_line() {
        let (v, f) = grid(10.0, 5.0, 7);
        let field = vec![0.0; v.len()];
        let curves = generate(&request(&v, &f, &field, "angle_deg=0")).unwrap();
        // 5 mm / 0.5 mm = 10 lines at y = 0.25, 0.75, …, 4.75, each crossing the whole width
        // although it runs through many triangles.
        assert_eq!(curves.len(), 10);
        for (k, c) in curves.iter().enumerate() {
            assert_eq!(c.len(), 2);
            let y = 0.25 + 0.5 * k as f64;
            assert!((c[0][1] - y).abs() < 1e-9 && (c[1][1] - y).abs() < 1e-9);
            assert!(c[0][0].abs() < 1e-9 && (c[1][0] - 10.0).abs() < 1e-9);
        }
    }

    #[test]
    fn default_angle_is_the_mean_of_the_line_field_across_the_wrap() {
        let (v, f) = grid(4.0, 4.0, 4);
        // Half the vertices at +80°, half at -80° (= 100°): the line field's mean is 90°,
        // whereas the raw angle mean (0°) would be perpendicular to every vertex.
        let field: Vec<f64> = (0..v.len())
            .map(|i| if i % 2 == 0 { 80f64 } else { -80f64 }.to_radians())
            .collect();
        let mean = mean_line_angle(&request(&v, &f, &field, "")).unwrap();
        assert!(
            (mean.abs() - std::f64::consts::FRAC_PI_2).abs() < 0.05,
            "mean {mean}"
        );
        let curves = generate(&request(&v, &f, &field, "")).unwrap();
        for c in &curves {
            assert!(
                (c[0][0] - c[1][0]).abs() < 0.1,
                "lines must be vertical: {c:?}"
            );
        }
        assert_eq!(curves.len(), 8);
    }

    #[test]
    fn lines_stop_at_a_hole_and_resume_after_it() {
        let (v, mut f) = grid(6.0, 6.0, 6);
        // Remove the two triangles of the central cell [3,4]×[3,4]... and its neighbour,
        // leaving a 2 mm × 1 mm hole.
        f.retain(|face| {
            let cx = face.iter().map(|&i| v[i as usize][0]).sum::<f64>() / 3.0;
            let cy = face.iter().map(|&i| v[i as usize][1]).sum::<f64>() / 3.0;
            !((2.0..4.0).contains(&cx) && (3.0..4.0).contains(&cy))
        });
        let field = vec![0.0; v.len()];
        let curves = generate(&request(&v, &f, &field, "angle_deg=0")).unwrap();
        let through_hole: Vec<_> = curves
            .iter()
            .filter(|c| c[0][1] > 3.0 && c[0][1] < 4.0)
            .collect();
        assert_eq!(
            through_hole.len(),
            4,
            "two lines, each cut in two: {through_hole:?}"
        );
        for c in through_hole {
            assert!(c[1][0] <= 2.0 + 1e-9 || c[0][0] >= 4.0 - 1e-9);
        }
        assert_eq!(curves.len(), 12 + 2);
    }

    #[test]
    fn offset_and_options_are_checked() {
        let (v, f) = grid(2.0, 2.0, 2);
        let field = vec![0.0; v.len()];
        let curves = generate(&request(&v, &f, &field, "angle_deg=0 offset_mm=0.1")).unwrap();
        assert!((curves[0][0][1] - 0.35).abs() < 1e-9);
        assert!(generate(&request(&v, &f, &field, "angle=3")).is_err());
        let tiny = TrajectoryRequest {
            spacing_mm: 1e-9,
            ..request(&v, &f, &field, "")
        };
        assert!(generate(&tiny)
            .unwrap_err()
            .to_string()
            .contains("too small"));
        let nan_field = vec![f64::NAN; v.len()];
        assert!(generate(&request(&v, &f, &nan_field, "")).is_err());
    }
}
