//! Helpers shared by the integration tests: running the built binary, scratch folders and
//! where the paper's meshes are ([`paper_meshes`]).
// Each test file uses only some of them.
#![allow(dead_code)]

pub mod paper_meshes;
pub mod rough;

use std::path::PathBuf;
use std::process::Command;

/// Runs `shrink-morph ARGS`: exit code, stdout, stderr.
pub fn shrink_morph(args: &[&str]) -> (i32, String, String) {
    shrink_morph_with_env(args, &[])
}

/// [`shrink_morph`] with extra environment variables. The failure log is off unless `env`
/// sets `SHRINK_MORPH_LOG`: the tests' refusals must not fill the user's log.
pub fn shrink_morph_with_env(args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_shrink-morph"));
    cmd.args(args).env("SHRINK_MORPH_LOG", "");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A fresh, empty scratch folder `sm-<tag>-<pid>` in the system's temporary folder.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sm-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Designs `target` (40 mm wide, 100+ faces) in a scratch folder named `name`, with `extra`
/// options; returns the output folder.
pub fn design_40mm(
    name: &str,
    target_mesh: &shrink_morph::mesh::TriMesh,
    out_name: &str,
    extra: &[&str],
) -> std::path::PathBuf {
    let dir = temp_dir(name);
    let target = dir.join("cap.obj");
    shrink_morph::mesh::write_obj(&target, target_mesh).unwrap();
    let out = dir.join(out_name);
    design_file_40mm(&target, &out, extra);
    out
}

/// Designs the target file `target` (40 mm wide, 100+ faces) into `out`, with `extra`
/// options; the design must succeed.
pub fn design_file_40mm(target: &std::path::Path, out: &std::path::Path, extra: &[&str]) {
    let mut args = vec![
        "design",
        target.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
        "--width",
        "40",
        "--min-faces",
        "100",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let (code, _, err) = shrink_morph(&args);
    assert_eq!(code, 0, "{}: {err}", target.display());
}

/// A small spherical cap (40 mm wide) written as `cap.obj` into `dir`: a target the design
/// handles in seconds.
pub fn small_target(dir: &std::path::Path) -> PathBuf {
    let target = dir.join("cap.obj");
    shrink_morph::mesh::write_obj(
        &target,
        &shrink_morph::mesh::shapes::spherical_cap_with_width(40.0, 6.0, 5).unwrap(),
    )
    .unwrap();
    target
}

/// The temporary files (`*.tmp`) an atomic rewrite would leave in `dir` if it failed badly.
pub fn temporary_files(dir: &std::path::Path) -> Vec<std::ffi::OsString> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .filter(|n| n.to_string_lossy().ends_with(".tmp"))
        .collect()
}
