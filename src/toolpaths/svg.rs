//! One SVG picture per layer: the plate outline, the curves coloured by print order (blue
//! first, red last) and the travel moves between them as thin grey lines.

use std::fmt::Write;

/// Renders a layer. `outlines` are closed polygons (plate outline first, then holes) and
/// `curves` polylines in print order, all in plate millimetres.
pub fn layer_svg(title: &str, outlines: &[Vec<[f64; 2]>], curves: &[Vec<[f64; 2]>]) -> String {
    let points = outlines.iter().chain(curves).flatten();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if !lo[0].is_finite() {
        lo = [0.0; 2];
        hi = [1.0; 2];
    }
    let margin = 2.0;
    let (w, h) = (hi[0] - lo[0] + 2.0 * margin, hi[1] - lo[1] + 2.0 * margin);
    // SVG's y axis points down; flip so the picture is seen from above the bed.
    let tx = |p: &[f64; 2]| (p[0] - lo[0] + margin, hi[1] - p[1] + margin);
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}mm" height="{:.0}mm" viewBox="0 0 {w:.3} {h:.3}">"#,
        w, h
    );
    let _ = writeln!(svg, "<title>{}</title>", escape(title));
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for outline in outlines {
        let _ = write!(
            svg,
            r#"<polygon fill="none" stroke="black" stroke-width="0.3" points=""#
        );
        for p in outline {
            let (x, y) = tx(p);
            let _ = write!(svg, "{x:.3},{y:.3} ");
        }
        let _ = writeln!(svg, r#""/>"#);
    }
    let n = curves.len().max(2) - 1;
    let mut previous_end: Option<[f64; 2]> = None;
    for (i, curve) in curves.iter().enumerate() {
        let (Some(first), Some(last)) = (curve.first(), curve.last()) else {
            continue;
        };
        if let Some(end) = previous_end {
            let (x1, y1) = tx(&end);
            let (x2, y2) = tx(first);
            let _ = writeln!(
                svg,
                r##"<line x1="{x1:.3}" y1="{y1:.3}" x2="{x2:.3}" y2="{y2:.3}" stroke="#999" stroke-width="0.05"/>"##
            );
        }
        let t = i as f64 / n as f64;
        let (r, g, b) = (
            (255.0 * t) as u8,
            (80.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
            (255.0 * (1.0 - t)) as u8,
        );
        let _ = write!(
            svg,
            r##"<polyline fill="none" stroke="#{r:02x}{g:02x}{b:02x}" stroke-width="0.3" stroke-linecap="round" points=""##
        );
        for p in curve {
            let (x, y) = tx(p);
            let _ = write!(svg, "{x:.3},{y:.3} ");
        }
        let _ = writeln!(svg, r#""/>"#);
        previous_end = Some(*last);
    }
    svg.push_str("</svg>\n");
    svg
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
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
        let svg = layer_svg("layer 1 <test>", &outline, &curves);
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert_eq!(svg.matches("<line").count(), 2);
        assert_eq!(svg.matches("<polygon").count(), 1);
        assert!(svg.contains("&lt;test&gt;"));
        // First curve blue, last red.
        assert!(svg.contains("stroke=\"#0000ff\""));
        assert!(svg.contains("stroke=\"#ff00"));
        // y is flipped: the curve at y = 1 lies below (larger SVG y than) the one at y = 3.
        assert!(svg.contains("3.000,6.000") && svg.contains("3.000,4.000"));
    }
}
