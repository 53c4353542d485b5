//! Checkpoints: the saved state of a run ([`SavedState`], serialised whole), written atomically
//! with a format version and a checksum, so that `tissue-ecs resume` continues bit-identically
//! (`docs/output.md`, "Checkpoints").
//!
//! File layout (`checkpoints/ckpt-<step>.bin`):
//!
//! ```text
//! magic "TISSCKPT" | format version u32 LE | SavedState in postcard | CRC-32 u32 LE
//! ```
//!
//! postcard writes every float as its 8 little-endian bytes, so nothing is rounded on the way.

use std::fs::{self, File};
use std::path::{Path, PathBuf};

pub use crate::state::SavedState;

/// First bytes of every checkpoint.
pub const MAGIC: &[u8; 8] = b"TISSCKPT";
/// Version of the layout above; a checkpoint of another version is refused.
pub const FORMAT_VERSION: u32 = 3;
/// Checkpoints kept in a run directory (the newest ones); older ones are removed.
pub const KEEP: usize = 3;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// File system error on a file.
    #[error("{0}: {1}")]
    Io(PathBuf, #[source] std::io::Error),
    /// The file is not a usable checkpoint: the file, and what is wrong with it.
    #[error("{0}: {1}")]
    Damaged(PathBuf, String),
    /// The tables could not be flushed before the checkpoint.
    #[error(transparent)]
    Flush(#[from] tissue_ecs_model::output::OutputError),
    /// The run writes no directory.
    #[error("no run directory")]
    NoRunDir,
}

/// Encodes a checkpoint of `state`.
#[must_use]
pub fn to_bytes(state: &SavedState) -> Vec<u8> {
    let mut out = Vec::with_capacity(32 + 16 * state.beads() * 2);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    // Serialising plain data into a Vec cannot fail.
    out = postcard::to_extend(state, out).unwrap_or_default();
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Decodes and verifies a checkpoint (`path` names it in errors).
///
/// # Errors
/// [`CheckpointError::Damaged`] for a wrong magic, version, length or checksum, or a state that
/// does not hold together.
pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<SavedState, CheckpointError> {
    let damaged = |reason: String| CheckpointError::Damaged(path.to_path_buf(), reason);
    if bytes.len() < 16 || &bytes[..8] != MAGIC {
        return Err(damaged(
            "not a tissue-ecs checkpoint (bad magic or truncated)".into(),
        ));
    }
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let stored = u32::from_le_bytes(tail.try_into().unwrap_or_default());
    if crc32fast::hash(body) != stored {
        return Err(damaged(
            "checksum mismatch: the file is damaged or truncated".into(),
        ));
    }
    let version = u32::from_le_bytes(body[8..12].try_into().unwrap_or_default());
    let missing = match version {
        1 => Some("each cell's mechanics and motility, its birth and target area"),
        2 => Some("each cell's birth and target area, and the tissue's next cell id"),
        _ => None,
    };
    if let Some(missing) = missing {
        return Err(damaged(format!(
            "format version {version}, written by a tissue-ecs that did not save {missing}; \
             this build reads version {FORMAT_VERSION}: resume the run with the build that \
             started it (the manifest's crate_version), or start it again"
        )));
    }
    if version != FORMAT_VERSION {
        return Err(damaged(format!(
            "format version {version}, this build reads version {FORMAT_VERSION}"
        )));
    }
    let (state, rest): (SavedState, &[u8]) = postcard::take_from_bytes(&body[12..])
        .map_err(|e| damaged(format!("unreadable state: {e}")))?;
    if !rest.is_empty() {
        return Err(damaged(format!(
            "{} bytes after the state: the file is not one checkpoint",
            rest.len()
        )));
    }
    if let Some(why) = state.inconsistency() {
        return Err(damaged(format!("inconsistent state: {why}")));
    }
    Ok(state)
}

/// The checkpoint directory of a run directory.
#[must_use]
pub fn dir_of(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

/// Writes a checkpoint of `state` into `run/checkpoints/` atomically (hidden temporary file,
/// sync, rename, sync directory), then removes all but the newest [`KEEP`] checkpoints. Returns
/// the file written.
///
/// # Errors
/// Any failed file operation; the previous checkpoints are untouched then.
pub fn write(run: &Path, state: &SavedState) -> Result<PathBuf, CheckpointError> {
    let dir = dir_of(run);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CheckpointError::Io(path, source)
    };
    fs::create_dir_all(&dir).map_err(io(&dir))?;
    let name = format!("ckpt-{:015}.bin", state.clock.step);
    let path = dir.join(&name);
    let tmp = dir.join(format!(".{name}.tmp"));
    tissue_ecs_model::output::write_via_temporary(&tmp, &path, &to_bytes(state))
        .map_err(|(path, source)| CheckpointError::Io(path, source))?;
    File::open(&dir)
        .and_then(|d| d.sync_all())
        .map_err(io(&dir))?;
    let all = list(run);
    for old in all.iter().rev().skip(KEEP) {
        let _ = fs::remove_file(old);
    }
    Ok(path)
}

/// Checkpoint files of a run, oldest first.
#[must_use]
pub fn list(run: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir_of(run))
        .map(|r| {
            r.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("ckpt-") && n.ends_with(".bin"))
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Reads one checkpoint file.
///
/// # Errors
/// The file cannot be read or is damaged.
pub fn read(path: &Path) -> Result<SavedState, CheckpointError> {
    let bytes = fs::read(path).map_err(|e| CheckpointError::Io(path.to_path_buf(), e))?;
    from_bytes(path, &bytes)
}

/// The newest checkpoint of `run` that reads back intact and belongs to a run of `scene_crc`,
/// plus a message for every newer one that was refused. (Its bead count is its own: the tissue
/// may have grown since the run started.)
#[must_use]
pub fn latest_valid(run: &Path, scene_crc: u32) -> (Option<SavedState>, Vec<String>) {
    let mut refused = Vec::new();
    for path in list(run).iter().rev() {
        match read(path) {
            Ok(c) if c.scene_crc != scene_crc => {
                refused.push(format!(
                    "{}: belongs to another scene (its scene checksum differs)",
                    path.display()
                ));
            }
            Ok(c) => return (Some(c), refused),
            Err(e) => refused.push(e.to_string()),
        }
    }
    (None, refused)
}
