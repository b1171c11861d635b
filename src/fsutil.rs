//! Bottom layer: atomic file writes. Imports nothing from the crate.

use std::path::{Path, PathBuf};

/// The temporary file beside `path` that an atomic write fills before renaming.
fn temp_path(path: &Path) -> PathBuf {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("out");
    path.with_extension(format!("{ext}.tmp"))
}

/// Writes `path` atomically: `fill` writes a temporary file in the same folder, which is then
/// renamed over `path`. On any error the temporary file is removed, so a full disk or a failed
/// encoder leaves neither a half-written target nor a stray `.tmp` behind.
pub fn write_atomic_with<E: From<std::io::Error>>(path: &Path, fill: impl FnOnce(&Path) -> Result<(), E>) -> Result<(), E> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = temp_path(path);
    let result = fill(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(E::from));
    if result.is_err() {
        // The write already failed; a missing temp file is not a second error.
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes bytes to `path` atomically (see [`write_atomic_with`]).
pub fn write_atomic(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    write_atomic_with(path, |tmp| std::fs::write(tmp, bytes.as_ref()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replaces_and_cleans_up_after_a_failure() {
        let dir = std::env::temp_dir().join(format!("articulate-fsutil-{}", std::process::id()));
        let path = dir.join("a.json");
        write_atomic(&path, "one").unwrap();
        write_atomic(&path, "two").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "two");
        let failed: std::io::Result<()> = write_atomic_with(&path, |tmp| {
            std::fs::write(tmp, "half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "two", "the target survives a failed write");
        assert!(!temp_path(&path).exists(), "the temporary file is removed");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
