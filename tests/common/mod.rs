//! Helpers shared by the integration tests: running the built binary and scratch folders.
// Each test file uses only some of them.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

/// Runs `shrink-morph ARGS`: exit code, stdout, stderr.
pub fn shrink_morph(args: &[&str]) -> (i32, String, String) {
    shrink_morph_with_env(args, &[])
}

/// [`shrink_morph`] with extra environment variables.
pub fn shrink_morph_with_env(args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_shrink-morph"));
    cmd.args(args);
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
