//! SVG picture of one layer's toolpaths (METHOD.md §6–7, like the paper's figure of first and
//! last layers): the plate outline, the curves coloured by print order (blue → red) and the
//! travel moves between them as thin grey lines.

use std::fmt::Write;

/// An SVG of `outline` (closed polylines, e.g. the plate's boundary loops) and
/// `curves_in_print_order`; travel moves join the end of each curve to the start of the next.
/// Coordinates are plate millimetres (y up); the picture is 1 px per 0.1 mm wide at most
/// 2000 px.
pub fn layer_svg(outline: &[Vec<[f64; 2]>], curves_in_print_order: &[Vec<[f64; 2]>]) -> String {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in outline.iter().chain(curves_in_print_order).flatten() {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    if !lo[0].is_finite() {
        lo = [0.0; 2];
        hi = [1.0; 2];
    }
    let margin = 0.02 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-3);
    let (width, height) = (hi[0] - lo[0] + 2.0 * margin, hi[1] - lo[1] + 2.0 * margin);
    let pixels = (width * 10.0).clamp(200.0, 2000.0);
    let stroke = width / pixels;
    // Flip y so the picture shows the plate as seen from above.
    let point = |p: &[f64; 2]| format!("{:.3},{:.3}", p[0] - lo[0] + margin, hi[1] - p[1] + margin);
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" viewBox="0 0 {:.3} {:.3}">"#,
        pixels,
        pixels * height / width,
        width,
        height
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for lp in outline {
        let pts: Vec<String> = lp.iter().map(point).collect();
        let _ = writeln!(
            svg,
            r#"<polygon points="{}" fill="none" stroke="black" stroke-width="{:.4}"/>"#,
            pts.join(" "),
            2.0 * stroke
        );
    }
    let count = curves_in_print_order.len().max(2) - 1;
    for (k, curve) in curves_in_print_order.iter().enumerate() {
        if let (Some(next), Some(end)) = (curves_in_print_order.get(k + 1), curve.last()) {
            if let Some(start) = next.first() {
                let _ = writeln!(
                    svg,
                    r##"<polyline points="{} {}" fill="none" stroke="#999" stroke-width="{:.4}"/>"##,
                    point(end),
                    point(start),
                    0.5 * stroke
                );
            }
        }
        let t = k as f64 / count as f64;
        let (r, g, b) = (
            (255.0 * t) as u8,
            (60.0 + 120.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
            (255.0 * (1.0 - t)) as u8,
        );
        let pts: Vec<String> = curve.iter().map(point).collect();
        let _ = writeln!(
            svg,
            r##"<polyline points="{}" fill="none" stroke="#{r:02x}{g:02x}{b:02x}" stroke-width="{:.4}" stroke-linecap="round"/>"##,
            pts.join(" "),
            4.0 * stroke
        );
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_outline_curves_and_travels() {
        let outline = vec![vec![[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 5.0]]];
        let curves = vec![
            vec![[1.0, 1.0], [9.0, 1.0]],
            vec![[9.0, 2.0], [1.0, 2.0]],
            vec![[1.0, 3.0], [9.0, 3.0]],
        ];
        let svg = layer_svg(&outline, &curves);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polygon").count(), 1);
        // Three curves and two travel moves.
        assert_eq!(svg.matches("<polyline").count(), 5);
        assert_eq!(svg.matches("#999").count(), 2);
        // First curve blue, last red; y is flipped (y = 1 mm is near the bottom).
        assert!(svg.contains("stroke=\"#0000ff\"") || svg.contains("#003cff"));
        assert!(svg.contains("#ff3c00"));
        assert!(svg.contains("1.200,4.200 9.200,4.200"));
    }
}
