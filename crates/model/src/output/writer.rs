//! Writing files so that a killed run leaves only complete ones: through a synced temporary
//! file renamed into place.

use std::fs::{self, File};
use std::path::{Path, PathBuf};

use super::{OutputError, io};

pub(super) fn sync_dir(dir: &Path) -> Result<(), OutputError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))
}

/// Writes `value` as pretty JSON to `path` atomically (temporary file, sync, rename).
///
/// # Errors
/// Any failed file operation.
pub fn write_json_atomic(path: &Path, value: &serde_json::Value) -> Result<(), OutputError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("manifest.json");
    let tmp = dir.join(format!(".{name}.tmp"));
    let text = serde_json::to_string_pretty(value).unwrap_or_default() + "\n";
    write_via_temporary(&tmp, path, text.as_bytes())
        .map_err(|(path, source)| OutputError::Io(path, source))?;
    sync_dir(dir)
}

/// Writes `bytes` to `path` through the temporary `tmp` (written, synced, then renamed), so that
/// `path` is complete or untouched; on failure the temporary is removed (a full disk leaves
/// nothing behind). The error names the file that failed.
///
/// # Errors
/// The failed file operation, with its file.
pub fn write_via_temporary(
    tmp: &Path,
    path: &Path,
    bytes: &[u8],
) -> Result<(), (PathBuf, std::io::Error)> {
    use std::io::Write;
    let written = File::create(tmp)
        .and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        })
        .map_err(|e| (tmp.to_path_buf(), e))
        .and_then(|()| fs::rename(tmp, path).map_err(|e| (path.to_path_buf(), e)));
    if written.is_err() {
        let _ = fs::remove_file(tmp);
    }
    written
}

/// Removes the directory `dir` and everything in it, if it exists.
///
/// # Errors
/// The removal failed, with the directory.
pub fn remove_dir(dir: &Path) -> Result<(), OutputError> {
    if dir.exists() {
        fs::remove_dir_all(dir).map_err(io(dir))?;
    }
    Ok(())
}
