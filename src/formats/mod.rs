//! The files of CONTRACT.md as serde types: `plate.json` ([`plate`]), `paths.json`
//! ([`paths`]) and `report.json` ([`report`]), plus atomic file writing shared by every
//! stage that writes output (no half-written file is ever left behind).

pub(crate) mod base64;
pub(crate) mod paths;
pub(crate) mod plate;
pub(crate) mod ply;
pub mod report;

pub use paths::{PathLayer, PathsFile};
pub use plate::PlateFile;
pub use report::Report;

use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Writes a file atomically: the content goes to a temporary file in the same directory,
/// which is renamed over `path` only once fully written and flushed.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| Error::input(path, "not a file path"))?
        .to_string_lossy()
        .into_owned();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let file = std::fs::File::create(&tmp)?;
        let mut buffered = std::io::BufWriter::new(file);
        write(&mut buffered)?;
        let file = buffered.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, &e)
    })
}

/// Replaces the existing file `path` with `contents` atomically, keeping its permissions:
/// what a post-processor does to the slicer's file. On failure the file is unchanged.
pub fn rewrite_in_place(path: &Path, contents: &[u8]) -> Result<()> {
    let permissions = std::fs::metadata(path)
        .map_err(|e| Error::io(path, &e))?
        .permissions();
    write_atomic(path, |w| {
        w.write_all(contents)?;
        w.flush()
    })?;
    // A fresh file gets the umask's permissions: put the original ones back. The new content
    // is already complete, so failing here must not report the rewrite as failed.
    let _ = std::fs::set_permissions(path, permissions);
    Ok(())
}

/// Serializes `value` as pretty JSON into `path`, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        w.write_all(b"\n")
    })
}

/// Reads and deserializes a JSON file; errors name the file, line and column.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
    serde_json::from_str(&text).map_err(|e| {
        let msg = e.to_string();
        // serde_json appends " at line L column C"; keep it, it is the position users need.
        Error::input(path, format!("invalid JSON: {msg}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_leaves_original_on_failure() {
        let dir = std::env::temp_dir().join(format!("sm-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.txt");
        std::fs::write(&path, b"original").unwrap();
        let err = write_atomic(&path, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("simulated failure"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"original");
        // No temporary file is left behind.
        let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(leftovers.len(), 1);
        write_atomic(&path, |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
