//! SVG picture of one layer's toolpaths (METHOD.md §6–7, like the paper's figure of first and
//! last layers): a title, the plate outline, the curves coloured by print order (blue → red)
//! and the travel moves between them as thin grey lines, with a scale bar in mm and a legend.

use std::fmt::Write;

/// How the picture maps plate millimetres (y up) to its drawing units (mm, y down), and the
/// size of one screen pixel in those units.
struct Frame {
    lo: [f64; 2],
    hi: [f64; 2],
    margin: f64,
    /// Height of the title band above the plate.
    top: f64,
    pixel: f64,
}

impl Frame {
    fn point(&self, p: &[f64; 2]) -> String {
        format!(
            "{:.3},{:.3}",
            p[0] - self.lo[0] + self.margin,
            self.hi[1] - p[1] + self.margin + self.top
        )
    }
}

/// The colour of the curve printed at `t` ∈ [0, 1] of the layer's order: blue → green → red.
fn order_colour(t: f64) -> String {
    let (r, g, b) = (
        (255.0 * t) as u8,
        (60.0 + 120.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
        (255.0 * (1.0 - t)) as u8,
    );
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// An SVG titled `title` of `outline` (closed polylines, e.g. the plate's boundary loops) and
/// `curves_in_print_order`; travel moves join the end of each curve to the start of the next.
/// Coordinates are plate millimetres (y up); the plate is drawn 1 px per 0.1 mm wide at most
/// 2000 px, with a title band above it and a scale bar and legend below.
pub fn layer_svg(
    outline: &[Vec<[f64; 2]>],
    curves_in_print_order: &[Vec<[f64; 2]>],
    title: &str,
) -> String {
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
    let width = hi[0] - lo[0] + 2.0 * margin;
    let pixels = (width * 10.0).clamp(200.0, 2000.0);
    let pixel = width / pixels;
    let frame = Frame {
        lo,
        hi,
        margin,
        top: 30.0 * pixel,
        pixel,
    };
    // Plate, title band (30 px) and the band of the scale bar and legend (44 px).
    let height = hi[1] - lo[1] + 2.0 * margin + 74.0 * pixel;
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" viewBox="0 0 {:.3} {:.3}" font-family="sans-serif">"#,
        pixels,
        pixels * height / width,
        width,
        height
    );
    let title = escape_xml(title);
    let _ = writeln!(svg, "<title>{title}</title>");
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        svg,
        r#"<text x="{:.3}" y="{:.3}" font-size="{:.3}">{title}</text>"#,
        margin,
        20.0 * pixel,
        16.0 * pixel
    );
    draw_plate(&mut svg, &frame, outline, curves_in_print_order);
    draw_key(&mut svg, &frame, width, height - 14.0 * pixel);
    svg.push_str("</svg>\n");
    svg
}

fn draw_plate(
    svg: &mut String,
    frame: &Frame,
    outline: &[Vec<[f64; 2]>],
    curves: &[Vec<[f64; 2]>],
) {
    let stroke = frame.pixel;
    for lp in outline {
        let pts: Vec<String> = lp.iter().map(|p| frame.point(p)).collect();
        let _ = writeln!(
            svg,
            r#"<polygon points="{}" fill="none" stroke="black" stroke-width="{:.4}"/>"#,
            pts.join(" "),
            2.0 * stroke
        );
    }
    let count = curves.len().max(2) - 1;
    for (k, curve) in curves.iter().enumerate() {
        if let (Some(next), Some(end)) = (curves.get(k + 1), curve.last()) {
            if let Some(start) = next.first() {
                let _ = writeln!(
                    svg,
                    r##"<polyline points="{} {}" fill="none" stroke="#999" stroke-width="{:.4}"/>"##,
                    frame.point(end),
                    frame.point(start),
                    0.5 * stroke
                );
            }
        }
        let pts: Vec<String> = curve.iter().map(|p| frame.point(p)).collect();
        let _ = writeln!(
            svg,
            r##"<polyline points="{}" fill="none" stroke="{}" stroke-width="{:.4}" stroke-linecap="round"/>"##,
            pts.join(" "),
            order_colour(k as f64 / count as f64),
            4.0 * stroke
        );
    }
}

