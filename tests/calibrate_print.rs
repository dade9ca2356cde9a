//! `shrink-morph calibrate print` end to end (issue 9, item 1; METHOD.md "Calibration"):
//! the G-code is read back move by move and checked bar by bar (extents, path direction,
//! layers, temperatures, extrusion, travels over finished bars, bed limits), the
//! measurement sheet is read back as `calibrate fit` input, and bad arguments are refused
//! with one line and no file.

mod common;
use common::{shrink_morph, temp_dir};

use std::path::Path;

/// One extruding move of a bar.
#[derive(Debug, Clone, Copy)]
struct Extrusion {
    from: [f64; 2],
    to: [f64; 2],
    z: f64,
    e: f64,
}

/// What the G-code says about one bar.
#[derive(Debug, Default)]
struct BarTrace {
    number: u32,
    label_height_mm: f64,
    label_temperature_c: f64,
    /// Nozzle temperature in force at the bar's first extrusion.
    temperature_at_start_c: Option<f64>,
    /// Whether an M109 (wait) came between the bar's label and its first extrusion.
    waited: bool,
    paths: Vec<Extrusion>,
}

/// A finished bar: its footprint and height, for the travels after it.
#[derive(Debug, Clone, Copy)]
struct Obstacle {
    min: [f64; 2],
    max: [f64; 2],
    top_mm: f64,
}

/// Everything the checks need from a G-code file.
#[derive(Debug, Default)]
struct Trace {
    bars: Vec<BarTrace>,
    skirt_moves: usize,
}

fn word(words: &[&str], letter: char) -> Option<f64> {
    words.iter().find_map(|w| {
        let mut chars = w.chars();
        (chars.next() == Some(letter)).then(|| {
            let v: f64 = chars
                .as_str()
                .parse()
                .unwrap_or_else(|_| panic!("bad word {w}"));
            assert!(v.is_finite(), "non-finite word {w}");
            v
        })
    })
}

