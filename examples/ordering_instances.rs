//! The ordering problems of real design layers (METHOD.md §7, the 2opt target of the plugin
//! issue): for each design directory (`plate.json` + `paths.json` from `shrink-morph
//! design`) and each layer, orders that layer's curves with `greedy`, with `2opt` as the
//! host runs it (default options, seed = layer index) and with `2opt` given 5 s, and prints
//! travel and time per layer. With `--dump OUT` it also writes every instance as
//! `OUT/<design>-layer-NN.json` (`{"start": [x, y], "curves": [[first, last], ...]}`) for
//! `bench/ortools_ordering.py`, which solves exactly the same problems with OR-Tools.
//!
//! Run: `cargo run --release --example ordering_instances -- DIR [DIR ...] [--dump OUT]
//! [--long-ms MS] [--options "key=value ..."]`; `--options` are passed to the default-run
//! `2opt` column (e.g. `kicks=4000`) to try settings on real layers.
//!
//! The problem is the host's (`toolpaths::generate`): visit every curve once, entered at
//! either endpoint and left at the other; only pen-up travel counts; the first layer starts
//! at the plate's lower-left bounding-box corner, every later layer at the last point printed
//! on the layer below (taken from `paths.json`, so all solvers see the start the design saw).

use std::path::{Path, PathBuf};
use std::time::Instant;

use shrink_morph::formats::{PathsFile, PlateFile};
use shrink_morph::plugin_host::{Ordering, PluginRegistry};
use shrink_morph::{Error, Result};
use shrink_morph_greedy::travel_mm;

/// One layer's ordering problem.
struct Instance {
    layer: u32,
    start: [f64; 2],
    curves: Vec<Vec<[f64; 2]>>,
}

/// The layers of one design as the host's ordering plugin saw them.
fn instances(dir: &Path) -> Result<Vec<Instance>> {
    let plate = PlateFile::read(&dir.join("plate.json"))?;
    let paths = PathsFile::read(&dir.join("paths.json"))?;
    let mut start = plate.vertices.iter().fold([f64::INFINITY; 2], |lo, p| {
        [lo[0].min(p[0]), lo[1].min(p[1])]
    });
    let mut out = Vec::new();
    for layer in &paths.layers {
        out.push(Instance {
            layer: layer.index,
            start,
            curves: layer.paths.clone(),
        });
        if let Some(last) = layer.paths.last().and_then(|c| c.last()) {
            start = *last;
        }
    }
    Ok(out)
}

fn endpoints(curves: &[Vec<[f64; 2]>]) -> Vec<[[f64; 2]; 2]> {
    curves
        .iter()
        .map(|c| [c[0], *c.last().expect("paths.json curves have points")])
        .collect()
}

/// Runs `plugin` with `options` and returns (travel mm, seconds).
fn timed(
    registry: &PluginRegistry,
    plugin: &str,
    instance: &Instance,
    options: &str,
) -> Result<(f64, f64)> {
    let ordering = registry.ordering(plugin)?;
    let t = Instant::now();
    let order: Ordering = ordering.order(
        &instance.curves,
        instance.start,
        options,
        u64::from(instance.layer),
    )?;
    let seconds = t.elapsed().as_secs_f64();
    Ok((
        travel_mm(&endpoints(&instance.curves), instance.start, &order),
        seconds,
    ))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut dump: Option<PathBuf> = None;
    let mut long_ms = 5000u64;
    let mut two_opt_options = String::new();
    let mut dirs = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--dump" => dump = it.next().map(PathBuf::from),
            "--options" => two_opt_options = it.next().cloned().unwrap_or_default(),
            "--long-ms" => {
                long_ms = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| Error::usage("--long-ms needs a number of milliseconds"))?;
            }
            _ => dirs.push(PathBuf::from(a)),
        }
    }
    if dirs.is_empty() {
        return Err(Error::usage(
            "usage: ordering_instances DIR [DIR ...] [--dump OUT] [--long-ms MS] [--options OPTS]",
        ));
    }
    if let Some(out) = &dump {
        std::fs::create_dir_all(out).map_err(|e| Error::io(out, &e))?;
    }
    let registry = PluginRegistry::builtins_only();
    let long_options = format!("time_budget_ms={long_ms} kicks=1000000000");
    for dir in &dirs {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "design".into());
        println!("{}", dir.display());
        println!(
            "{:>5} {:>6} {:>10} {:>10} {:>8} {:>10} {:>8} {:>10} {:>8}",
            "layer", "curves", "design mm", "greedy mm", "s", "2opt mm", "s", "2opt-long", "s"
        );
        let mut sums = [0.0f64; 6];
        for instance in instances(dir)? {
            if let Some(out) = &dump {
                let json = serde_json::json!({
                    "design": name,
                    "layer": instance.layer,
                    "start": instance.start,
                    "curves": endpoints(&instance.curves),
                });
                let path = out.join(format!("{name}-layer-{:02}.json", instance.layer));
                std::fs::write(&path, json.to_string()).map_err(|e| Error::io(&path, &e))?;
            }
            let identity = Ordering {
                order: (0..instance.curves.len()).collect(),
                reversed: vec![false; instance.curves.len()],
            };
            let design = travel_mm(&endpoints(&instance.curves), instance.start, &identity);
            let (g, tg) = timed(&registry, "greedy", &instance, "")?;
            let (o, to) = timed(&registry, "2opt", &instance, &two_opt_options)?;
            let (l, tl) = timed(&registry, "2opt", &instance, &long_options)?;
            for (s, v) in sums.iter_mut().zip([g, tg, o, to, l, tl]) {
                *s += v;
            }
            println!(
                "{:>5} {:>6} {design:>10.1} {g:>10.1} {tg:>8.4} {o:>10.1} {to:>8.4} {l:>10.1} {tl:>8.3}",
                instance.layer,
                instance.curves.len(),
            );
        }
        let [g, tg, o, to, l, tl] = sums;
        println!(
            "{:>5} {:>6} {:>10} {g:>10.1} {tg:>8.4} {o:>10.1} {to:>8.4} {l:>10.1} {tl:>8.3}",
            "sum", "", ""
        );
        println!();
    }
    Ok(())
}
