//! What the benchmark examples share: the paper's models with the settings of the issues'
//! reference runs, the reference implementation's timings on this machine, and peak memory.

use shrink_morph::commands::args::{Cli, Command, DesignArgs};
use std::path::PathBuf;

/// A benchmark model: its target file and `design` arguments.
pub struct BenchModel {
    /// Target mesh.
    pub path: PathBuf,
    /// `design` arguments (width, wD, min-faces as in the reference runs).
    pub args: DesignArgs,
    /// Reference C++ on this 2-core machine: (flattening, initial simulation) seconds.
    pub reference_s: (f64, f64),
}

/// The model called `name` (saddle, beetle, face, top, hat, hemisphere, or cap: the bundled
/// `examples/meshes/cap.obj` with default settings).
pub fn bench_model(name: &str) -> Option<BenchModel> {
    // (file, width, wD, min faces, reference flattening s, reference initial simulation s).
    let (file, width, wd, min_faces, reference_s) = match name {
        "saddle" => ("saddle.obj", 100.0, 0.0, 2048, (0.10, 2.5)),
        "beetle" => ("beetle.obj", 200.0, 0.0, 2112, (1.24, 4.8)),
        "face" => ("face.obj", 200.0, 0.1, 3996, (7.1, 17.4)),
        "top" => ("top.obj", 250.0, 0.0, 3584, (1.43, 23.3)),
        "hat" => ("hat.obj", 100.0, 0.1, 11008, (18.2, 31.6)),
        "hemisphere" => ("hemisphere.obj", 150.0, 0.1, 3248, (4.15, 8.5)),
        "cap" => ("cap.obj", 100.0, 0.0, 1000, (f64::NAN, f64::NAN)),
        _ => return None,
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let path = if name == "cap" {
        root.join("examples/meshes").join(file)
    } else {
        root.join("../shared/meshes").join(file)
    };
    let argv = [
        "shrink-morph".to_string(),
        "design".into(),
        path.to_string_lossy().into_owned(),
        "--width".into(),
        width.to_string(),
        "--smoothing".into(),
        wd.to_string(),
        "--min-faces".into(),
        min_faces.to_string(),
    ];
    let cli = <Cli as clap::Parser>::parse_from(argv);
    let Command::Design(args) = cli.command else {
        unreachable!("the argument list is a design command")
    };
    Some(BenchModel {
        path,
        args,
        reference_s,
    })
}

/// Peak resident memory of this process so far (VmHWM, MiB; NaN where unavailable).
pub fn peak_memory_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map(|kib| kib / 1024.0)
        .unwrap_or(f64::NAN)
}