/// Reads a G-code file the way a printer would (G90/G91, M82/M83, G92, retraction) and
/// checks every move against the bed, the height limit and the bars already printed.
fn trace(text: &str, bed: ([f64; 2], [f64; 2]), max_z: f64, line_mm: f64) -> Trace {
    let mut t = Trace::default();
    let (mut x, mut y, mut z) = (None::<f64>, None::<f64>, 0.0f64);
    let (mut relative_xyz, mut relative_e) = (false, false);
    let mut e_pos = 0.0;
    // Filament pulled back by E-only moves or G10, which must be undone before printing.
    let mut retracted_mm = 0.0;
    let mut firmware_retracted = false;
    let mut feature = String::new();
    let mut temperature: Option<f64> = None;
    let mut finished: Vec<Obstacle> = Vec::new();
    // Between the first bar's label and the end G-code (start and end G-code may move
    // outside the bed, e.g. to a purge position).
    let mut in_bars = false;
    for raw in text.lines() {
        if let Some(rest) = raw.strip_prefix("; bar ") {
            if let Some((n, label)) = rest.split_once(':') {
                if let Ok(number) = n.parse::<u32>() {
                    if let Some(done) = t.bars.last() {
                        finished.push(obstacle(done, line_mm));
                    }
                    // "layer height 0.08 mm, 190 °C, ..."
                    let height = label
                        .trim()
                        .strip_prefix("layer height ")
                        .and_then(|s| s.split(" mm").next())
                        .and_then(|s| s.parse().ok())
                        .unwrap_or_else(|| panic!("bar label without layer height: {raw}"));
                    let temp = label
                        .split(", ")
                        .nth(1)
                        .and_then(|s| s.split(" °C").next())
                        .and_then(|s| s.parse().ok())
                        .unwrap_or_else(|| panic!("bar label without temperature: {raw}"));
                    in_bars = true;
                    t.bars.push(BarTrace {
                        number,
                        label_height_mm: height,
                        label_temperature_c: temp,
                        ..Default::default()
                    });
                    continue;
                }
            }
        }
        if let Some(kind) = raw.strip_prefix(";TYPE:") {
            feature = kind.to_string();
            // The end G-code follows the last bar.
            in_bars &= feature != "Custom";
            continue;
        }
        let code = raw.split(';').next().unwrap().trim();
        if code.is_empty() {
            continue;
        }
        let words: Vec<&str> = code.split_whitespace().collect();
        match words[0] {
            "G90" => relative_xyz = false,
            "G91" => relative_xyz = true,
            "M82" => relative_e = false,
            "M83" => relative_e = true,
            "G92" => {
                if let Some(e) = word(&words, 'E') {
                    e_pos = e;
                }
            }
            "M104" | "M109" => {
                // Marlin's M109 R waits for cooling too.
                let s = word(&words, 'S')
                    .or_else(|| word(&words, 'R'))
                    .expect("temperature command without S or R");
                temperature = Some(s);
                if words[0] == "M109" {
                    if let Some(bar) = t.bars.last_mut() {
                        if bar.paths.is_empty() {
                            bar.waited = true;
                        }
                    }
                }
            }
            "PRINT_START" => {
                // Klipper's start macro heats to its EXTRUDER= argument.
                temperature = words
                    .iter()
                    .find_map(|w| w.strip_prefix("EXTRUDER="))
                    .map(|v| v.parse().unwrap());
            }
            "G10" => firmware_retracted = true,
            "G11" => firmware_retracted = false,
            "G0" | "G1" => {
                if let Some(f) = word(&words, 'F') {
                    assert!(f > 0.0, "non-positive feed rate: {raw}");
                }
                let (nx, ny, nz) = (word(&words, 'X'), word(&words, 'Y'), word(&words, 'Z'));
                let from = (x, y);
                if relative_xyz {
                    x = nx.map(|d| x.unwrap_or(0.0) + d).or(x);
                    y = ny.map(|d| y.unwrap_or(0.0) + d).or(y);
                    z += nz.unwrap_or(0.0);
                } else {
                    x = nx.or(x);
                    y = ny.or(y);
                    z = nz.unwrap_or(z);
                }
                assert!((0.0..=max_z).contains(&z), "z out of range: {raw}");
                for (given, v, k) in [(nx.is_some(), x, 0), (ny.is_some(), y, 1)] {
                    if let (Some(v), true) = (v, in_bars && given) {
                        assert!(
                            v >= bed.0[k] - 1e-9 && v <= bed.1[k] + 1e-9,
                            "outside the bed: {raw}"
                        );
                    }
                }
                let de = word(&words, 'E').map(|e| {
                    let d = if relative_e { e } else { e - e_pos };
                    e_pos = if relative_e { e_pos + e } else { e };
                    d
                });
                let moved_xy = nx.is_some() || ny.is_some();
                match (moved_xy, de) {
                    (false, Some(d)) => retracted_mm -= d,
                    (true, Some(d)) if d > 0.0 => {
                        if let (Some(bar), true) = (t.bars.last_mut(), in_bars) {
                            let (Some(fx), Some(fy)) = from else {
                                panic!("extrusion from an unknown position: {raw}")
                            };
                            assert!(
                                retracted_mm.abs() < 1e-4 && !firmware_retracted,
                                "bar {}: printing while retracted by {retracted_mm} mm: {raw}",
                                bar.number
                            );
                            if bar.paths.is_empty() && feature != "Skirt/Brim" {
                                bar.temperature_at_start_c = temperature;
                            }
                            if feature == "Skirt/Brim" {
                                t.skirt_moves += 1;
                            } else {
                                bar.paths.push(Extrusion {
                                    from: [fx, fy],
                                    to: [x.unwrap(), y.unwrap()],
                                    z,
                                    e: d,
                                });
                            }
                        }
                    }
                    (true, _) => {
                        // A travel: over a finished bar the nozzle must be above it.
                        if let (Some(fx), Some(fy)) = from {
                            let to = [x.unwrap(), y.unwrap()];
                            for o in &finished {
                                if segment_meets_box([fx, fy], to, o) {
                                    assert!(
                                        z > o.top_mm + 0.3,
                                        "travel at z = {z} over a finished bar {:.2} mm tall: {raw}",
                                        o.top_mm
                                    );
                                }
                            }
                        }
                    }
                    _ => {}
                }
            }
            _ => {}
        }
    }
    t
}

fn obstacle(bar: &BarTrace, line_mm: f64) -> Obstacle {
    let (min, max) = path_box(&bar.paths);
    let top = bar.paths.iter().map(|p| p.z).fold(0.0, f64::max);
    let h = 0.5 * line_mm;
    Obstacle {
        min: [min[0] - h, min[1] - h],
        max: [max[0] + h, max[1] + h],
        top_mm: top,
    }
}

