//! Benchmark of the stripes plugin (METHOD.md §6) on synthetic plates: for each plate and
//! field, computes every layer's curves, prints the time and the quality measures per layer.
//!
//! Usage: `cargo run --release -p shrink-morph-stripes --example stripes_bench -- [options]`
//!   --edge X      longest edge in spacings (default: the crate default)
//!   --turn DEG    refine where the field turns more than DEG per edge
//!   --min-edge X  smallest refined edge in spacings
//!   --iters N     most inverse iterations per layer
//!   --energy-tol X  stop iterating at this fraction of ν² (see `StripeOptions`)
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
    layer_angle, layer_quality, layer_svg, AngleField, StripeOptions, StripeResult, StripeSolver,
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

/// The value after `flag` on the command line.
fn flag_value(args: &[String], flag: &str) -> Option<String> {
    args.iter()
        .position(|a| a == flag)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

/// The stripe options with the command line's overrides.
fn options_from_args(args: &[String]) -> StripeOptions {
    let mut options = StripeOptions::default();
    let number = |flag: &str| {
        flag_value(args, flag).map(|v| {
            v.parse::<f64>()
                .unwrap_or_else(|_| panic!("{flag} takes a number"))
        })
    };
    if let Some(v) = number("--edge") {
        options.max_edge_spacings = v;
    }
    if let Some(v) = number("--turn") {
        options.max_turn_deg = v;
    }
    if let Some(v) = number("--min-edge") {
        options.min_edge_spacings = v;
    }
    if let Some(v) = number("--align") {
        options.alignment_weight = v;
    }
    if let Some(v) = number("--trim") {
        options.fork_trim_spacings = v;
    }
    if let Some(v) = number("--energy-tol") {
        options.energy_tolerance = v;
    }
    if let Some(v) = flag_value(args, "--iters") {
        options.max_iterations = v.parse().expect("--iters takes a number");
    }
    options
}

/// The synthetic plates and fields, meshed at `mesh_mm`.
fn cases(mesh_mm: f64) -> Vec<Case> {
    let case = |name, plate, theta1, theta2| Case {
        name,
        plate,
        theta1,
        theta2,
    };
    let disc100 = || disc(50.0, mesh_mm);
    vec![
        case("disc100-uniform", disc100(), uniform, zero),
        case("disc100-concentric", disc100(), concentric, zero),
        case("disc100-radial", disc100(), radial, zero),
        case("disc100-smooth", disc100(), smooth, zero),
        case(
            "disc100-saddle-like+bending",
            disc100(),
            saddle_like,
            bending,
        ),
        case(
            "rect100x60-smooth+bending",
            rectangle(100.0, 60.0, mesh_mm),
            smooth,
            bending,
        ),
        case(
            "rect100x60-crossply",
            rectangle(100.0, 60.0, mesh_mm),
            zero,
            quarter_turn,
        ),
        case(
            "annulus20-100-concentric",
            annulus(10.0, 50.0, mesh_mm),
            concentric,
            zero,
        ),
    ]
}

/// How one case is run.
struct Run<'a> {
    layers: usize,
    spacing: f64,
    options: &'a StripeOptions,
    svg_dir: Option<&'a str>,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let options = options_from_args(&args);
    let mesh_mm: f64 =
        flag_value(&args, "--mesh").map_or(2.0, |v| v.parse().expect("--mesh takes mm"));
    let layers: usize =
        flag_value(&args, "--layers").map_or(10, |v| v.parse().expect("--layers takes N"));
    let only = flag_value(&args, "--only");
    let svg_dir = flag_value(&args, "--svg");
    let spacing = 0.4;
    let mut cases = cases(mesh_mm);
    if let Some(path) = flag_value(&args, "--obj") {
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
    let run = Run {
        layers,
        spacing,
        options: &options,
        svg_dir: svg_dir.as_deref(),
    };
    for case in cases {
        if only
            .as_ref()
            .is_some_and(|o| !case.name.contains(o.as_str()))
        {
            continue;
        }
        run_case(&case, &run);
    }
}

/// Every layer's field of `case`: θ1 + t·θ2 at the vertices.
fn layer_fields(case: &Case, layers: usize) -> Vec<Vec<f64>> {
    let plate = &case.plate;
    let theta1: Vec<f64> = plate.vertices.iter().map(|&p| (case.theta1)(p)).collect();
    let theta2: Vec<f64> = plate.vertices.iter().map(|&p| (case.theta2)(p)).collect();
    (1..=layers)
        .map(|k| {
            theta1
                .iter()
                .zip(&theta2)
                .map(|(&t1, &t2)| layer_angle(t1, t2, k, layers))
                .collect()
        })
        .collect()
}

/// Solves every layer of `case` and prints its timings and quality.
fn run_case(case: &Case, run: &Run) {
    let plate = &case.plate;
    let fields = layer_fields(case, run.layers);
    // Refine for the first, middle and last layers' fields.
    let representative: Vec<AngleField> = [0, run.layers / 2, run.layers - 1]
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
        run.spacing,
        &representative,
        run.options.clone(),
    )
    .expect("solver setup");
    let setup = start.elapsed().as_secs_f64();
    let results: Vec<_> = fields
        .iter()
        .map(|field| {
            solver
                .solve_layer(AngleField::PerVertex(field))
                .expect("layer")
        })
        .collect();
    let total = start.elapsed().as_secs_f64();
    let (rv, rf) = solver.refined_plate();
    println!(
        "refined plate {} vertices, {} faces; setup {:.3} s; all {} layers {:.3} s",
        rv.len(),
        rf.len(),
        setup,
        run.layers,
        total
    );
    let mut all_pass = true;
    for (k, (result, field)) in results.iter().zip(&fields).enumerate() {
        all_pass &= report_layer(case, k, result, field, run);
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

/// Prints layer `k`'s statistics and quality (and writes its SVG); whether it meets the targets.
fn report_layer(case: &Case, k: usize, result: &StripeResult, field: &[f64], run: &Run) -> bool {
    let plate = &case.plate;
    let s = &result.stats;
    let q = layer_quality(
        &plate.vertices,
        &plate.faces,
        AngleField::PerVertex(field),
        &result.curves,
        run.spacing,
    )
    .expect("quality");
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
    if let Some(dir) = run.svg_dir {
        std::fs::create_dir_all(dir).expect("svg dir");
        let svg = layer_svg(
            &[],
            &result.curves,
            &format!("{} layer {}", case.name, k + 1),
        );
        let path = format!("{dir}/{}-layer-{:02}.svg", case.name, k + 1);
        std::fs::write(path, svg).expect("write svg");
    }
    q.meets_targets()
}
