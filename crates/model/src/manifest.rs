//! A run directory's `manifest.json` as types (`docs/output.md`, "manifest.json"): what the run is
//! (its scene, parameters, box and stages) and how it went (its status, times, throughput and
//! tables), written and read by serde so that no reader looks a field up by its spelling.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::output::{self, OutputError};
use crate::params::Params;

/// Where a run stands, as its manifest says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Running now, or killed while running (the manifest is written at the start).
    Running,
    /// Stopped on request with a checkpoint; `tissue-ecs resume` continues it.
    Interrupted,
    /// Every stage ran.
    Completed,
    /// Stopped by a fault (the manifest's `message` says which).
    Failed,
    /// No readable manifest: not a run, or one that never started.
    Missing,
}

impl RunStatus {
    /// The status of the run in `dir` ([`RunStatus::Missing`] without a readable manifest).
    #[must_use]
    pub fn of(dir: &Path) -> Self {
        #[derive(Deserialize)]
        struct Only {
            status: RunStatus,
        }
        std::fs::read_to_string(Manifest::path(dir))
            .ok()
            .and_then(|t| serde_json::from_str::<Only>(&t).ok())
            .map_or(Self::Missing, |m| m.status)
    }

    /// Its spelling in the manifest and the tables: `running`, `interrupted`, `completed`,
    /// `failed`, `missing`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::Interrupted => "interrupted",
            Self::Completed => "completed",
            Self::Failed => "failed",
            Self::Missing => "missing",
        }
    }

    /// A run that stopped part-way and can be resumed (interrupted, or killed while running).
    #[must_use]
    pub fn resumable(self) -> bool {
        matches!(self, Self::Interrupted | Self::Running)
    }
}

impl fmt::Display for RunStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Rigid walls or a periodic box.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoxKind {
    /// Periodic in both directions.
    Periodic,
    /// Rigid walls.
    Rigid,
}

/// One stage of the protocol, with the global steps it covers.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StageRecord {
    /// Its index in the scene's `stages`.
    pub index: usize,
    /// `passive` or `active`.
    pub kind: String,
    /// Its steps.
    pub steps: u64,
    /// Its first global step.
    pub first_step: u64,
    /// Its last global step.
    pub last_step: u64,
}

/// One table and what it holds.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TableRecord {
    /// `frames`, `cells`, ..., `analysis/msd`.
    pub name: String,
    /// Parquet parts.
    pub parts: u64,
    /// Rows.
    pub rows: u64,
}

/// The paper's dimensionless groups of the parameters used.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dimensionless {
    /// P~.
    pub p_tilde: f64,
    /// K_adh~.
    pub k_adh_tilde: f64,
    /// v0~.
    pub v0_tilde: f64,
    /// D_r~.
    pub d_r_tilde: f64,
}

/// `manifest.json`. Fields a run made by an older build may lack take their defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `tissue-ecs run`.
    pub format: String,
    /// 1.
    pub format_version: u32,
    /// The crate version that wrote it.
    pub crate_version: String,
    /// Where the run stands.
    pub status: RunStatus,
    /// Why it failed, when it did.
    #[serde(default)]
    pub message: Option<String>,
    /// The scene file as given.
    #[serde(default)]
    pub scene_file: Option<String>,
    /// The scene's text before `--set` edits.
    #[serde(default)]
    pub scene_text: Option<String>,
    /// The `--set` edits applied, in order.
    #[serde(default)]
    pub sets: Option<Vec<String>>,
    /// The directory relative paths in the scene resolve against.
    #[serde(default)]
    pub scene_dir: Option<String>,
    /// The steps the run was resumed from, in order.
    #[serde(default)]
    pub resumed_from_steps: Vec<u64>,
    /// The parsed scene, as JSON.
    #[serde(default)]
    pub scene: Option<serde_json::Value>,
    /// The seed of every random stream.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The resolved parameters, in code units.
    #[serde(default)]
    pub params: Option<Params>,
    /// The same as the paper's dimensionless groups.
    #[serde(default)]
    pub dimensionless: Option<Dimensionless>,
    /// Box side.
    pub box_side: f64,
    /// Periodic or rigid.
    pub box_kind: BoxKind,
    /// Cells at the start.
    pub cells: usize,
    /// Beads at the start.
    pub beads: usize,
    /// The protocol.
    pub stages: Vec<StageRecord>,
    /// The command line that made or last resumed it.
    #[serde(default)]
    pub command_line: Vec<String>,
    /// Worker threads.
    #[serde(default)]
    pub threads: usize,
    /// RFC 3339, UTC.
    #[serde(default)]
    pub start_time: Option<String>,
    /// RFC 3339, UTC, once the run ended.
    #[serde(default)]
    pub end_time: Option<String>,
    /// Steps of the last invocation.
    #[serde(default)]
    pub steps_done: Option<u64>,
    /// Wall time of the last invocation.
    #[serde(default)]
    pub wall_seconds: Option<f64>,
    /// Wall time times threads summed over every invocation that ended by writing the manifest
    /// (a normal end, an interrupt, a failure); the time of an invocation killed outright is not
    /// known, so for a run that was killed it is a lower bound.
    #[serde(default)]
    pub cpu_seconds: Option<f64>,
    /// Throughput of the last invocation.
    #[serde(default)]
    pub bead_steps_per_second: Option<f64>,
    /// Every table.
    #[serde(default)]
    pub tables: Vec<TableRecord>,
}