fn segment_meets_box(a: [f64; 2], b: [f64; 2], o: &Obstacle) -> bool {
    (0..=200).any(|i| {
        let t = f64::from(i) / 200.0;
        let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        (0..2).all(|k| p[k] > o.min[k] && p[k] < o.max[k])
    })
}

fn path_box(paths: &[Extrusion]) -> ([f64; 2], [f64; 2]) {
    let mut min = [f64::INFINITY; 2];
    let mut max = [f64::NEG_INFINITY; 2];
    for p in paths {
        for q in [p.from, p.to] {
            for k in 0..2 {
                min[k] = min[k].min(q[k]);
                max[k] = max[k].max(q[k]);
            }
        }
    }
    (min, max)
}

struct Expect<'a> {
    printer: &'a str,
    bed: ([f64; 2], [f64; 2]),
    max_z: f64,
    heights: Vec<f64>,
    temperatures: Vec<f64>,
    length: f64,
    width: f64,
    thickness: f64,
    notched: bool,
}

/// Runs `calibrate print` with `extra` arguments and checks the G-code and the sheet.
fn check_print(dir: &Path, extra: &[&str], x: &Expect) -> String {
    let gcode = dir.join("calib.gcode");
    let mut args = vec!["--quiet", "calibrate", "print", "--printer", x.printer];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["-o", gcode.to_str().unwrap()]);
    let (code, _, err) = shrink_morph(&args);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&gcode).unwrap();
    let line_mm = 0.4;
    let t = trace(&text, x.bed, x.max_z, line_mm);
    let n = x.heights.len();
    assert_eq!(t.bars.len(), n, "bars in the G-code");
    assert!(t.skirt_moves > 10, "no skirt");
    let area = std::f64::consts::PI * 1.75 * 1.75 / 4.0;
    for (i, bar) in t.bars.iter().enumerate() {
        let (h, temp) = (x.heights[i], x.temperatures[i]);
        assert_eq!(bar.number as usize, i + 1);
        assert!((bar.label_height_mm - h).abs() < 1e-9, "bar {}", bar.number);
        assert!((bar.label_temperature_c - temp).abs() < 1e-9);
        assert_eq!(bar.temperature_at_start_c, Some(temp), "bar {}", bar.number);
        if i > 0 && (temp - x.temperatures[i - 1]).abs() > 1e-9 {
            assert!(bar.waited, "bar {}: no M109 before it", bar.number);
        }
        // Extents: the beads (paths plus half a line each side) span length × width.
        let (min, max) = path_box(&bar.paths);
        let size = [max[0] - min[0] + line_mm, max[1] - min[1] + line_mm];
        assert!(
            (size[0] - x.length).abs() <= 0.5 * line_mm
                && (size[1] - x.width).abs() <= 0.5 * line_mm,
            "bar {}: {size:?}",
            bar.number
        );
        // Paths along the long side (X).
        let total: f64 = bar.paths.iter().map(seg_len).sum();
        let along: f64 = bar
            .paths
            .iter()
            .filter(|p| (p.to[1] - p.from[1]).abs() <= 1e-3 * (p.to[0] - p.from[0]).abs())
            .map(seg_len)
            .sum();
        assert!(
            along > 0.99 * total,
            "bar {}: {along} of {total} mm along X",
            bar.number
        );
        // Layers: round(thickness / layer height), at multiples of the layer height.
        let mut zs: Vec<f64> = bar.paths.iter().map(|p| p.z).collect();
        zs.sort_by(f64::total_cmp);
        zs.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
        let layers = (x.thickness / h).round() as usize;
        assert_eq!(zs.len(), layers, "bar {}: layers {zs:?}", bar.number);
        for (k, z) in zs.iter().enumerate() {
            assert!(
                (z - (k + 1) as f64 * h).abs() < 1e-3,
                "bar {}: z {z}",
                bar.number
            );
        }
        // Extrusion: line width × layer height × length of filament cross-section area.
        let expected = line_mm * h / area;
        for p in &bar.paths {
            let l = seg_len(p);
            if l > 0.5 {
                assert!(
                    (p.e / l / expected - 1.0).abs() < 0.05,
                    "bar {}: E {} over {l} mm",
                    bar.number,
                    p.e
                );
            }
        }
        // Notches: bar k has 2k lines per layer stopping 3 mm short of the +X end.
        let first_layer: Vec<&Extrusion> = bar.paths.iter().filter(|p| p.z == zs[0]).collect();
        let short = first_layer
            .iter()
            .filter(|p| p.from[0].max(p.to[0]) < max[0] - 2.0)
            .count();
        let notches = if x.notched {
            2 * bar.number as usize
        } else {
            0
        };
        assert_eq!(short, notches, "bar {}: notched lines", bar.number);
    }
    // The bars do not overlap.
    for a in 0..n {
        for b in a + 1..n {
            let (oa, ob) = (obstacle(&t.bars[a], line_mm), obstacle(&t.bars[b], line_mm));
            let overlap = (0..2).all(|k| oa.min[k] < ob.max[k] && ob.min[k] < oa.max[k]);
            assert!(!overlap, "bars {} and {} overlap", a + 1, b + 1);
        }
    }
    // Filament: the bars' volume (less the notches) over the filament cross-section.
    let filament: f64 = t.bars.iter().flat_map(|b| &b.paths).map(|p| p.e).sum();
    let volume: f64 = x
        .heights
        .iter()
        .map(|h| x.length * x.width * (x.thickness / h).round() * h)
        .sum();
    assert!(
        (filament * area / volume - 1.0).abs() < 0.03,
        "{filament} mm of filament for {volume} mm³"
    );

    // The sheet next to the G-code: `calibrate fit` input listing every bar, unfilled.
    let sheet_path = dir.join("calib.sheet.toml");
    let sheet = std::fs::read_to_string(&sheet_path).unwrap();
    let value: toml::Value = toml::from_str(&sheet).unwrap();
    let samples = value["sample"].as_array().unwrap();
    assert_eq!(samples.len(), n);
    for (i, s) in samples.iter().enumerate() {
        let layers = (x.thickness / x.heights[i]).round();
        assert!((s["length_before_mm"].as_float().unwrap() - x.length).abs() < 0.5 * line_mm);
        assert!((s["width_before_mm"].as_float().unwrap() - x.width).abs() < 0.5 * line_mm);
        let t_before = s["thickness_before_mm"].as_float().unwrap();
        assert!((t_before - layers * x.heights[i]).abs() < 1e-9);
        for key in [
            "length_after_mm",
            "width_after_mm",
            "thickness_after_mm",
            "curvature_per_mm",
        ] {
            assert!(s.get(key).is_none(), "the sheet fills in {key}");
        }
    }
    text
}

