//! Host side of the plugin system (METHOD.md §6 trajectories and §7 ordering): finds plugin
//! libraries, refuses broken ones, and calls trajectory and ordering plugins through the C ABI
//! of `shrink-morph-plugin-api`, validating every result.
//!
//! Search order: every `--plugin-dir` (in the order given), the directories of
//! `SHRINK_MORPH_PLUGIN_PATH`, then `plugins/` next to the executable. The built-in plugins
//! (`stripes`, `raster`, `greedy`, `2opt`) are the same crates linked into the binary; a file declaring
//! the same name overrides its built-in. A file is refused when it is not a loadable library,
//! lacks the entry symbol, has an unsupported ABI version or an unknown kind, a malformed
//! descriptor, or a name an earlier file already declared. Refusals are warnings in the `plugins` listing
//! and make [`PluginRegistry::trajectory`] / [`PluginRegistry::ordering`] fail with a usage
//! error (exit 2), so a broken plugin installation is never silently ignored.
//!
//! Loaded libraries stay loaded until the process exits: a plugin may have registered
//! thread-local destructors or a panic hook, which must not outlive its code.

mod call;
mod errors;
mod load;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use shrink_morph_plugin_api::PluginDescriptor;

pub use call::{apply_ordering, OrderingPlugin, TrajectoryPlugin, TrajectoryRequest};
pub use errors::{InvalidOutput, RefusalReason};
pub use shrink_morph_plugin_api::{Ordering, ABI_VERSION, OLDEST_ABI_VERSION};

use crate::{Error, Result};

/// What a plugin does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PluginKind {
    /// Turns a layer's direction field into curves.
    Trajectory,
    /// Chooses the order and direction of a layer's curves.
    Ordering,
}

impl std::fmt::Display for PluginKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PluginKind::Trajectory => "trajectory",
            PluginKind::Ordering => "ordering",
        })
    }
}

/// Where a plugin came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PluginOrigin {
    /// Linked into the shrink-morph binary.
    BuiltIn,
    /// Loaded from this library file.
    File(PathBuf),
}

impl std::fmt::Display for PluginOrigin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PluginOrigin::BuiltIn => f.write_str("built-in"),
            PluginOrigin::File(path) => write!(f, "{}", path.display()),
        }
    }
}

/// What a plugin's descriptor says about it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PluginInfo {
    /// The name users select it by.
    pub name: String,
    /// Trajectory or ordering.
    pub kind: PluginKind,
    /// ABI version of its descriptor ([`OLDEST_ABI_VERSION`] to [`ABI_VERSION`]).
    pub abi_version: u32,
    /// The plugin's own version string.
    pub plugin_version: String,
    /// Its one-line description (may be empty).
    pub description: String,
    /// Built in or the file it was loaded from.
    pub origin: PluginOrigin,
}

/// A plugin file that was not loaded, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// The library file.
    pub path: PathBuf,
    /// Why it was refused.
    pub reason: RefusalReason,
}

/// A usable plugin: its description and its descriptor, valid for the whole process.
#[derive(Debug, Clone)]
struct Plugin {
    info: PluginInfo,
    descriptor: &'static PluginDescriptor,
}

/// Every plugin found: the built-ins and the files of the search path.
#[derive(Debug, Clone)]
pub struct PluginRegistry {
    /// Active plugins, one per name.
    plugins: Vec<Plugin>,
    /// Built-ins replaced by a file of the same name.
    overridden: Vec<PluginInfo>,
    refusals: Vec<Refusal>,
    search_dirs: Vec<PathBuf>,
}

impl PluginRegistry {
    /// Discovers plugins in `plugin_dirs` (which must exist), then in `search_path` (each
    /// skipped when missing); the built-in plugins come first. The command line passes
    /// `SHRINK_MORPH_PLUGIN_PATH` and `plugins/` beside the executable as `search_path`.
    pub fn discover(plugin_dirs: &[PathBuf], search_path: &[PathBuf]) -> Result<Self> {
        for dir in plugin_dirs {
            if !dir.is_dir() {
                return Err(Error::input(
                    dir,
                    "plugin directory (--plugin-dir) does not exist or is not a directory",
                ));
            }
        }
        let dirs: Vec<PathBuf> = plugin_dirs
            .iter()
            .chain(search_path.iter().filter(|d| d.is_dir()))
            .cloned()
            .collect();
        Ok(Self::from_dirs(&dirs))
    }

