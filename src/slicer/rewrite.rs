//! The rewritten file: the slicer's header and start G-code, our layers (with the slicer's
//! per-layer templates filled in), then the slicer's end G-code, statistics and
//! configuration. Statistics keep their lines and keys, with the values of the new print,
//! so printer hosts and viewers show the right time and filament.

use super::layout::{SlicedFile, Slicer, PROCESSED_MARKER};
use crate::gcode::format::{duration, num};

/// Fills a PrusaSlicer per-layer template for one layer: `[layer_num]`, `{layer_num}`,
/// `{layer_num + 1}` (and `- n`), `[layer_z]`, `{layer_z}`, `[max_layer_z]`,
/// `[total_layer_count]`. `None` when the template uses anything else (conditionals, other
/// variables), which shrink-morph cannot evaluate.
pub fn fill_layer_template(
    template: &str,
    layer_num: usize,
    layer_z_mm: f64,
    max_layer_z_mm: f64,
    total_layers: usize,
) -> Option<String> {
    let value = |expr: &str| -> Option<String> {
        let expr: String = expr.chars().filter(|c| !c.is_whitespace()).collect();
        let (name, offset) = match expr.find(['+', '-']) {
            Some(k) => (&expr[..k], expr[k..].parse::<i64>().ok()?),
            None => (expr.as_str(), 0),
        };
        match name {
            "layer_num" => Some((layer_num as i64 + offset).to_string()),
            "total_layer_count" => Some((total_layers as i64 + offset).to_string()),
            "layer_z" if offset == 0 => Some(num(layer_z_mm, 3)),
            "max_layer_z" if offset == 0 => Some(num(max_layer_z_mm, 3)),
            _ => None,
        }
    };
    let mut out = String::with_capacity(template.len() + 16);
    let mut rest = template;
    while let Some(k) = rest.find(['[', '{']) {
        out.push_str(&rest[..k]);
        let close = if rest.as_bytes()[k] == b'[' { ']' } else { '}' };
        let end = rest[k + 1..].find(close)? + k + 1;
        out.push_str(&value(&rest[k + 1..end])?);
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    Some(out)
}

/// The slicer's layer-change templates and where they go.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LayerTemplates {
    /// The templates, in the order they are written at each layer change.
    pub texts: Vec<String>,
    /// False where the slicer writes none before the first layer (PrusaSlicer ≥ 2.7.2).
    pub on_first_layer: bool,
}

/// A layer-change template uses a placeholder this program cannot fill.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TemplateError {
    /// The template whose first line is `.0` cannot be filled. Displays as that line alone,
    /// which is what the caller's warning quotes.
    #[error("{0}")]
    Unfillable(String),
}

