//! Plugin system end to end (issue 5): plugins loaded from their built shared libraries agree
//! with their built-in copies, misbehaving or broken plugins are refused with clear errors
//! while the host keeps working, a C plugin compiled against `shrink_morph_plugin.h` loads
//! and runs, and `2opt` beats `greedy`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Instant;

use shrink_morph::plugin_host::{
    apply_ordering, ordering_from_file, trajectory_from_file, Ordering, PluginKind, PluginOrigin,
    PluginRegistry, TrajectoryRequest,
};

const REPO: &str = env!("CARGO_MANIFEST_DIR");

/// Cargo packages whose shared libraries the tests load, and the library base names.
const RUST_PLUGINS: [(&str, &str); 5] = [
    ("shrink-morph-raster-cdylib", "shrink_morph_raster_plugin"),
    ("shrink-morph-greedy-cdylib", "shrink_morph_greedy_plugin"),
    ("shrink-morph-two-opt-cdylib", "shrink_morph_two_opt_plugin"),
    ("shrink-morph-stripes-cdylib", "shrink_morph_stripes_plugin"),
    (
        "shrink-morph-test-faulty",
        "shrink_morph_test_faulty_plugin",
    ),
];

fn lib_file_name(base: &str) -> String {
    format!(
        "{}{base}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    )
}

/// Builds the plugin `cdylib`s with the `plugin-test` profile (release code without LTO;
/// cargo only rebuilds what changed) into this test's target directory and returns the
/// directory holding them. From scratch the stripes library dominates (faer in that profile:
/// about 130 s of CPU, measured 2026-12); the others take a few seconds.
fn built_plugin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable path");
        // <target>/<profile>/deps/plugins-<hash>
        let target_dir = exe
            .ancestors()
            .nth(3)
            .expect("target directory above the test executable");
        let mut cmd = Command::new(env!("CARGO"));
        cmd.current_dir(REPO)
            .args([
                "build",
                "--quiet",
                "--profile",
                "plugin-test",
                "--target-dir",
            ])
            .arg(target_dir);
        for (package, _) in RUST_PLUGINS {
            cmd.args(["-p", package]);
        }
        let began = Instant::now();
        let status = cmd
            .status()
            .expect("run cargo build for the plugin libraries");
        assert!(status.success(), "building the plugin libraries failed");
        eprintln!(
            "built plugin libraries in {:.1} s",
            began.elapsed().as_secs_f64()
        );
        target_dir.join("plugin-test")
    })
}

/// A fresh empty directory for one test.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "shrink-morph-plugin-test-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Copies the built library `base` into `dir` (each copy is a distinct library for dlopen).
fn copy_rust_plugin(base: &str, dir: &Path) -> PathBuf {
    let from = built_plugin_dir().join(lib_file_name(base));
    let to = dir.join(lib_file_name(base));
    std::fs::copy(&from, &to).unwrap_or_else(|e| panic!("copy {}: {e}", from.display()));
    to
}

/// Compiles the C trajectory test plugin with extra `defines` into `dir/file_name`.
fn compile_c_plugin(dir: &Path, file_name: &str, defines: &[&str]) -> PathBuf {
    compile_c_source("c_lines.c", dir, file_name, defines)
}

/// Compiles `tests/plugin_fixtures/<source>` as a shared library `dir/file_name`.
fn compile_c_source(source: &str, dir: &Path, file_name: &str, defines: &[&str]) -> PathBuf {
    let out = dir.join(file_name);
    let status = Command::new("gcc")
        .args([
            "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
        ])
        .arg(format!("-I{REPO}/plugins/api"))
        .args(defines)
        .arg(format!("{REPO}/tests/plugin_fixtures/{source}"))
        .arg("-o")
        .arg(&out)
        .arg("-lm")
        .status()
        .expect("run gcc");
    assert!(status.success(), "gcc failed on the C test plugin");
    out
}

