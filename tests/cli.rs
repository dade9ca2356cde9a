//! The command line as users and slicers see it: help, exit codes and one-line errors.

use std::process::Command;

fn shrink_morph(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_shrink-morph"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn help_lists_every_contract_command_and_option() {
    let (code, out, _) = shrink_morph(&["--help"]);
    assert_eq!(code, 0);
    for cmd in [
        "design",
        "simulate",
        "toolpaths",
        "post-process",
        "calibrate",
        "plugins",
    ] {
        assert!(out.contains(cmd), "--help lacks {cmd}");
    }
    let (_, design, _) = shrink_morph(&["design", "--help"]);
    for opt in [
        "--out-dir",
        "--printer",
        "--material",
        "--width",
        "--smoothing",
        "--min-faces",
        "--layers",
        "--trajectory",
        "--ordering",
        "--plugin-dir",
        "--copies",
        "--threads",
        "--quiet",
    ] {
        assert!(design.contains(opt), "design --help lacks {opt}");
    }
    let (_, simulate, _) = shrink_morph(&["simulate", "--help"]);
    for opt in ["--material", "--init", "-o"] {
        assert!(simulate.contains(opt), "simulate --help lacks {opt}");
    }
    let (_, toolpaths, _) = shrink_morph(&["toolpaths", "--help"]);
    for opt in [
        "--printer",
        "--material",
        "--trajectory",
        "--ordering",
        "--plugin-dir",
        "--copies",
        "--paths",
        "-o",
    ] {
        assert!(toolpaths.contains(opt), "toolpaths --help lacks {opt}");
    }
    let (_, pp, _) = shrink_morph(&["post-process", "--help"]);
    assert!(pp.contains("--target") && pp.contains("GCODE_FILE"));
    let (code, cal, _) = shrink_morph(&["calibrate", "--help"]);
    assert_eq!(code, 0);
    assert!(cal.contains("print") && cal.contains("fit"));
}

#[test]
fn bad_invocation_is_exit_code_2_with_error_line() {
    let (code, _, err) = shrink_morph(&["design"]);
    assert_eq!(code, 2);
    assert!(err.starts_with("error:"), "{err}");
    let (code, _, err) = shrink_morph(&["design", "x.obj", "--copies", "0"]);
    assert_eq!(code, 2);
    assert!(err.starts_with("error:"), "{err}");
    let (code, _, err) = shrink_morph(&["frobnicate"]);
    assert_eq!(code, 2);
    assert!(err.starts_with("error:"), "{err}");
}
