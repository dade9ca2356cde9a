// Where the paper's meshes are (saddle, beetle, face, top, hat, hemisphere, …): one setting
// for every test and example. The integration tests reach this file as `tests/common`'s
// module, the unit tests and the examples through `include!`, so it names nothing outside
// `std` and has no inner attributes.

/// The folder of the paper's meshes: `$SHRINK_MORPH_PAPER_MESHES` when set (used as given,
/// so a wrong value fails loudly), else `<crate root>/../shared/meshes` when that folder
/// exists, else `None`.
pub fn paper_meshes_dir() -> Option<std::path::PathBuf> {
    if let Some(dir) = std::env::var_os("SHRINK_MORPH_PAPER_MESHES") {
        return Some(dir.into());
    }
    let beside = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    beside.is_dir().then_some(beside)
}

/// [`paper_meshes_dir`] for a test that needs the meshes: when they are absent it prints
/// the skip note and gives `None`, and the test returns — unless
/// `SHRINK_MORPH_REQUIRE_PAPER_MESHES` is set (CI), where their absence fails the test.
pub fn paper_meshes_or_skip() -> Option<std::path::PathBuf> {
    let dir = paper_meshes_dir();
    if dir.is_none() {
        assert!(
            std::env::var_os("SHRINK_MORPH_REQUIRE_PAPER_MESHES").is_none(),
            "paper meshes not found (set SHRINK_MORPH_PAPER_MESHES), and SHRINK_MORPH_REQUIRE_PAPER_MESHES is set"
        );
        eprintln!("skipped: paper meshes not found (set SHRINK_MORPH_PAPER_MESHES)");
    }
    dir
}