    /// The built-in plugins and the libraries in exactly `dirs`, in that order (no
    /// environment variable, no executable directory; missing directories are skipped).
    pub fn from_dirs(dirs: &[PathBuf]) -> Self {
        let mut registry = Self::builtins_only();
        let mut seen_files: Vec<PathBuf> = Vec::new();
        for dir in dirs {
            registry.search_dirs.push(dir.clone());
            for path in load::library_files(dir) {
                // The same file reached through two search entries is one plugin.
                let canonical = path.canonicalize().unwrap_or_else(|_| path.clone());
                if seen_files.contains(&canonical) {
                    continue;
                }
                seen_files.push(canonical);
                match load::load_library(&path) {
                    Ok(plugin) => registry.add_file_plugin(plugin),
                    Err(reason) => registry.refusals.push(Refusal { path, reason }),
                }
            }
        }
        registry
    }

    /// Only the built-in plugins.
    pub fn builtins_only() -> Self {
        let plugins = builtin_descriptors()
            .into_iter()
            .map(|descriptor| {
                // SAFETY: the built-in descriptors are static data of linked crates.
                let info = unsafe { load::read_descriptor(descriptor, PluginOrigin::BuiltIn) }
                    .expect("built-in plugin descriptors are well formed");
                Plugin { info, descriptor }
            })
            .collect();
        PluginRegistry {
            plugins,
            overridden: Vec::new(),
            refusals: Vec::new(),
            search_dirs: Vec::new(),
        }
    }

    fn add_file_plugin(&mut self, plugin: Plugin) {
        let name = plugin.info.name.clone();
        match self.plugins.iter().position(|p| p.info.name == name) {
            Some(k) => match &self.plugins[k].info.origin {
                PluginOrigin::BuiltIn => {
                    self.overridden.push(self.plugins[k].info.clone());
                    self.plugins[k] = plugin;
                }
                PluginOrigin::File(first) => {
                    let reason = RefusalReason::Duplicate {
                        name: name.to_string(),
                        first: first.clone(),
                    };
                    let path = match plugin.info.origin {
                        PluginOrigin::File(path) => path,
                        PluginOrigin::BuiltIn => PathBuf::new(),
                    };
                    self.refusals.push(Refusal { path, reason });
                }
            },
            None => self.plugins.push(plugin),
        }
    }

    /// The active plugins (one per name), trajectories first, then by name.
    pub fn plugins(&self) -> Vec<&PluginInfo> {
        let mut list: Vec<&PluginInfo> = self.plugins.iter().map(|p| &p.info).collect();
        list.sort_by(|a, b| (a.kind, &a.name).cmp(&(b.kind, &b.name)));
        list
    }

    /// Built-in plugins that a file of the same name replaced.
    pub fn overridden(&self) -> &[PluginInfo] {
        &self.overridden
    }

    /// Plugin files that were refused.
    pub fn refusals(&self) -> &[Refusal] {
        &self.refusals
    }

    /// The directories searched, in order.
    pub fn search_dirs(&self) -> &[PathBuf] {
        &self.search_dirs
    }

    /// Fails with a usage error (exit 2) naming every refused file, if any.
    pub fn check_refusals(&self) -> Result<()> {
        if self.refusals.is_empty() {
            return Ok(());
        }
        let list: Vec<String> = self
            .refusals
            .iter()
            .map(|r| format!("{}: {}", r.path.display(), r.reason))
            .collect();
        Err(Error::usage(format!(
            "refused plugin file{}: {} (fix or remove it; `shrink-morph plugins` lists what was found)",
            if list.len() > 1 { "s" } else { "" },
            list.join("; ")
        )))
    }

    fn find(&self, name: &str, kind: PluginKind) -> Result<&Plugin> {
        self.check_refusals()?;
        match self.plugins.iter().find(|p| p.info.name == name) {
            Some(p) if p.info.kind == kind => Ok(p),
            Some(p) => Err(Error::usage(format!(
                "plugin `{name}` is a{} {} plugin, not a{} {kind} plugin",
                article(p.info.kind),
                p.info.kind,
                article(kind)
            ))),
            None => {
                let available: Vec<&str> = self
                    .plugins()
                    .into_iter()
                    .filter(|p| p.kind == kind)
                    .map(|p| p.name.as_str())
                    .collect();
                Err(Error::usage(format!(
                    "unknown {kind} plugin `{name}`; available: {}",
                    available.join(", ")
                )))
            }
        }
    }

    /// The trajectory plugin called `name` (usage error, exit 2, if there is none).
    pub fn trajectory(&self, name: &str) -> Result<TrajectoryPlugin> {
        let p = self.find(name, PluginKind::Trajectory)?;
        Ok(TrajectoryPlugin::new(p.info.clone(), p.descriptor))
    }

    /// The ordering plugin called `name` (usage error, exit 2, if there is none).
    pub fn ordering(&self, name: &str) -> Result<OrderingPlugin> {
        let p = self.find(name, PluginKind::Ordering)?;
        Ok(OrderingPlugin::new(p.info.clone(), p.descriptor))
    }

