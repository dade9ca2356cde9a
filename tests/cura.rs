//! Runs the Python tests of the Cura post-processing script `plugins/cura/ShrinkMorph.py`
//! (`tests/cura/`), with `SHRINK_MORPH_EXE` naming this build's binary so that the test of the
//! script against the real `shrink-morph post-process` runs too.

use std::io::ErrorKind;
use std::process::Command;

#[test]
fn cura_script_python_tests_pass() {
    let output = Command::new("python3")
        .args(["-m", "unittest", "discover", "-s", "tests/cura", "-v"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("SHRINK_MORPH_EXE", env!("CARGO_BIN_EXE_shrink-morph"))
        // No __pycache__ folders in the source tree.
        .env("PYTHONDONTWRITEBYTECODE", "1")
        // Designs go to a throw-away cache, not the user's.
        .env(
            "SHRINK_MORPH_CACHE_DIR",
            std::env::temp_dir().join(format!("sm-cura-cache-{}", std::process::id())),
        )
        .output();
    let output = match output {
        Ok(output) => output,
        Err(error) if error.kind() == ErrorKind::NotFound => {
            panic!("python3 is not on PATH: the Cura script's tests need Python 3.8 or later")
        }
        Err(error) => panic!("cannot run python3: {error}"),
    };
    // unittest reports on stderr; shown with `cargo test -- --nocapture` or on failure.
    let report = String::from_utf8_lossy(&output.stderr);
    eprintln!("{report}");
    assert!(
        output.status.success(),
        "the Cura script's Python tests failed:\n{report}"
    );
    // Python before 3.12 exits 0 when discovery finds nothing.
    assert!(
        report.contains("\nRan ") && !report.contains("\nRan 0 tests"),
        "no Python test ran:\n{report}"
    );
}