/// The scale bar (a round length near a fifth of the picture) at the left of the baseline
/// `y`, and the legend of the colours and the travel moves at its right.
fn draw_key(svg: &mut String, frame: &Frame, width: f64, y: f64) {
    let px = frame.pixel;
    let wanted = width / 5.0;
    let power = 10f64.powf(wanted.log10().floor());
    let bar = [5.0, 2.0, 1.0]
        .map(|m| m * power)
        .into_iter()
        .find(|&m| m <= wanted)
        .unwrap_or(power);
    let x = frame.margin;
    let _ = writeln!(
        svg,
        r#"<rect x="{x:.3}" y="{:.3}" width="{bar:.3}" height="{:.3}" fill="black"/><text x="{:.3}" y="{:.3}" font-size="{:.3}" text-anchor="middle">{} mm</text>"#,
        y - 4.0 * px,
        4.0 * px,
        x + bar / 2.0,
        y - 10.0 * px,
        12.0 * px,
        bar
    );
    // Legend: a gradient of the print order, then a travel move's grey.
    let gx = x + bar + 30.0 * px;
    let _ = writeln!(
        svg,
        r#"<defs><linearGradient id="order">{}</linearGradient></defs>"#,
        (0..=4)
            .map(|i| format!(
                r#"<stop offset="{}" stop-color="{}"/>"#,
                i as f64 / 4.0,
                order_colour(i as f64 / 4.0)
            ))
            .collect::<String>()
    );
    let _ = writeln!(
        svg,
        r##"<text x="{gx:.3}" y="{:.3}" font-size="{:.3}">print order: first</text><rect x="{:.3}" y="{:.3}" width="{:.3}" height="{:.3}" fill="url(#order)"/><text x="{:.3}" y="{:.3}" font-size="{:.3}">last</text><line x1="{:.3}" y1="{:.3}" x2="{:.3}" y2="{:.3}" stroke="#999" stroke-width="{:.4}"/><text x="{:.3}" y="{:.3}" font-size="{:.3}">travel move</text>"##,
        y,
        12.0 * px,
        gx + 105.0 * px,
        y - 10.0 * px,
        120.0 * px,
        10.0 * px,
        gx + 232.0 * px,
        y,
        12.0 * px,
        gx + 275.0 * px,
        y - 4.0 * px,
        gx + 315.0 * px,
        y - 4.0 * px,
        1.5 * px,
        gx + 322.0 * px,
        y,
        12.0 * px
    );
}

fn escape_xml(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_title_outline_curves_travels_scale_and_legend() {
        let outline = vec![vec![[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 5.0]]];
        let curves = vec![
            vec![[1.0, 1.0], [9.0, 1.0]],
            vec![[9.0, 2.0], [1.0, 2.0]],
            vec![[1.0, 3.0], [9.0, 3.0]],
        ];
        let svg = layer_svg(&outline, &curves, "layer 1 of 10 <a&b>");
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polygon").count(), 1);
        // Three curves and two travel moves.
        assert_eq!(svg.matches("<polyline").count(), 5);
        assert_eq!(svg.matches("stroke=\"#999\"").count(), 3);
        // First curve blue, last red; y is flipped (y = 1 mm is near the bottom, below the
        // title band).
        assert!(svg.contains("stroke=\"#0000ff\"") || svg.contains("#003cff"));
        assert!(svg.contains("#ff3c00"));
        let band = 30.0 * (10.4 / 200.0);
        assert!(svg.contains(&format!("1.200,{:.3} 9.200,{:.3}", 4.2 + band, 4.2 + band)));
        assert!(svg.contains("<title>layer 1 of 10 &lt;a&amp;b&gt;</title>"));
        // A 10.4 mm wide picture gets a 2 mm scale bar.
        assert!(svg.contains(">2 mm</text>") && svg.contains("print order"));
    }
}
