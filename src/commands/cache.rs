//! Designs remembered between runs of `post-process`: a slicer runs its post-processing
//! scripts on every export, and the design of a plate takes seconds to minutes, so the
//! result for the same target file, design options, material constants and program version
//! is kept in a cache directory and reused. The entry is the design's own output directory
//! (`plate.json`, `target.obj`, `simulated*.obj`, `report.json`), read back with the same
//! readers; anything unreadable is treated as a miss.

use super::args::DesignOptions;
use shrink_morph::design::{self, Design};
use shrink_morph::formats::{self, PlateFile, Report};
use shrink_morph::mesh;
use shrink_morph::profiles::Material;
use std::path::PathBuf;

/// A directory of cached designs.
pub struct DesignCache {
    dir: PathBuf,
}

impl DesignCache {
    /// `$SHRINK_MORPH_CACHE_DIR`, else `$XDG_CACHE_HOME/shrink-morph`, else
    /// `$HOME/.cache/shrink-morph`; `None` when none is set.
    pub fn locate() -> Option<Self> {
        let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
        let dir = var("SHRINK_MORPH_CACHE_DIR")
            .map(PathBuf::from)
            .or_else(|| var("XDG_CACHE_HOME").map(|d| PathBuf::from(d).join("shrink-morph")))
            .or_else(|| var("HOME").map(|h| PathBuf::from(h).join(".cache/shrink-morph")))?;
        Some(DesignCache { dir })
    }

    /// The key of a design: a hash of everything the design depends on.
    pub fn key(target_bytes: &[u8], options: &DesignOptions, material: &Material) -> String {
        let mut h = Fnv64::new();
        h.write(env!("CARGO_PKG_VERSION").as_bytes());
        h.write(target_bytes);
        let design = format!(
            "width={:?};smoothing={:?};theta2_regularization={:?};theta2_smoothness={:?};theta2_limit={:?};accuracy_goal={:?};max_distance_goal={:?};layers_option={:?};min_faces={};max_faces={:?};shrinkage={:?};stiffness={:?};layers={};height={:?};thickness={:?}",
            options.width,
            options.smoothing,
            options.theta2_regularization,
            options.theta2_smoothness,
            options.theta2_limit,
            options.accuracy_goal,
            options.max_distance_goal,
            options.layers,
            options.min_faces,
            options.max_faces,
            material.shrinkage,
            material.stiffness,
            material.print.layers,
            material.print.layer_height_mm,
            material.simulation_thickness_mm()
        );
        h.write(design.as_bytes());
        format!("{:016x}", h.finish())
    }

    fn entry(&self, key: &str) -> PathBuf {
        self.dir.join(key)
    }

    /// The cached design of `key`, if a complete entry is there.
    pub fn load(&self, key: &str) -> Option<Design> {
        let dir = self.entry(key);
        let plate = PlateFile::read(&dir.join("plate.json")).ok()?;
        let target = mesh::read_obj(&dir.join("target.obj")).ok()?;
        let simulated = mesh::read_obj(&dir.join("simulated.obj")).ok()?;
        let initial = mesh::read_obj(&dir.join("simulated_initial.obj")).ok()?;
        let report: Report = formats::read_json(&dir.join("report.json")).ok()?;
        let n = plate.vertices.len();
        if [&target, &simulated, &initial]
            .iter()
            .any(|m| m.vertex_count() != n || m.faces != plate.faces)
        {
            return None;
        }
        Some(Design {
            target,
            plate,
            simulated_initial: initial.positions,
            simulated: simulated.positions,
            simulated_as_printed: None,
            report,
        })
    }

    /// Stores `design` under `key`; a cache that cannot be written is skipped silently
    /// (it only saves time). The entry appears complete or not at all.
    pub fn store(&self, key: &str, design: &Design) {
        let final_dir = self.entry(key);
        let staging = self.dir.join(format!(".{key}.{}", std::process::id()));
        let written = design::write_outputs(&staging, design).is_ok()
            && (std::fs::rename(&staging, &final_dir).is_ok() || final_dir.is_dir());
        if !written || staging.exists() {
            let _ = std::fs::remove_dir_all(&staging);
        }
    }
}

/// FNV-1a, 64 bits: a stable hash (unlike std's, whose output may change between Rust
/// versions), plenty for cache keys.
struct Fnv64(u64);

impl Fnv64 {
    fn new() -> Self {
        Fnv64(0xcbf2_9ce4_8422_2325)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        // Separate consecutive fields.
        self.0 ^= 0xff;
        self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_is_the_published_function() {
        // FNV-1a 64 of "a" is 0xaf63dc4c8601ec8c; our writer adds a separator byte.
        let mut h = Fnv64::new();
        for &b in b"a" {
            h.0 ^= u64::from(b);
            h.0 = h.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        assert_eq!(h.finish(), 0xaf63_dc4c_8601_ec8c);
    }
}
