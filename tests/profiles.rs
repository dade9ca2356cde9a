//! Profiles: every shipped file loads, and every kind of broken profile is refused with one
//! line naming the file, the line and the key.

mod common;
use common::temp_dir;

use shrink_morph::profiles::{load_material, load_printer, shipped_profiles};
use shrink_morph::Error;
use std::path::PathBuf;

/// Writes `text` to a file and loads it as a printer, returning the error message.
fn printer_error(tag: &str, text: &str) -> (String, i32) {
    let path = temp_dir(tag).join("broken.toml");
    std::fs::write(&path, text).unwrap();
    let err = load_printer(path.to_str().unwrap()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("broken.toml"),
        "message must name the file: {msg}"
    );
    assert!(!msg.contains('\n'), "message must be one line: {msg}");
    (msg, err.exit_code())
}

fn shipped_cr10() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/profiles/printers/cr10s-pro.toml"
    ))
    .unwrap()
}

#[test]
fn every_file_in_profiles_is_shipped_and_loads() {
    for (kind, load) in [
        (
            "printers",
            (|n: &str| load_printer(n).map(|_| ())) as fn(&str) -> Result<(), Error>,
        ),
        ("materials", |n: &str| load_material(n).map(|_| ())),
    ] {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("profiles")
            .join(kind);
        let shipped: Vec<&str> = shipped_profiles(kind).iter().map(|(n, _)| *n).collect();
        let mut on_disk = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().and_then(|e| e.to_str()) != Some("toml") {
                continue;
            }
            on_disk += 1;
            let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
            assert!(
                shipped.contains(&stem.as_str()),
                "{} is not embedded in the binary",
                path.display()
            );
            // By name (embedded copy) and by path (file on disk) alike.
            load(&stem).unwrap();
            load(path.to_str().unwrap()).unwrap();
        }
        assert_eq!(
            on_disk,
            shipped.len(),
            "an embedded {kind} profile has no file in profiles/"
        );
    }
}

#[test]
fn embedded_copies_match_the_files() {
    for kind in ["printers", "materials"] {
        for (name, text) in shipped_profiles(kind) {
            let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join(format!("profiles/{kind}/{name}.toml"));
            assert_eq!(std::fs::read_to_string(path).unwrap(), text);
        }
    }
}

#[test]
fn syntax_error_names_the_line() {
    let text = shipped_cr10().replacen("size_x_mm = 300.0", "size_x_mm = = 300.0", 1);
    let line = text.lines().position(|l| l.contains("= = 300")).unwrap() + 1;
    let (msg, code) = printer_error("syntax", &text);
    assert_eq!(code, 2);
    assert!(msg.contains(&format!("line {line}")), "{msg}");
}

#[test]
fn wrong_type_names_line_and_key() {
    let text = shipped_cr10().replacen(
        "nozzle_diameter_mm = 0.4",
        "nozzle_diameter_mm = \"wide\"",
        1,
    );
    let line = text.lines().position(|l| l.contains("\"wide\"")).unwrap() + 1;
    let (msg, code) = printer_error("type", &text);
    assert_eq!(code, 2);
    assert!(msg.contains(&format!("line {line}")), "{msg}");
    assert!(msg.contains("invalid type"), "{msg}");
}

#[test]
fn unknown_key_is_rejected_by_name() {
    let text = shipped_cr10().replacen("[speeds]", "[speeds]\nprint_speed = 40.0", 1);
    let (msg, code) = printer_error("unknown", &text);
    assert_eq!(code, 2);
    assert!(msg.contains("unknown field `print_speed`"), "{msg}");
    assert!(msg.contains("line "), "{msg}");
}

#[test]
fn missing_key_is_named() {
    let text = shipped_cr10().replacen("travel_mm_s = 150.0\n", "", 1);
    let (msg, code) = printer_error("missing", &text);
    assert_eq!(code, 2);
    assert!(msg.contains("missing field `travel_mm_s`"), "{msg}");
}

#[test]
fn out_of_range_value_names_the_key() {
    let text = shipped_cr10().replacen("travel_mm_s = 150.0", "travel_mm_s = -5.0", 1);
    let (msg, code) = printer_error("range", &text);
    assert_eq!(code, 2);
    assert!(msg.contains("speeds.travel_mm_s"), "{msg}");
}

#[test]
fn material_with_lambda1_above_lambda2_is_refused() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/profiles/materials/generic-pla.toml"
    ))
    .unwrap()
    .replacen("lambda1 = 0.58", "lambda1 = 1.0", 1)
    .replacen("lambda2 = 1.08", "lambda2 = 0.9", 1);
    let path = temp_dir("lambda").join("mat.toml");
    std::fs::write(&path, text).unwrap();
    let msg = load_material(path.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("mat.toml") && msg.contains("shrinkage.lambda1"),
        "{msg}"
    );
}

#[test]
fn unknown_name_and_missing_file_are_usage_and_input_errors() {
    let err = load_printer("cr11").unwrap_err();
    assert_eq!(err.exit_code(), 2);
    assert!(
        err.to_string().contains("cr10s-pro"),
        "lists shipped names: {err}"
    );
    let err = load_material("/nonexistent/dir/pla.toml").unwrap_err();
    assert_eq!(err.exit_code(), 2);
    assert!(
        err.to_string().contains("/nonexistent/dir/pla.toml"),
        "{err}"
    );
}
