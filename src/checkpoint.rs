//! Checkpoints: the full state of a run, written atomically with a format version and a checksum,
//! so that `tissue-ecs resume` continues bit-identically (`docs/output.md`, "Checkpoints").
//!
//! File layout (`checkpoints/ckpt-<step>.bin`, little-endian):
//!
//! ```text
//! magic "TISSCKPT" | format version u32 | header length u32 | header (JSON) |
//! x, y, list reference x, list reference y (f64 per bead) | theta (f64 per cell) | CRC-32 u32
//! ```
//!
//! Floats in the header are stored as their bit patterns, so nothing is rounded on the way.

use std::fs::{self, File};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// First bytes of every checkpoint.
pub const MAGIC: &[u8; 8] = b"TISSCKPT";
/// Version of the layout above; a checkpoint of another version is refused.
pub const FORMAT_VERSION: u32 = 1;
/// Checkpoints kept in a run directory (the newest ones); older ones are removed.
pub const KEEP: usize = 3;

/// Scalar state of a run at a step, besides the arrays.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Global step.
    pub step: u64,
    /// Stage index.
    pub stage: u32,
    /// Global step at which the stage started.
    pub stage_start: u64,
    /// Whether the stage is active.
    pub active: bool,
    /// Beads.
    pub beads: u64,
    /// Cells.
    pub cells: u64,
    /// Seed of the polarity-noise stream (ChaCha8, 32 bytes).
    pub rng_seed: Vec<u8>,
    /// Stream number of the noise generator.
    pub rng_stream: u64,
    /// Word position of the noise generator (u128 as a decimal string).
    pub rng_word_pos: String,
    /// Neighbour-list builds so far.
    pub list_builds: u64,
    /// Bit pattern of the largest squared drift since the last list build.
    pub max_drift_squared_bits: u64,
    /// Bit pattern of the largest bead step of the last step.
    pub last_max_step_bits: u64,
    /// Per table: name, parts written, rows written.
    pub tables: Vec<(String, u32, u64)>,
    /// CRC-32 of the scene text the run was started with.
    pub scene_crc: u32,
    /// Ring layout: `ring_start[a] .. ring_start[a + 1]` are the beads of cell `a`.
    pub ring_start: Vec<u32>,
}

/// A complete checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// Scalars.
    pub header: Header,
    /// Bead x.
    pub x: Vec<f64>,
    /// Bead y.
    pub y: Vec<f64>,
    /// Positions at the last neighbour-list build (empty before the first build).
    pub ref_x: Vec<f64>,
    /// Positions at the last neighbour-list build.
    pub ref_y: Vec<f64>,
    /// Polarity angle of every cell.
    pub theta: Vec<f64>,
}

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
    Flush(#[from] crate::output::OutputError),
    /// The run writes no directory.
    #[error("no run directory")]
    NoRunDir,
}

fn push_f64s(out: &mut Vec<u8>, v: &[f64]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

impl Checkpoint {
    /// Encodes the checkpoint.
    #[must_use]
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::to_vec(&self.header).unwrap_or_default();
        let mut out =
            Vec::with_capacity(24 + header.len() + 8 * (4 * self.x.len() + self.theta.len()));
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(&header);
        out.extend_from_slice(&(self.ref_x.len() as u64).to_le_bytes());
        push_f64s(&mut out, &self.x);
        push_f64s(&mut out, &self.y);
        push_f64s(&mut out, &self.ref_x);
        push_f64s(&mut out, &self.ref_y);
        push_f64s(&mut out, &self.theta);
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Decodes and verifies a checkpoint (`path` names it in errors).
    ///
    /// # Errors
    /// [`CheckpointError::Damaged`] for a wrong magic, version, length or checksum.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self, CheckpointError> {
        let damaged = |reason: String| CheckpointError::Damaged(path.to_path_buf(), reason);
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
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
        let u32_at =
            |at: usize| u32::from_le_bytes(body[at..at + 4].try_into().unwrap_or_default());
        let version = u32_at(8);
        if version != FORMAT_VERSION {
            return Err(damaged(format!(
                "format version {version}, this build reads version {FORMAT_VERSION}"
            )));
        }
        let hlen = u32_at(12) as usize;
        let mut at = 16 + hlen;
        if body.len() < at + 8 {
            return Err(damaged("truncated header".into()));
        }
        let header: Header = serde_json::from_slice(&body[16..at])
            .map_err(|e| damaged(format!("unreadable header: {e}")))?;
        let refs = u64::from_le_bytes(body[at..at + 8].try_into().unwrap_or_default()) as usize;
        at += 8;
        let (n, m) = (header.beads as usize, header.cells as usize);
        let rings_ok = header.ring_start.len() == m + 1
            && header.ring_start.first() == Some(&0)
            && header.ring_start.last().map(|&v| v as usize) == Some(n)
            && header.ring_start.windows(2).all(|w| w[1] >= w[0] + 3);
        if !rings_ok {
            return Err(damaged("inconsistent ring layout".into()));
        }
        if refs != 0 && refs != n {
            return Err(damaged("inconsistent array lengths".into()));
        }
        let expected = at + 8 * (2 * n + 2 * refs + m);
        if body.len() != expected {
            return Err(damaged(format!(
                "length {} where the header implies {expected}",
                body.len()
            )));
        }
        let mut take = |k: usize| -> Vec<f64> {
            let v = body[at..at + 8 * k]
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap_or_default()))
                .collect();
            at += 8 * k;
            v
        };
        let (x, y, ref_x, ref_y, theta) = (take(n), take(n), take(refs), take(refs), take(m));
        Ok(Self {
            header,
            x,
            y,
            ref_x,
            ref_y,
            theta,
        })
    }
}

/// The checkpoint directory of a run directory.
#[must_use]
pub fn dir_of(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

/// Writes `ckpt` into `run/checkpoints/` atomically (hidden temporary file, sync, rename, sync
/// directory), then removes all but the newest [`KEEP`] checkpoints. Returns the file written.
///
/// # Errors
/// Any failed file operation; the previous checkpoints are untouched then.
pub fn write(run: &Path, ckpt: &Checkpoint) -> Result<PathBuf, CheckpointError> {
    let dir = dir_of(run);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CheckpointError::Io(path, source)
    };
    fs::create_dir_all(&dir).map_err(io(&dir))?;
    let name = format!("ckpt-{:015}.bin", ckpt.header.step);
    let path = dir.join(&name);
    let tmp = dir.join(format!(".{name}.tmp"));
    crate::output::write_via_temporary(&tmp, &path, &ckpt.to_bytes())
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
pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let bytes = fs::read(path).map_err(|e| CheckpointError::Io(path.to_path_buf(), e))?;
    Checkpoint::from_bytes(path, &bytes)
}

/// The newest checkpoint of `run` that reads back intact and belongs to a run of `scene_crc` with
/// `beads` beads, plus a message for every newer one that was refused.
#[must_use]
pub fn latest_valid(run: &Path, scene_crc: u32, beads: usize) -> (Option<Checkpoint>, Vec<String>) {
    let mut refused = Vec::new();
    for path in list(run).iter().rev() {
        match read(path) {
            Ok(c) if c.header.scene_crc != scene_crc || c.header.beads as usize != beads => {
                refused.push(format!(
                    "{}: belongs to another scene (scene checksum or bead count differs)",
                    path.display()
                ));
            }
            Ok(c) => return (Some(c), refused),
            Err(e) => refused.push(e.to_string()),
        }
    }
    (None, refused)
}