/// A w × h rectangle of n × n cells, two counter-clockwise triangles each.
fn rectangle(w: f64, h: f64, n: usize) -> (Vec<[f64; 2]>, Vec<[usize; 3]>) {
    let mut vertices = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            vertices.push([w * i as f64 / n as f64, h * j as f64 / n as f64]);
        }
    }
    let id = |i: usize, j: usize| j * (n + 1) + i;
    let mut faces = Vec::new();
    for j in 0..n {
        for i in 0..n {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (vertices, faces)
}

/// An annulus centred at (r_out, r_out), `rings` × `sectors` quads split in triangles.
fn annulus(
    r_in: f64,
    r_out: f64,
    rings: usize,
    sectors: usize,
) -> (Vec<[f64; 2]>, Vec<[usize; 3]>) {
    let mut vertices = Vec::new();
    for j in 0..=rings {
        let r = r_in + (r_out - r_in) * j as f64 / rings as f64;
        for i in 0..sectors {
            let a = std::f64::consts::TAU * i as f64 / sectors as f64;
            vertices.push([r_out + r * a.cos(), r_out + r * a.sin()]);
        }
    }
    let id = |i: usize, j: usize| j * sectors + i % sectors;
    let mut faces = Vec::new();
    for j in 0..rings {
        for i in 0..sectors {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (vertices, faces)
}

fn request<'a>(
    vertices: &'a [[f64; 2]],
    faces: &'a [[usize; 3]],
    field: &'a [f64],
    options: &'a str,
) -> TrajectoryRequest<'a> {
    TrajectoryRequest {
        plate_vertices: vertices,
        faces,
        field_angle_rad: field,
        spacing_mm: 0.4,
        layer_index: 1,
        layer_count: 10,
        layer_height_mm: 0.08,
        layer_z_mm: 0.08,
        options,
        seed: 1,
    }
}

/// Random segments 1–6 mm long in a 100 mm square.
fn random_segments(n: usize, mut seed: u64) -> Vec<Vec<[f64; 2]>> {
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let (x, y) = (100.0 * uniform(), 100.0 * uniform());
            let a = std::f64::consts::PI * uniform();
            let l = 1.0 + 5.0 * uniform();
            vec![
                [x, y],
                [x + 0.5 * l * a.cos(), y + 0.5 * l * a.sin()],
                [x + l * a.cos(), y + l * a.sin()],
            ]
        })
        .collect()
}

/// Travel of printing `curves` in `ordering` from `start`.
fn travel(curves: &[Vec<[f64; 2]>], start: [f64; 2], ordering: &Ordering) -> f64 {
    let mut at = start;
    let mut total = 0.0;
    for curve in apply_ordering(curves, ordering) {
        total += (curve[0][0] - at[0]).hypot(curve[0][1] - at[1]);
        at = *curve.last().unwrap();
    }
    total
}

fn is_permutation(ordering: &Ordering, n: usize) -> bool {
    let mut sorted = ordering.order.clone();
    sorted.sort_unstable();
    sorted == (0..n).collect::<Vec<_>>() && ordering.reversed.len() == n
}