    /// The text of `shrink-morph plugins`: one row per plugin (name, kind, ABI version,
    /// plugin version, origin), then overridden built-ins and the search path. Refusals are
    /// not included; see [`PluginRegistry::refusals`].
    pub fn listing(&self) -> String {
        let rows: Vec<[String; 5]> = self
            .plugins()
            .into_iter()
            .map(|p| {
                [
                    p.name.clone(),
                    p.kind.to_string(),
                    p.abi_version.to_string(),
                    p.plugin_version.clone(),
                    p.origin.to_string(),
                ]
            })
            .collect();
        let header = ["NAME", "KIND", "ABI", "VERSION", "ORIGIN"].map(String::from);
        let mut widths = [0usize; 4];
        for row in std::iter::once(&header).chain(&rows) {
            for (w, cell) in widths.iter_mut().zip(row.iter()) {
                *w = (*w).max(cell.len());
            }
        }
        let mut out = String::new();
        for row in std::iter::once(&header).chain(&rows) {
            for (w, cell) in widths.iter().zip(row.iter()) {
                let _ = write!(out, "{cell:<w$}  ");
            }
            let _ = writeln!(out, "{}", row[4]);
        }
        for info in &self.overridden {
            let _ = writeln!(
                out,
                "(built-in {} {} {} is overridden)",
                info.kind, info.name, info.plugin_version
            );
        }
        let dirs: Vec<String> = self
            .search_dirs
            .iter()
            .map(|d| d.display().to_string())
            .collect();
        let _ = writeln!(
            out,
            "searched: {}",
            if dirs.is_empty() {
                "(no plugin directories)".to_string()
            } else {
                dirs.join(", ")
            }
        );
        out
    }
}

/// "n" before a vowel sound, for messages.
fn article(kind: PluginKind) -> &'static str {
    match kind {
        PluginKind::Ordering => "n",
        PluginKind::Trajectory => "",
    }
}

/// Descriptors of the plugins linked into the binary.
fn builtin_descriptors() -> Vec<&'static PluginDescriptor> {
    vec![
        shrink_morph_stripes::plugin::descriptor(),
        shrink_morph_raster::descriptor(),
        shrink_morph_greedy::descriptor(),
        shrink_morph_two_opt::descriptor(),
    ]
}

/// The trajectory plugin in the library at `path` (usage error if it is refused or is not a
/// trajectory plugin); for tests and diagnostics.
pub fn trajectory_from_file(path: &Path) -> Result<TrajectoryPlugin> {
    let plugin = load::load_library(path)
        .map_err(|reason| Error::usage(format!("{}: {reason}", path.display())))?;
    let mut registry = PluginRegistry::builtins_only();
    registry.plugins.retain(|p| p.info.name != plugin.info.name);
    registry.plugins.push(plugin.clone());
    registry.trajectory(&plugin.info.name)
}

/// The ordering plugin in the library at `path`, as [`trajectory_from_file`].
pub fn ordering_from_file(path: &Path) -> Result<OrderingPlugin> {
    let plugin = load::load_library(path)
        .map_err(|reason| Error::usage(format!("{}: {reason}", path.display())))?;
    let mut registry = PluginRegistry::builtins_only();
    registry.plugins.retain(|p| p.info.name != plugin.info.name);
    registry.plugins.push(plugin.clone());
    registry.ordering(&plugin.info.name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn handles_can_be_shared_across_threads() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<TrajectoryPlugin>();
        assert_send_sync::<OrderingPlugin>();
        assert_send_sync::<PluginRegistry>();
    }

    #[test]
    fn applying_an_ordering_reorders_and_reverses_curves() {
        let curves = vec![
            vec![[0.0, 0.0], [1.0, 0.0]],
            vec![[5.0, 5.0], [6.0, 5.0], [7.0, 6.0]],
        ];
        let ordering = Ordering {
            order: vec![1, 0],
            reversed: vec![false, true],
        };
        let printed = apply_ordering(&curves, &ordering);
        assert_eq!(printed[0], vec![[7.0, 6.0], [6.0, 5.0], [5.0, 5.0]]);
        assert_eq!(printed[1], curves[0]);
    }

    #[test]
    fn builtins_are_listed_with_kind_versions_and_origin() {
        let registry = PluginRegistry::builtins_only();
        let listing = registry.listing();
        let rows: Vec<&str> = listing.lines().collect();
        assert!(
            rows[0].starts_with("NAME") && rows[0].contains("ORIGIN"),
            "{listing}"
        );
        assert!(rows[1].starts_with("raster ") && rows[1].contains("trajectory"));
        assert!(rows[2].starts_with("stripes ") && rows[2].contains("trajectory"));
        assert!(rows[3].starts_with("2opt ") && rows[3].contains("ordering"));
        assert!(rows[4].starts_with("greedy ") && rows[4].ends_with("built-in"));
        assert!(registry.refusals().is_empty() && registry.check_refusals().is_ok());
    }
}
