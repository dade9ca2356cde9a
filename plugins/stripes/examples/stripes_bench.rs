//! Benchmark of the stripes plugin (METHOD.md §6) on synthetic plates: for each plate and
//! field, computes every layer's curves, prints the time and the quality measures per layer.
//!
//! Usage: `cargo run --release -p shrink-morph-stripes --example stripes_bench -- [options]`
//!   --edge X      longest edge in spacings (default: the crate default)
//!   --turn DEG    refine where the field turns more than DEG per edge
//!   --min-edge X  smallest refined edge in spacings
//!   --iters N     most inverse iterations per layer
//!   --align A     alignment weight (1 = isotropic energy)
//!   --trim X      shorten stripes ending at forks by X spacings
//!   --mesh MM     edge length of the synthetic input plates (default 2)
//!   --layers N    layers per case (default 10)
//!   --only NAME   run only cases whose name contains NAME
//!   --svg DIR     write one SVG per layer into DIR
//!   --obj FILE    also run an OBJ mesh projected onto its xy-plane, scaled to 100 mm, with
//!                 the saddle-like field and bending (a stand-in until flattened plates exist)

use std::f64::consts::FRAC_PI_2;
use std::time::Instant;

use shrink_morph_stripes::synthetic::{annulus, disc, rectangle, Plate};
use shrink_morph_stripes::{
    layer_angle, layer_quality, layer_svg, AngleField, StripeOptions, StripeSolver,
};

type FieldFn = fn([f64; 2]) -> f64;

struct Case {
    name: &'static str,
    plate: Plate,
    /// θ1 and θ2 per point; layer k uses θ1 + ((k−1)/(n−1) − ½)·θ2.
    theta1: FieldFn,
    theta2: FieldFn,
}

fn zero(_: [f64; 2]) -> f64 {
    0.0
}
fn uniform(_: [f64; 2]) -> f64 {
    0.3
}
fn concentric(p: [f64; 2]) -> f64 {
    p[1].atan2(p[0]) + FRAC_PI_2
}
fn radial(p: [f64; 2]) -> f64 {
    p[1].atan2(p[0])
}
fn smooth(p: [f64; 2]) -> f64 {
    0.3 * (p[0] / 20.0).sin() + 0.2 * p[1] / 50.0
}
fn saddle_like(p: [f64; 2]) -> f64 {
    // Paths along x in the middle turning towards ±45° at the corners, like a saddle's θ1.
    0.8 * (p[0] * p[1] / 2500.0).tanh()
}
fn bending(p: [f64; 2]) -> f64 {
    // θ2 of a few tens of degrees that varies over the plate.
    0.6 * (p[0].hypot(p[1]) / 25.0).cos()
}
fn quarter_turn(_: [f64; 2]) -> f64 {
    FRAC_PI_2
}