#[test]
fn plugins_loaded_from_their_libraries_match_their_builtin_copies() {
    let dir = scratch_dir("same");
    let paths: Vec<PathBuf> = RUST_PLUGINS[..4]
        .iter()
        .map(|(_, base)| copy_rust_plugin(base, &dir))
        .collect();
    let builtin = PluginRegistry::builtins_only();

    let (vertices, faces) = annulus(12.0, 30.0, 6, 48);
    let field: Vec<f64> = vertices.iter().map(|p| 0.02 * p[0] - 0.01 * p[1]).collect();
    let from_file = trajectory_from_file(&paths[0]).unwrap();
    assert_eq!(
        from_file.info().origin,
        PluginOrigin::File(paths[0].clone())
    );
    for options in ["", "angle_deg=30 offset_mm=0.1"] {
        let req = request(&vertices, &faces, &field, options);
        let want = builtin
            .trajectory("raster")
            .unwrap()
            .generate(&req)
            .unwrap();
        assert!(want.len() > 100, "raster made {} curves", want.len());
        assert_eq!(from_file.generate(&req).unwrap(), want);
    }

    // The stripes library (solver, factorization, isoline extraction) gives the built-in's
    // curves exactly, with and without options.
    let stripes_file = trajectory_from_file(&paths[3]).unwrap();
    for options in ["", "max_edge_spacings=3 max_turn_deg=2"] {
        let req = request(&vertices, &faces, &field, options);
        let want = builtin
            .trajectory("stripes")
            .unwrap()
            .generate(&req)
            .unwrap();
        assert!(want.len() > 50, "stripes made {} curves", want.len());
        assert_eq!(
            stripes_file.generate(&req).unwrap(),
            want,
            "stripes from its library differs from the built-in (options `{options}`)"
        );
    }

    let curves = random_segments(400, 9);
    let start = [0.0, 0.0];
    for (name, path) in [("greedy", &paths[1]), ("2opt", &paths[2])] {
        // A kick count reached well before the time budget makes 2opt deterministic.
        let options = if name == "2opt" {
            "kicks=2000 time_budget_ms=60000"
        } else {
            ""
        };
        let want = builtin
            .ordering(name)
            .unwrap()
            .order(&curves, start, options, 3)
            .unwrap();
        let got = ordering_from_file(path)
            .unwrap()
            .order(&curves, start, options, 3)
            .unwrap();
        assert!(is_permutation(&got, curves.len()));
        assert_eq!(
            got, want,
            "{name} from its library differs from the built-in"
        );
    }

    // In a registry the files override the built-ins of the same names.
    let registry = PluginRegistry::from_dirs(std::slice::from_ref(&dir));
    assert!(registry.refusals().is_empty(), "{:?}", registry.refusals());
    assert_eq!(registry.overridden().len(), 4);
    let listing = registry.listing();
    for (name, kind, path) in [
        ("raster", "trajectory", &paths[0]),
        ("greedy", "ordering", &paths[1]),
        ("2opt", "ordering", &paths[2]),
        ("stripes", "trajectory", &paths[3]),
    ] {
        let row = listing
            .lines()
            .find(|l| l.starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("no row for {name} in\n{listing}"));
        assert!(
            row.contains(kind) && row.contains(&path.display().to_string()),
            "{row}"
        );
        assert!(row.contains(" 2 ") && row.contains("0.1.0"), "{row}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn misbehaving_plugins_are_refused_with_clear_errors_and_the_host_survives() {
    let dir = scratch_dir("faulty");
    let faulty = ordering_from_file(&copy_rust_plugin(RUST_PLUGINS[4].1, &dir)).unwrap();
    let curves = random_segments(20, 4);
    for (fault, expected) in [
        ("panic", "panicked: faulty-order was asked to panic"),
        ("duplicate", "invalid permutation: curve 0 appears twice"),
        (
            "out_of_range",
            "invalid permutation: position 0 holds curve 27 of 20",
        ),
        // The Rust glue already refuses a wrong length before the host sees it.
        (
            "short",
            "ordered 19 curves (reversal flags for 20) instead of 20",
        ),
        ("error", "failed: asked to fail"),
    ] {
        let err = faulty
            .order(&curves, [0.0, 0.0], &format!("fault={fault}"), 0)
            .unwrap_err();
        let message = err.to_string();
        assert_eq!(err.exit_code(), 1, "{message}");
        assert!(
            message.starts_with("ordering plugin `faulty-order`: "),
            "{message}"
        );
        assert!(message.contains(expected), "fault {fault}: {message}");
    }
    // The same library still works afterwards, and so do the others.
    let fine = faulty.order(&curves, [0.0, 0.0], "fault=none", 0).unwrap();
    assert_eq!(fine.order, (0..20).collect::<Vec<_>>());
    let registry = PluginRegistry::builtins_only();
    let ok = registry
        .ordering("2opt")
        .unwrap()
        .order(&curves, [0.0, 0.0], "", 0)
        .unwrap();
    assert!(is_permutation(&ok, 20));

    // A C trajectory plugin returning NaN, a point far outside the plate, or an error.
    let c_plugin = trajectory_from_file(&compile_c_plugin(&dir, "libc_faults.so", &[])).unwrap();
    let (vertices, faces) = rectangle(10.0, 4.0, 4);
    let field = vec![0.0; vertices.len()];
    for (fault, expected) in [
        ("nan", "non-finite coordinate (curve 0, point 0"),
        ("outside", "outside the plate (curve 0, point 0"),
        ("error", "failed: c-lines was asked to fail"),
    ] {
        let options = format!("fault={fault}");
        let err = c_plugin
            .generate(&request(&vertices, &faces, &field, &options))
            .unwrap_err();
        let message = err.to_string();
        assert_eq!(err.exit_code(), 1);
        assert!(
            message.starts_with("trajectory plugin `c-lines`: "),
            "{message}"
        );
        assert!(message.contains(expected), "fault {fault}: {message}");
    }
    assert!(c_plugin
        .generate(&request(&vertices, &faces, &field, ""))
        .is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn c_plugin_compiled_against_the_header_loads_and_runs() {
    let dir = scratch_dir("c");
    let path = compile_c_plugin(&dir, "libc_lines.so", &[]);
    let registry = PluginRegistry::from_dirs(std::slice::from_ref(&dir));
    assert!(registry.refusals().is_empty(), "{:?}", registry.refusals());
    let info = registry
        .plugins()
        .into_iter()
        .find(|p| p.name == "c-lines")
        .cloned()
        .expect("c-lines listed");
    assert_eq!(info.kind, PluginKind::Trajectory);
    assert_eq!(info.plugin_version, "1.0.0");
    assert_eq!(info.origin, PluginOrigin::File(path));
    let (vertices, faces) = rectangle(10.0, 4.0, 4);
    let field = vec![0.0; vertices.len()];
    let curves = registry
        .trajectory("c-lines")
        .unwrap()
        .generate(&request(&vertices, &faces, &field, ""))
        .unwrap();
    // floor(4 / 0.4) + 1 lines from y = 0, each across the full width.
    assert_eq!(curves.len(), 11);
    for (i, c) in curves.iter().enumerate() {
        let y = 0.4 * i as f64;
        assert_eq!(c, &vec![[0.0, y], [10.0, y]]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_version_1_plugin_still_loads_and_is_called_layer_by_layer() {
    let dir = scratch_dir("c-v1");
    compile_c_plugin(&dir, "libc_lines_v1.so", &["-DSM_TEST_ABI_V1"]);
    let registry = PluginRegistry::from_dirs(std::slice::from_ref(&dir));
    assert!(registry.refusals().is_empty(), "{:?}", registry.refusals());
    let plugin = registry.trajectory("c-lines").unwrap();
    assert_eq!(plugin.info().abi_version, 1);
    assert!(!plugin.traces_layers_together());
    let (vertices, faces) = rectangle(10.0, 4.0, 4);
    let field = vec![0.0; vertices.len()];
    let requests: Vec<TrajectoryRequest> = (1..=3)
        .map(|k| TrajectoryRequest {
            layer_index: k,
            ..request(&vertices, &faces, &field, "")
        })
        .collect();
    let layers = plugin.generate_layers(&requests).unwrap();
    let one = plugin.generate(&requests[0]).unwrap();
    assert_eq!(one.len(), 11);
    assert_eq!(layers, vec![one; 3]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stripes_traces_all_layers_in_one_call_alike_on_any_thread_count_and_from_its_library() {
    let dir = scratch_dir("layers");
    let (vertices, faces) = annulus(12.0, 30.0, 6, 48);
    let fields: Vec<Vec<f64>> = (0..4)
        .map(|k| {
            let turn = 0.1 * f64::from(k);
            vertices
                .iter()
                .map(|p| 0.02 * p[0] - 0.01 * p[1] + turn)
                .collect()
        })
        .collect();
    let requests: Vec<TrajectoryRequest> = fields
        .iter()
        .zip(1..)
        .map(|(field, k)| TrajectoryRequest {
            layer_index: k,
            ..request(&vertices, &faces, field, "")
        })
        .collect();
    let builtin = PluginRegistry::builtins_only();
    let stripes = builtin.trajectory("stripes").unwrap();
    assert!(stripes.traces_layers_together());
    let on_threads = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| stripes.generate_layers(&requests))
            .unwrap()
    };
    let layers = on_threads(1);
    assert_eq!(layers, on_threads(3));
    assert_eq!(layers.len(), 4);
    for (curves, field) in layers.iter().zip(&fields) {
        let quality = shrink_morph_stripes::layer_quality(
            &vertices,
            &faces,
            shrink_morph_stripes::AngleField::PerVertex(field),
            curves,
            0.4,
        )
        .unwrap();
        assert!(quality.meets_targets(), "{}", quality.summary());
    }
    let file = trajectory_from_file(&copy_rust_plugin(RUST_PLUGINS[3].1, &dir)).unwrap();
    assert!(file.traces_layers_together());
    assert_eq!(file.generate_layers(&requests).unwrap(), layers);

    // Layers of different plates are not given together.
    let (other_vertices, other_faces) = rectangle(10.0, 4.0, 4);
    let other_field = vec![0.0; other_vertices.len()];
    let mixed = [
        requests[0],
        request(&other_vertices, &other_faces, &other_field, ""),
    ];
    let err = stripes.generate_layers(&mixed).unwrap_err();
    assert!(err.to_string().contains("share one plate"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn broken_plugin_files_are_refused_at_discovery() {
    let dir = scratch_dir("broken");
    compile_c_plugin(
        &dir,
        "liba_wrong_abi.so",
        &["-DSM_TEST_WRONG_ABI", "-DSM_TEST_NAME=\"w\""],
    );
    compile_c_plugin(
        &dir,
        "libb_kind.so",
        &["-DSM_TEST_UNKNOWN_KIND", "-DSM_TEST_NAME=\"k\""],
    );
    compile_c_plugin(&dir, "libc_no_entry.so", &["-DSM_TEST_NO_ENTRY"]);
    compile_c_plugin(&dir, "libd_lines.so", &[]);
    compile_c_plugin(&dir, "libe_lines_again.so", &[]);
    std::fs::write(dir.join("libf_text.so"), "not a library\n").unwrap();
    std::fs::write(dir.join("README.txt"), "ignored: not a library name\n").unwrap();

    let registry = PluginRegistry::from_dirs(std::slice::from_ref(&dir));
    let reason = |file: &str| {
        registry
            .refusals()
            .iter()
            .find(|r| r.path == dir.join(file))
            .map(|r| r.reason.to_string())
            .unwrap_or_else(|| panic!("{file} not refused: {:?}", registry.refusals()))
    };
    assert!(reason("liba_wrong_abi.so").contains("plugin ABI version 99"));
    assert!(reason("libb_kind.so").contains("unknown plugin kind 7"));
    assert!(reason("libc_no_entry.so").contains("no `shrink_morph_plugin_descriptor` symbol"));
    assert!(reason("libe_lines_again.so").contains("duplicate plugin name `c-lines`"));
    assert!(reason("libf_text.so").contains("not a loadable shared library"));
    assert_eq!(registry.refusals().len(), 5);

    // The first file of a name is loaded and listed; refusals block use with exit code 2.
    assert!(registry
        .plugins()
        .iter()
        .any(|p| p.name == "c-lines" && p.origin == PluginOrigin::File(dir.join("libd_lines.so"))));
    let err = registry.trajectory("c-lines").unwrap_err();
    assert_eq!(err.exit_code(), 2);
    assert!(err.to_string().contains("libb_kind.so"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_names_and_wrong_kinds_are_usage_errors() {
    let registry = PluginRegistry::builtins_only();
    let err = registry.trajectory("spiral").unwrap_err();
    assert_eq!(err.exit_code(), 2);
    assert!(err
        .to_string()
        .contains("unknown trajectory plugin `spiral`; available: raster"));
    let err = registry.ordering("raster").unwrap_err();
    assert_eq!(err.exit_code(), 2);
    assert!(err
        .to_string()
        .contains("is a trajectory plugin, not an ordering plugin"));
    let err = registry.ordering("nearest").unwrap_err();
    assert!(err.to_string().contains("available: 2opt, greedy"), "{err}");
    // A bad option is the plugin's error, reported as a failure naming the plugin.
    let err = registry
        .ordering("2opt")
        .unwrap()
        .order(&random_segments(3, 1), [0.0, 0.0], "budget=3", 0)
        .unwrap_err();
    assert!(err.to_string().contains("unknown option `budget`"), "{err}");
}

#[test]
fn discovery_follows_the_search_order_and_the_command_checks_directories() {
    let explicit = scratch_dir("explicit");
    let from_env = scratch_dir("env");
    let first = compile_c_plugin(&explicit, "libc_lines.so", &[]);
    compile_c_plugin(&from_env, "libc_lines.so", &[]);
    compile_c_plugin(&from_env, "libother.so", &["-DSM_TEST_NAME=\"env-lines\""]);
    let missing_dir = explicit.join("not-there");
    let registry = PluginRegistry::discover(
        std::slice::from_ref(&explicit),
        &[missing_dir, from_env.clone()],
    )
    .unwrap();
    assert_eq!(
        registry.search_dirs()[..2],
        [explicit.clone(), from_env.clone()]
    );
    let origin_of = |name: &str| {
        registry
            .plugins()
            .into_iter()
            .find(|p| p.name == name)
            .map(|p| p.origin.clone())
    };
    assert_eq!(
        origin_of("c-lines"),
        Some(PluginOrigin::File(first.clone()))
    );
    assert_eq!(
        origin_of("env-lines"),
        Some(PluginOrigin::File(from_env.join("libother.so")))
    );
    assert_eq!(origin_of("2opt"), Some(PluginOrigin::BuiltIn));
    assert_eq!(
        registry.refusals().len(),
        1,
        "the env copy of c-lines is a duplicate"
    );

    let err = PluginRegistry::discover(&[explicit.join("does-not-exist")], &[]).unwrap_err();
    assert_eq!(err.exit_code(), 2);
    assert!(err.to_string().contains("does-not-exist"));

    // The command: `--plugin-dir` first, then `SHRINK_MORPH_PLUGIN_PATH`.
    let plugins = |args: &[&Path]| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_shrink-morph"));
        cmd.arg("plugins")
            .env("SHRINK_MORPH_PLUGIN_PATH", &from_env);
        for dir in args {
            cmd.arg("--plugin-dir").arg(dir);
        }
        let out = cmd.output().unwrap();
        let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
        (out.status.code(), text(&out.stdout), text(&out.stderr))
    };
    let (code, listing, warnings) = plugins(&[&explicit]);
    assert_eq!(code, Some(0), "{warnings}");
    let line_of = |name: &str| listing.lines().find(|l| l.starts_with(name)).unwrap_or("");
    assert!(
        line_of("c-lines ").contains(&format!("{}", first.display())),
        "{listing}"
    );
    let env_copy = from_env.join("libother.so");
    assert!(
        line_of("env-lines ").contains(&format!("{}", env_copy.display())),
        "{listing}"
    );
    assert!(warnings.contains("refused"), "{warnings}");
    let (code, _, err) = plugins(&[&explicit.join("does-not-exist")]);
    assert_eq!(code, Some(2));
    assert!(err.contains("does-not-exist"), "{err}");
    let _ = std::fs::remove_dir_all(&explicit);
    let _ = std::fs::remove_dir_all(&from_env);
}

#[test]
fn two_opt_beats_greedy_and_never_returns_a_longer_tour() {
    let registry = PluginRegistry::builtins_only();
    let greedy = registry.ordering("greedy").unwrap();
    let two_opt = registry.ordering("2opt").unwrap();

    // Parallel lines of an annulus: greedy has to jump across the hole.
    let (vertices, faces) = annulus(15.0, 40.0, 8, 64);
    let field = vec![0.3; vertices.len()];
    let lines = registry
        .trajectory("raster")
        .unwrap()
        .generate(&request(&vertices, &faces, &field, ""))
        .unwrap();
    assert!(lines.len() > 250, "{} lines", lines.len());
    let mut instances = vec![("annulus lines", lines)];
    for seed in 0..3 {
        instances.push(("random segments", random_segments(1500, seed)));
    }
    for (what, curves) in &instances {
        let start = [0.0, 0.0];
        let g = greedy.order(curves, start, "", 0).unwrap();
        let began = Instant::now();
        let t = two_opt.order(curves, start, "", 0).unwrap();
        let seconds = began.elapsed().as_secs_f64();
        assert!(is_permutation(&t, curves.len()));
        let (tg, tt) = (travel(curves, start, &g), travel(curves, start, &t));
        eprintln!(
            "{what}: {} curves, greedy {tg:.0} mm, 2opt {tt:.0} mm in {seconds:.3} s",
            curves.len()
        );
        // Greedy is already close on parallel lines; random segments leave more to gain.
        let factor = if *what == "annulus lines" { 0.99 } else { 0.9 };
        assert!(tt < factor * tg, "{what}: 2opt {tt} vs greedy {tg}");
    }

    // Never longer than greedy, down to tiny instances and with almost no time.
    for n in 0..12 {
        for seed in 0..5 {
            let curves = random_segments(n, 100 + seed);
            let start = [50.0, 50.0];
            let g = greedy.order(&curves, start, "", seed).unwrap();
            for options in ["", "time_budget_ms=0"] {
                let t = two_opt.order(&curves, start, options, seed).unwrap();
                assert!(is_permutation(&t, n));
                assert!(travel(&curves, start, &t) <= travel(&curves, start, &g) + 1e-9);
            }
        }
    }
}
