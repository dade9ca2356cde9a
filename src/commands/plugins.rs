//! The `shrink-morph plugins` command (CONTRACT.md "Commands"): lists every plugin found with
//! its name, kind, ABI and plugin versions and origin, and warns about refused files.

use std::path::PathBuf;

use super::args::plugin_search_path;
use shrink_morph::plugin_host::PluginRegistry;
use shrink_morph::Result;

/// Discovers the plugins (`--plugin-dir` directories first, then `SHRINK_MORPH_PLUGIN_PATH`,
/// then `plugins/` next to the executable), prints the listing on stdout and one
/// `warning:` line per refused file on stderr. Fails only for a missing `--plugin-dir`.
pub fn run(plugin_dirs: &[PathBuf]) -> Result<()> {
    let registry = PluginRegistry::discover(plugin_dirs, &plugin_search_path())?;
    print!("{}", registry.listing());
    for refusal in registry.refusals() {
        eprintln!(
            "warning: {}: refused: {}",
            refusal.path.display(),
            refusal.reason
        );
    }
    Ok(())
}
