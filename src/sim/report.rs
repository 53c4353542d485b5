//! What a run reports: its progress while it steps, its status and its final report.

use std::path::PathBuf;
use std::time::Duration;

use bevy_ecs::prelude::*;

use crate::analysis::pipeline::Summary;
use crate::analysis::run::AnalyzeError;
use crate::schedule::STEP_SETS;
use crate::tissue::*;

/// Progress of a running simulation, passed to the observer callback.
#[derive(Clone, Debug)]
pub struct Progress {
    /// Global step.
    pub step: u64,
    /// Total steps of all stages.
    pub total: u64,
    /// Stage index.
    pub stage: usize,
    /// Stage name.
    pub stage_name: &'static str,
}

/// Final state of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// All stages ran.
    Completed,
    /// Stopped by a fault.
    Failed,
    /// Stopped on request (SIGINT/SIGTERM) after writing a checkpoint.
    Interrupted,
}

impl From<Status> for crate::manifest::RunStatus {
    fn from(s: Status) -> Self {
        match s {
            Status::Completed => Self::Completed,
            Status::Failed => Self::Failed,
            Status::Interrupted => Self::Interrupted,
        }
    }
}

/// What a finished run reports.
#[derive(Debug)]
pub struct RunReport {
    /// How it ended.
    pub status: Status,
    /// The fault, when it failed.
    pub fault: Option<Fault>,
    /// Steps taken in this call.
    pub steps: u64,
    /// Global step at the end.
    pub final_step: u64,
    /// Beads in the tissue.
    pub beads: usize,
    /// Wall time of the stepping loop.
    pub wall: Duration,
    /// Time per set, in [`STEP_SETS`] order.
    pub set_times: [Duration; crate::schedule::SETS],
    /// Neighbour-list builds.
    pub list_builds: u64,
    /// Entries per bead of the final neighbour list (each pair counts under both beads).
    pub list_entries_per_bead: f64,
    /// Tables written: (name, parts, rows).
    pub tables: Vec<(String, u32, u64)>,
    /// The run directory, when output is on.
    pub dir: Option<PathBuf>,
    /// The in-run analysis, when the scene has one: its summary or why it failed.
    pub analysis: Option<Result<Summary, AnalyzeError>>,
}

impl RunReport {
    /// Throughput in bead-steps per second.
    #[must_use]
    pub fn bead_steps_per_second(&self) -> f64 {
        self.steps as f64 * self.beads as f64 / self.wall.as_secs_f64().max(1e-12)
    }

    /// A LAMMPS-style table of where the time went.
    #[must_use]
    pub fn timing_table(&self) -> String {
        let total: f64 = self.set_times.iter().map(Duration::as_secs_f64).sum();
        let mut s = String::from("section      seconds   share\n");
        for (set, d) in STEP_SETS.iter().zip(self.set_times) {
            let secs = d.as_secs_f64();
            s.push_str(&format!(
                "{:<11} {:>8.3} {:>6.1}%\n",
                format!("{set:?}"),
                secs,
                100.0 * secs / total.max(1e-12)
            ));
        }
        s
    }
}

/// Provenance recorded in the manifest.
#[derive(Clone, Debug, Default)]
pub struct RunMeta {
    /// The command line.
    pub command_line: Vec<String>,
    /// Threads of the rayon pool.
    pub threads: usize,
}