/// Reads `v` and `f` lines of an OBJ file, drops z, centres and scales the largest extent to
/// `width_mm`, and orients every face counter-clockwise.
fn projected_obj(path: &str, width_mm: f64) -> Plate {
    let text = std::fs::read_to_string(path).expect("read OBJ");
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for line in text.lines() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let xy: Vec<f64> = words.take(2).map(|w| w.parse().expect("number")).collect();
                vertices.push([xy[0], xy[1]]);
            }
            Some("f") => {
                let ids: Vec<usize> = words
                    .map(|w| {
                        w.split('/')
                            .next()
                            .unwrap()
                            .parse::<usize>()
                            .expect("index")
                            - 1
                    })
                    .collect();
                for k in 1..ids.len() - 1 {
                    faces.push([ids[0], ids[k], ids[k + 1]]);
                }
            }
            _ => {}
        }
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &vertices {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    let scale = width_mm / (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    for p in &mut vertices {
        *p = [(p[0] - centre[0]) * scale, (p[1] - centre[1]) * scale];
    }
    for f in &mut faces {
        let [a, b, c] = f.map(|v| vertices[v]);
        if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) < 0.0 {
            f.swap(1, 2);
        }
    }
    Plate { vertices, faces }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let mut options = StripeOptions::default();
    if let Some(v) = value("--edge") {
        options.max_edge_spacings = v.parse().expect("--edge takes a number");
    }
    if let Some(v) = value("--turn") {
        options.max_turn_deg = v.parse().expect("--turn takes a number");
    }
    if let Some(v) = value("--min-edge") {
        options.min_edge_spacings = v.parse().expect("--min-edge takes a number");
    }
    if let Some(v) = value("--align") {
        options.alignment_weight = v.parse().expect("--align takes a number");
    }
    if let Some(v) = value("--trim") {
        options.fork_trim_spacings = v.parse().expect("--trim takes a number");
    }
    if let Some(v) = value("--iters") {
        options.max_iterations = v.parse().expect("--iters takes a number");
    }
    let mesh_mm: f64 = value("--mesh").map_or(2.0, |v| v.parse().expect("--mesh takes mm"));
    let layers: usize = value("--layers").map_or(10, |v| v.parse().expect("--layers takes N"));
    let only = value("--only");
    let svg_dir = value("--svg");
    let spacing = 0.4;

    let cases: Vec<Case> = vec![
        Case {
            name: "disc100-uniform",
            plate: disc(50.0, mesh_mm),
            theta1: uniform,
            theta2: zero,
        },
        Case {
            name: "disc100-concentric",
            plate: disc(50.0, mesh_mm),
            theta1: concentric,
            theta2: zero,
        },
        Case {
            name: "disc100-radial",
            plate: disc(50.0, mesh_mm),
            theta1: radial,
            theta2: zero,
        },
        Case {
            name: "disc100-smooth",
            plate: disc(50.0, mesh_mm),
            theta1: smooth,
            theta2: zero,
        },
        Case {
            name: "disc100-saddle-like+bending",
            plate: disc(50.0, mesh_mm),
            theta1: saddle_like,
            theta2: bending,
        },
        Case {
            name: "rect100x60-smooth+bending",
            plate: rectangle(100.0, 60.0, mesh_mm),
            theta1: smooth,
            theta2: bending,
        },
        Case {
            name: "rect100x60-crossply",
            plate: rectangle(100.0, 60.0, mesh_mm),
            theta1: zero,
            theta2: quarter_turn,
        },
        Case {
            name: "annulus20-100-concentric",
            plate: annulus(10.0, 50.0, mesh_mm),
            theta1: concentric,
            theta2: zero,
        },
    ];

    let mut cases = cases;
    if let Some(path) = value("--obj") {
        cases.push(Case {
            name: "obj-projected-saddle-like+bending",
            plate: projected_obj(&path, 100.0),
            theta1: saddle_like,
            theta2: bending,
        });
    }
    println!(
        "options: {options:?}, input mesh {mesh_mm} mm, spacing {spacing} mm, {layers} layers"
    );
    for case in cases {
        if only
            .as_ref()
            .is_some_and(|o| !case.name.contains(o.as_str()))
        {
            continue;
        }
        let plate = &case.plate;
        let theta1: Vec<f64> = plate.vertices.iter().map(|&p| (case.theta1)(p)).collect();
        let theta2: Vec<f64> = plate.vertices.iter().map(|&p| (case.theta2)(p)).collect();
        let fields: Vec<Vec<f64>> = (1..=layers)
            .map(|k| {
                theta1
                    .iter()
                    .zip(&theta2)
                    .map(|(&t1, &t2)| layer_angle(t1, t2, k, layers))
                    .collect()
            })
            .collect();
        // Refine for the first, middle and last layers' fields.
        let representative: Vec<AngleField> = [0, layers / 2, layers - 1]
            .iter()
            .map(|&k| AngleField::PerVertex(&fields[k]))
            .collect();
        println!(
            "\n== {} ({} vertices, {} faces)",
            case.name,
            plate.vertices.len(),
            plate.faces.len()
        );
        let start = Instant::now();
        let mut solver = StripeSolver::new(
            &plate.vertices,
            &plate.faces,
            spacing,
            &representative,
            options.clone(),
        )
        .expect("solver setup");
        let setup = start.elapsed().as_secs_f64();
        let mut results = Vec::new();
        for field in &fields {
            results.push(
                solver
                    .solve_layer(AngleField::PerVertex(field))
                    .expect("layer"),
            );
        }
        let total = start.elapsed().as_secs_f64();
        let (rv, rf) = solver.refined_plate();
        println!(
            "refined plate {} vertices, {} faces; setup {:.3} s; all {} layers {:.3} s",
            rv.len(),
            rf.len(),
            setup,
            layers,
            total
        );
        let mut all_pass = true;
        for (k, (result, field)) in results.iter().zip(&fields).enumerate() {
            let s = &result.stats;
            let q = layer_quality(
                &plate.vertices,
                &plate.faces,
                AngleField::PerVertex(field),
                &result.curves,
                spacing,
            )
            .expect("quality");
            all_pass &= q.meets_targets();
            println!(
                "layer {:2}: solve {:.3} s ({} it{}) extract {:.3} s zeros {} sing {} | {} {}",
                k + 1,
                s.solve_seconds,
                s.iterations,
                if s.warm_started { ", warm" } else { "" },
                s.extract_seconds,
                s.zero_faces,
                s.field_singular_faces,
                q.summary(),
                if q.meets_targets() { "PASS" } else { "fail" }
            );
            if let Some(dir) = &svg_dir {
                std::fs::create_dir_all(dir).expect("svg dir");
                let outline = vec![];
                let svg = layer_svg(&outline, &result.curves);
                let path = format!("{dir}/{}-layer-{:02}.svg", case.name, k + 1);
                std::fs::write(path, svg).expect("write svg");
            }
        }
        println!(
            "{}: {}",
            case.name,
            if all_pass {
                "every layer meets the targets"
            } else {
                "some layers miss a target"
            }
        );
    }
}