/// Inserts each layer's filled templates after our `;LAYER:n` marker line (from layer 1 when
/// `templates.on_first_layer` is false). Fails on the first template that cannot be filled.
pub fn insert_layer_templates(
    body: &str,
    templates: &LayerTemplates,
    layer_z_mm: &[f64],
) -> Result<String, TemplateError> {
    let (on_first_layer, templates) = (templates.on_first_layer, &templates.texts);
    let total = layer_z_mm.len();
    let max_z = layer_z_mm.iter().copied().fold(0.0, f64::max);
    // Check every template once before using it.
    for t in templates {
        if fill_layer_template(
            t,
            0,
            layer_z_mm.first().copied().unwrap_or(0.0),
            max_z,
            total,
        )
        .is_none()
        {
            return Err(TemplateError::Unfillable(
                t.lines().next().unwrap_or("").to_string(),
            ));
        }
    }
    if templates.is_empty() {
        return Ok(body.to_string());
    }
    let mut out = String::with_capacity(body.len() + total * 64);
    for line in body.split_inclusive('\n') {
        out.push_str(line);
        if let Some(k) = line.trim_end().strip_prefix(";LAYER:") {
            if let Some(k) = k.parse::<usize>().ok().filter(|&k| k > 0 || on_first_layer) {
                let z = layer_z_mm.get(k).copied().unwrap_or(max_z);
                for t in templates {
                    let filled = fill_layer_template(t, k, z, max_z, total).unwrap_or_default();
                    out.push_str(&filled);
                    if !filled.ends_with('\n') {
                        out.push('\n');
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Numbers of the new print that replace the placeholder's in the statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct PrintStats {
    /// Layers printed.
    pub layers: usize,
    /// Estimated time of the body (s).
    pub print_time_s: f64,
    /// Filament (mm).
    pub filament_mm: f64,
    /// Filament volume (cm³).
    pub filament_cm3: f64,
    /// Filament mass (g).
    pub filament_g: f64,
    /// Extent of the print on the bed: min and max (x, y, z) in mm.
    pub extent_mm: ([f64; 3], [f64; 3]),
}

/// Rewrites a statistics line `; key = value` or `;KEY:value` with `value` when `line`
/// has that key; returns `None` otherwise.
fn replace_value(line: &str, key: &str, value: &str) -> Option<String> {
    let body = line.trim_end_matches(['\r', '\n']);
    let ending = &line[body.len()..];
    body.strip_prefix(key)?;
    Some(format!("{key}{value}{ending}"))
}

/// The slicer's prefix with the header values of the new print: Cura's `;TIME:`,
/// `;Filament used:`, extent and `;LAYER_COUNT:`; the header block of Bambu Studio and
/// OrcaSlicer (times, layer count, filament, height); nothing else, and never inside their
/// configuration block.
pub fn rewrite_prefix(file: &SlicedFile, stats: &PrintStats) -> String {
    let (lo, hi) = stats.extent_mm;
    let replacements = match file.slicer {
        Slicer::Cura => vec![
            (";TIME:", num(stats.print_time_s.round(), 0)),
            (
                ";Filament used:",
                format!(" {}m", num(stats.filament_mm / 1000.0, 5)),
            ),
            (";MINX:", num(lo[0], 3)),
            (";MINY:", num(lo[1], 3)),
            (";MINZ:", num(lo[2], 3)),
            (";MAXX:", num(hi[0], 3)),
            (";MAXY:", num(hi[1], 3)),
            (";MAXZ:", num(hi[2], 3)),
            (";LAYER_COUNT:", stats.layers.to_string()),
        ],
        Slicer::BambuStudio | Slicer::OrcaSlicer => bambu_header(file.prefix(), stats),
        Slicer::PrusaSlicer | Slicer::SuperSlicer => return file.prefix().to_string(),
    };
    rewrite_lines(file.prefix(), &replacements, Some(CONFIG_START))
}

/// Header-block statistics as Bambu Studio's `GCodeProcessor` fills them (OrcaSlicer's
/// are the same, `%.2f` numbers). The total time keeps the slicer's estimate of everything outside the
/// layers; the volume is written in mm³ under its `[cm^3]` label, as those slicers do.
fn bambu_header(prefix: &str, stats: &PrintStats) -> Vec<(&'static str, String)> {
    const TIMES: &str = "; model printing time: ";
    let mut replacements = vec![
        ("; total layer number: ", stats.layers.to_string()),
        ("; total filament length [mm] : ", num(stats.filament_mm, 2)),
        (
            "; total filament volume [cm^3] : ",
            num(stats.filament_cm3 * 1000.0, 2),
        ),
        ("; total filament weight [g] : ", num(stats.filament_g, 2)),
        ("; max_z_height: ", num(stats.extent_mm.1[2], 2)),
    ];
    let times = prefix.lines().find_map(|l| l.strip_prefix(TIMES));
    if let Some((model, total)) = times.and_then(|t| t.split_once("; total estimated time: ")) {
        let value = match (parse_duration(model), parse_duration(total)) {
            (Some(m), Some(t)) => format!(
                "{}; total estimated time: {}",
                duration(stats.print_time_s),
                duration((t - m).max(0.0) + stats.print_time_s)
            ),
            _ => format!(
                "{}; total estimated time: {total}",
                duration(stats.print_time_s)
            ),
        };
        replacements.push((TIMES, value));
    }
    replacements
}

/// Seconds of a duration as slicers write it (`1d 2h 3m 4s`, any part left out).
fn parse_duration(text: &str) -> Option<f64> {
    let mut seconds = 0.0;
    for part in text.split_whitespace() {
        let unit = part.chars().last()?;
        let value: f64 = part[..part.len() - 1].parse().ok()?;
        seconds += value
            * match unit {
                'd' => 86_400.0,
                'h' => 3600.0,
                'm' => 60.0,
                's' => 1.0,
                _ => return None,
            };
    }
    Some(seconds)
}

/// Where configuration blocks start (PrusaSlicer's `; prusaslicer_config = begin`,
/// Bambu Studio's and OrcaSlicer's `; CONFIG_BLOCK_START`): keys there stay as written.
const CONFIG_START: &[&str] = &["_config = begin", "; CONFIG_BLOCK_START"];

/// The slicer's suffix with the statistics of the new print (PrusaSlicer family); the
/// configuration block is untouched.
pub fn rewrite_suffix(file: &SlicedFile, stats: &PrintStats, cost_per_kg: Option<f64>) -> String {
    if file.slicer == Slicer::Cura {
        return file.suffix().to_string();
    }
    let time = duration(stats.print_time_s);
    let mut replacements = vec![
        ("; filament used [mm] = ", num(stats.filament_mm, 2)),
        ("; filament used [cm3] = ", num(stats.filament_cm3, 2)),
        ("; filament used [g] = ", num(stats.filament_g, 2)),
        ("; total filament used [g] = ", num(stats.filament_g, 2)),
        ("; estimated printing time (normal mode) = ", time.clone()),
        ("; estimated printing time (silent mode) = ", time),
        ("; total layers count = ", stats.layers.to_string()),
    ];
    if let Some(cost) = cost_per_kg {
        let c = num(cost * stats.filament_g / 1000.0, 2);
        replacements.push(("; filament cost = ", c.clone()));
        replacements.push(("; total filament cost = ", c));
    }
    rewrite_lines(file.suffix(), &replacements, Some(CONFIG_START))
}

/// Replaces the values of matching lines, up to a line ending with one of `stop` (the
/// configuration block, whose keys must stay as the slicer wrote them).
fn rewrite_lines(text: &str, replacements: &[(&str, String)], stop: Option<&[&str]>) -> String {
    let mut out = String::with_capacity(text.len() + 64);
    let mut stopped = false;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_end();
        if !stopped && stop.is_some_and(|s| s.iter().any(|s| trimmed.ends_with(s))) {
            stopped = true;
        }
        let replaced = (!stopped)
            .then(|| {
                replacements
                    .iter()
                    .find_map(|(key, value)| replace_value(line, key, value))
            })
            .flatten();
        out.push_str(replaced.as_deref().unwrap_or(line));
    }
    out
}

/// Our block between the slicer's start and end: marker and notes as comments, the body,
/// and in absolute E mode the E position the slicer's end G-code expects.
pub fn our_block(notes: &[String], body: &str, restore_e_mm: Option<f64>) -> String {
    let mut out = String::with_capacity(body.len() + 1024);
    out.push_str(PROCESSED_MARKER);
    out.push_str(&format!(
        " by shrink-morph {}: the placeholder's toolpaths were replaced by the morphing plate's\n",
        env!("CARGO_PKG_VERSION")
    ));
    for n in notes {
        out.push_str("; shrink-morph: ");
        out.push_str(n);
        out.push('\n');
    }
    out.push_str(body);
    if let Some(e) = restore_e_mm {
        out.push_str(&format!(
            "G92 E{} ; E position the slicer's end G-code continues from\n",
            num(e, 5)
        ));
    }
    out
}

/// `text` (written with `\n` line endings) with `newline` line endings.
pub fn with_newlines(text: &str, newline: &str) -> String {
    text.replace('\n', newline)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layer_templates_fill_known_placeholders_and_refuse_others() {
        let t = ";BEFORE\n;{layer_z} [layer_num] {layer_num + 1}/[total_layer_count]\n";
        assert_eq!(
            fill_layer_template(t, 2, 0.24, 0.8, 10).as_deref(),
            Some(";BEFORE\n;0.24 2 3/10\n")
        );
        assert_eq!(
            fill_layer_template("M117 {if layer_num==0}x{endif}", 0, 0.1, 0.8, 10),
            None
        );
        assert_eq!(
            fill_layer_template("M117 [layer_height]", 0, 0.1, 0.8, 10),
            None
        );
        assert_eq!(
            fill_layer_template("M117 {layer_num", 0, 0.1, 0.8, 10),
            None
        );
    }

    #[test]
    fn templates_go_after_each_layer_marker() {
        let body = ";LAYER_CHANGE\n;LAYER:0\nG1 X1\n;LAYER_CHANGE\n;LAYER:1\nG1 X2\n";
        let mut templates = LayerTemplates {
            texts: vec![";L{layer_num}".to_string()],
            on_first_layer: true,
        };
        let out = insert_layer_templates(body, &templates, &[0.08, 0.16]).unwrap();
        assert_eq!(
            out,
            ";LAYER_CHANGE\n;LAYER:0\n;L0\nG1 X1\n;LAYER_CHANGE\n;LAYER:1\n;L1\nG1 X2\n"
        );
        // PrusaSlicer 2.7.2 and later: nothing before the first layer.
        templates.on_first_layer = false;
        let out = insert_layer_templates(body, &templates, &[0.08, 0.16]).unwrap();
        assert_eq!(
            out,
            ";LAYER_CHANGE\n;LAYER:0\nG1 X1\n;LAYER_CHANGE\n;LAYER:1\n;L1\nG1 X2\n"
        );
        templates.texts = vec!["{bad}".to_string()];
        assert!(insert_layer_templates(body, &templates, &[0.08, 0.16]).is_err());
    }

    #[test]
    fn bambu_header_times_keep_the_time_outside_the_layers() {
        assert_eq!(parse_duration("1h 2m 3s"), Some(3723.0));
        assert_eq!(parse_duration("1d 5s"), Some(86_405.0));
        assert_eq!(parse_duration("5 min"), None);
        let stats = PrintStats {
            layers: 10,
            print_time_s: 600.0,
            filament_mm: 1000.0,
            filament_cm3: 2.405,
            filament_g: 2.98,
            extent_mm: ([0.0; 3], [1.0, 1.0, 0.8]),
        };
        let prefix = "; HEADER_BLOCK_START\n; model printing time: 19m 47s; total estimated time: 25m 15s\n; total layer number: 165\n; HEADER_BLOCK_END\n; CONFIG_BLOCK_START\n; total layer number: 3\n";
        let out = rewrite_lines(prefix, &bambu_header(prefix, &stats), Some(CONFIG_START));
        assert_eq!(out, "; HEADER_BLOCK_START\n; model printing time: 10m 0s; total estimated time: 15m 28s\n; total layer number: 10\n; HEADER_BLOCK_END\n; CONFIG_BLOCK_START\n; total layer number: 3\n");
    }

    #[test]
    fn statistics_values_change_but_the_config_block_does_not() {
        let suffix = "M84\n; filament used [mm] = 1707.54\n; estimated printing time (normal mode) = 52m 12s\n\n; prusaslicer_config = begin\n; filament used [mm] = 1\n";
        let out = rewrite_lines(
            suffix,
            &[("; filament used [mm] = ", "12.5".to_string())],
            Some(CONFIG_START),
        );
        assert_eq!(
            out,
            "M84\n; filament used [mm] = 12.5\n; estimated printing time (normal mode) = 52m 12s\n\n; prusaslicer_config = begin\n; filament used [mm] = 1\n"
        );
    }
}