impl Manifest {
    /// The manifest's `format`.
    pub const FORMAT: &'static str = "tissue-ecs run";

    /// `DIR/manifest.json`.
    #[must_use]
    pub fn path(dir: &Path) -> PathBuf {
        dir.join("manifest.json")
    }

    /// The manifest of the run in `dir`.
    ///
    /// # Errors
    /// [`OutputError::Manifest`]: missing, unreadable, or not a run's manifest.
    pub fn read(dir: &Path) -> Result<Self, OutputError> {
        let path = Self::path(dir);
        let text = std::fs::read_to_string(&path)
            .map_err(|e| OutputError::Manifest(path.clone(), e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| OutputError::Manifest(path, e.to_string()))
    }

    /// Writes it into `dir` (a hidden temporary, synced and renamed: never half-written).
    ///
    /// # Errors
    /// The write failed.
    pub fn write(&self, dir: &Path) -> Result<(), OutputError> {
        let value = serde_json::to_value(self)
            .map_err(|e| OutputError::Manifest(Self::path(dir), e.to_string()))?;
        output::write_json_atomic(&Self::path(dir), &value)
    }

    /// The CPU-hours of the run: [`Self::cpu_seconds`] where the manifest has it, else its
    /// last invocation's wall time times threads (a manifest of an older build).
    #[must_use]
    pub fn cpu_hours(&self) -> Option<f64> {
        let s = self
            .cpu_seconds
            .or_else(|| Some(self.wall_seconds? * self.threads.max(1) as f64))?;
        Some(s / 3600.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuses_read_and_write_as_their_documented_spelling() {
        for s in [
            RunStatus::Running,
            RunStatus::Interrupted,
            RunStatus::Completed,
            RunStatus::Failed,
            RunStatus::Missing,
        ] {
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(json, format!("\"{}\"", s.as_str()));
            assert_eq!(serde_json::from_str::<RunStatus>(&json).unwrap(), s);
        }
        assert_eq!(
            RunStatus::of(Path::new("/nonexistent/run")),
            RunStatus::Missing
        );
    }

    /// A manifest of an older build, without the fields added since (`dimensionless`,
    /// `resumed_from_steps`, ...), still reads, the missing fields at their defaults.
    #[test]
    fn an_older_manifest_reads_with_defaults() {
        let old = r#"{"format": "tissue-ecs run", "format_version": 1, "crate_version": "0.1.0",
            "status": "interrupted", "box_side": 46.0, "box_kind": "periodic", "cells": 256,
            "beads": 12800, "stages": [{"index": 0, "kind": "passive", "steps": 50000,
            "first_step": 1, "last_step": 50000}], "threads": 1, "wall_seconds": 7200.0}"#;
        let m: Manifest = serde_json::from_str(old).unwrap();
        assert_eq!(m.status, RunStatus::Interrupted);
        assert!(m.status.resumable());
        assert!(m.dimensionless.is_none() && m.resumed_from_steps.is_empty());
        assert_eq!(m.cpu_hours(), Some(2.0));
        // Written again, every field is there, and it reads back the same.
        let again: Manifest = serde_json::from_value(serde_json::to_value(&m).unwrap()).unwrap();
        assert_eq!(again, m);
    }
}