fn seg_len(p: &Extrusion) -> f64 {
    (p.to[0] - p.from[0]).hypot(p.to[1] - p.from[1])
}

#[test]
fn bars_have_their_settings_size_paths_and_a_sheet() {
    let dir = temp_dir("three");
    let text = check_print(
        &dir,
        &[
            "--bars",
            "3",
            "--layer-heights",
            "0.08,0.1,0.12",
            "--temperatures",
            "190,200,210",
        ],
        &Expect {
            printer: "cr10s-pro",
            bed: ([0.0, 0.0], [300.0, 300.0]),
            max_z: 400.0,
            heights: vec![0.08, 0.1, 0.12],
            temperatures: vec![190.0, 200.0, 210.0],
            length: 80.0,
            width: 20.0,
            thickness: 0.8,
            notched: true,
        },
    );
    assert!(
        text.contains("; bar 1: layer height 0.08 mm, 190 °C"),
        "label"
    );
    // Marlin 2 waits with M109 R, which also waits for cooling.
    assert!(text.contains("M109 R200") && text.contains("M109 R210"));

    // `calibrate fit` refuses the unfilled sheet, and fits it once filled in.
    let sheet_path = dir.join("calib.sheet.toml");
    let material = dir.join("fitted.toml");
    let (code, _, err) = shrink_morph(&[
        "calibrate",
        "fit",
        sheet_path.to_str().unwrap(),
        "-o",
        material.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not filled in"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!material.exists());
    let sheet = std::fs::read_to_string(&sheet_path).unwrap();
    let filled: String = sheet
        .lines()
        .map(|l| match l {
            "# length_after_mm =" => "length_after_mm = 46.4".to_string(),
            "# width_after_mm =" => "width_after_mm = 21.6".to_string(),
            "# thickness_after_mm =" => "thickness_after_mm = 1.216".to_string(),
            "# curvature_per_mm =" => "curvature_per_mm = 0.032".to_string(),
            other => other.to_string(),
        } + "\n")
        .collect();
    std::fs::write(&sheet_path, filled).unwrap();
    let (code, _, err) = shrink_morph(&[
        "--quiet",
        "calibrate",
        "fit",
        sheet_path.to_str().unwrap(),
        "-o",
        material.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let fitted = shrink_morph::profiles::load_material(material.to_str().unwrap()).unwrap();
    assert!((fitted.shrinkage.lambda1 - 0.58).abs() < 1e-9);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_flavor_and_a_centred_bed_get_valid_bars() {
    let dir = temp_dir("flavors");
    // Klipper and RRF: relative E; RRF retracts with G10/G11.
    for (printer, bed_x, bed_y, max_z) in [
        ("generic-klipper", 235.0, 235.0, 250.0),
        ("generic-rrf", 300.0, 300.0, 300.0),
        ("prusa-mk3s", 250.0, 210.0, 210.0),
    ] {
        check_print(
            &dir,
            &["--bars", "2", "--temperatures", "205,195", "--gap", "5"],
            &Expect {
                printer,
                bed: ([0.0, 0.0], [bed_x, bed_y]),
                max_z,
                heights: vec![0.08, 0.08],
                temperatures: vec![205.0, 195.0],
                length: 80.0,
                width: 20.0,
                thickness: 0.8,
                notched: true,
            },
        );
    }
    // A bed with its origin in the middle and no z-hop (only the rise between bars keeps
    // the nozzle off finished bars), shorter bars, one setting for all, no notches.
    let shipped = shrink_morph::profiles::shipped_profiles("printers");
    let cr10 = shipped.iter().find(|(n, _)| *n == "cr10s-pro").unwrap().1;
    assert!(cr10.contains("origin = \"corner\"") && cr10.contains("z_hop_mm = 0.4"));
    let centred = dir.join("centred.toml");
    let profile = cr10
        .replace("origin = \"corner\"", "origin = \"center\"")
        .replace("z_hop_mm = 0.4", "z_hop_mm = 0.0");
    std::fs::write(&centred, profile).unwrap();
    check_print(
        &dir,
        &[
            "--bars",
            "4",
            "--layer-heights",
            "0.1",
            "--length",
            "60",
            "--width",
            "15",
            "--thickness",
            "0.6",
            "--no-notches",
        ],
        &Expect {
            printer: centred.to_str().unwrap(),
            bed: ([-150.0, -150.0], [150.0, 150.0]),
            max_z: 400.0,
            heights: vec![0.1; 4],
            temperatures: vec![190.0; 4],
            length: 60.0,
            width: 15.0,
            thickness: 0.6,
            notched: false,
        },
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_arguments_exit_2_with_one_line_and_no_file() {
    let dir = temp_dir("bad");
    let gcode = dir.join("calib.gcode");
    let out = gcode.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (
            &["--bars", "3", "--layer-heights", "0.08,0.1"],
            "--layer-heights has 2 values",
        ),
        (
            &["--bars", "2", "--temperatures", "190,200,210"],
            "--temperatures has 3 values",
        ),
        (&["--bars", "0"], "--bars"),
        (&["--bars", "40"], "do not fit"),
        (&["--length", "300"], "do not fit"),
        (&["--temperatures", "120"], "outside what printer"),
        (&["--temperatures", "400"], "outside what printer"),
        (&["--layer-heights", "0.5"], "outside what printer"),
        (&["--layer-heights=-0.1"], "outside what printer"),
        (&["--layer-heights", "nan"], "outside what printer"),
        (&["--thickness", "0.1"], "fewer than 2 layers"),
        (&["--width", "0.5"], "--width"),
        (&["--gap=-1"], "--gap"),
        (&["--sheet", out], "--sheet"),
        (&["--printer", "no-such-printer"], "unknown printer"),
    ];
    for (extra, expected) in cases {
        let mut args = vec!["calibrate", "print"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", out]);
        let (code, _, err) = shrink_morph(&args);
        assert_eq!(code, 2, "{extra:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{extra:?}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(expected),
            "{extra:?}: {err}"
        );
        assert!(
            !gcode.exists() && !dir.join("calib.sheet.toml").exists(),
            "{extra:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
