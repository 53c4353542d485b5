//! Slurm job scripts for a sweep: a job array with one task per point and a summary job that
//! runs after it (`tissue-ecs slurm`).
//!
//! Each array task runs `tissue-ecs scene SCENE --out OUT --point $SLURM_ARRAY_TASK_ID`. A task
//! gets SIGTERM a while before its time limit (`--signal=B:TERM@LEAD`), checkpoints and stops; a
//! resubmission of the same script skips the completed points and resumes the others from their
//! checkpoints, and the run-directory lock ([`crate::lock`]) keeps a requeued task from writing
//! alongside a task that still runs. The summary job (`--dependency=afterany:ARRAY`) writes
//! `OUT/summary/` from whatever the tasks left and fails when a point is not completed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What goes into the two scripts.
#[derive(Clone, Debug)]
pub struct SlurmJob {
    /// The `tissue-ecs` binary the tasks run (absolute).
    pub binary: PathBuf,
    /// The scene argument as the tasks pass it: an absolute file, or a shipped scene's name.
    pub scene: String,
    /// `--set` edits, passed on to every task.
    pub sets: Vec<String>,
    /// The sweep's output directory (absolute).
    pub out: PathBuf,
    /// Number of points (array tasks).
    pub points: usize,
    /// Job name.
    pub name: String,
    /// `--time`, `HH:MM:SS` (or any form sbatch accepts).
    pub time: String,
    /// `--cpus-per-task`: the threads of each point.
    pub cpus_per_task: u32,
    /// `--partition`, if any.
    pub partition: Option<String>,
    /// At most this many tasks at once (`--array=0-N%K`).
    pub max_parallel: Option<u32>,
    /// Seconds before the time limit at which a task is told to checkpoint and stop.
    pub signal_lead: u32,
    /// The array's task ids when they are not `0..points` (a boundary search's round: its run
    /// indices).
    pub tasks: Option<Vec<usize>>,
}

/// Quotes a word for a POSIX shell.
#[must_use]
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
    {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

impl SlurmJob {
    /// The directory the scripts and logs go to: `OUT/slurm/`.
    #[must_use]
    pub fn dir(&self) -> PathBuf {
        self.out.join("slurm")
    }

    fn common(&self, s: &mut String) {
        let _ = writeln!(s, "#SBATCH --time={}", self.time);
        if let Some(p) = &self.partition {
            let _ = writeln!(s, "#SBATCH --partition={p}");
        }
    }

    fn command(&self, extra: &str) -> String {
        let mut c = format!(
            "{} scene {} --out {}",
            shell_quote(&self.binary.to_string_lossy()),
            shell_quote(&self.scene),
            shell_quote(&self.out.to_string_lossy())
        );
        for set in &self.sets {
            let _ = write!(c, " --set {}", shell_quote(set));
        }
        c.push_str(extra);
        c
    }

    /// The job-array script.
    #[must_use]
    pub fn array_script(&self) -> String {
        let logs = self.dir().join("logs");
        let mut s = String::from("#!/bin/bash\n");
        let _ = writeln!(
            s,
            "# One task per sweep point; written by `tissue-ecs slurm`."
        );
        let _ = writeln!(
            s,
            "# Submitting it again skips completed points and resumes the others."
        );
        let _ = writeln!(s, "#SBATCH --job-name={}", self.name);
        let ids = match &self.tasks {
            Some(t) => t
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(","),
            None => format!("0-{}", self.points.saturating_sub(1)),
        };
        match self.max_parallel {
            Some(k) => {
                let _ = writeln!(s, "#SBATCH --array={ids}%{k}");
            }
            None => {
                let _ = writeln!(s, "#SBATCH --array={ids}");
            }
        }
        let _ = writeln!(s, "#SBATCH --ntasks=1");
        let _ = writeln!(s, "#SBATCH --cpus-per-task={}", self.cpus_per_task);
        self.common(&mut s);
        let _ = writeln!(s, "#SBATCH --signal=B:TERM@{}", self.signal_lead);
        let _ = writeln!(s, "#SBATCH --open-mode=append");
        let _ = writeln!(
            s,
            "#SBATCH --output={}",
            logs.join("point-%a.log").display()
        );
        s.push_str("set -eu\n");
        let _ = writeln!(
            s,
            "echo \"$(date -u +%FT%TZ) job $SLURM_JOB_ID task $SLURM_ARRAY_TASK_ID on $(hostname)\""
        );
        // `exec`: the signal before the time limit reaches tissue-ecs itself.
        let _ = writeln!(
            s,
            "exec {}",
            self.command(" --point \"$SLURM_ARRAY_TASK_ID\" --threads \"$SLURM_CPUS_PER_TASK\"")
        );
        s
    }

    /// The summary script, to run after the array (`--dependency=afterany:ARRAY_ID`).
    #[must_use]
    pub fn summary_script(&self) -> String {
        let mut s = String::from("#!/bin/bash\n");
        let _ = writeln!(
            s,
            "# The sweep's summary after its array; written by `tissue-ecs slurm`."
        );
        let _ = writeln!(s, "#SBATCH --job-name={}-summary", self.name);
        let _ = writeln!(s, "#SBATCH --ntasks=1");
        let _ = writeln!(s, "#SBATCH --cpus-per-task=1");
        self.common(&mut s);
        let _ = writeln!(
            s,
            "#SBATCH --output={}",
            self.dir().join("logs").join("summary.log").display()
        );
        s.push_str("set -eu\n");
        let _ = writeln!(s, "exec {}", self.command(" --summarize"));
        s
    }

    /// A boundary search's planner script, to run after a round's array
    /// (`--dependency=afterany:ARRAY_ID`): it runs `tissue-ecs slurm SCENE ... --submit` again,
    /// which plans the next round from the finished runs and submits it with the next planner,
    /// until the search stops.
    #[must_use]
    pub fn planner_script(&self) -> String {
        let mut s = String::from("#!/bin/bash\n");
        let _ = writeln!(
            s,
            "# A boundary search's planner after a round; written by `tissue-ecs slurm`."
        );
        let _ = writeln!(s, "#SBATCH --job-name={}-planner", self.name);
        let _ = writeln!(s, "#SBATCH --ntasks=1");
        let _ = writeln!(s, "#SBATCH --cpus-per-task=1");
        self.common(&mut s);
        let _ = writeln!(s, "#SBATCH --open-mode=append");
        let _ = writeln!(
            s,
            "#SBATCH --output={}",
            self.dir().join("logs").join("planner.log").display()
        );
        s.push_str("set -eu\n");
        let mut c = format!(
            "{} slurm {} --out {}",
            shell_quote(&self.binary.to_string_lossy()),
            shell_quote(&self.scene),
            shell_quote(&self.out.to_string_lossy())
        );
        for set in &self.sets {
            let _ = write!(c, " --set {}", shell_quote(set));
        }
        let _ = write!(
            c,
            " --time {} --cpus-per-task {} --signal-lead {} --name {}",
            shell_quote(&self.time),
            self.cpus_per_task,
            self.signal_lead,
            shell_quote(&self.name)
        );
        if let Some(p) = &self.partition {
            let _ = write!(c, " --partition {}", shell_quote(p));
        }
        if let Some(k) = self.max_parallel {
            let _ = write!(c, " --max-parallel {k}");
        }
        let _ = writeln!(s, "exec {c} --submit");
        s
    }

    /// Writes both scripts (and the log directory) under [`Self::dir`]; returns their paths.
    ///
    /// # Errors
    /// A directory or file cannot be written.
    pub fn write(&self) -> std::io::Result<(PathBuf, PathBuf)> {
        let dir = self.dir();
        std::fs::create_dir_all(dir.join("logs"))?;
        let array = dir.join("array.sbatch");
        let summary = dir.join("summary.sbatch");
        std::fs::write(&array, self.array_script())?;
        std::fs::write(&summary, self.summary_script())?;
        Ok((array, summary))
    }
}

/// The two `sbatch` command lines that submit the scripts (the second names the first's job id
/// as `$ARRAY`).
#[must_use]
pub fn sbatch_lines(array: &Path, summary: &Path) -> [String; 2] {
    [
        format!(
            "ARRAY=$(sbatch --parsable {})",
            shell_quote(&array.to_string_lossy())
        ),
        format!(
            "sbatch --dependency=afterany:$ARRAY {}",
            shell_quote(&summary.to_string_lossy())
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job() -> SlurmJob {
        SlurmJob {
            binary: "/opt/bin/tissue-ecs".into(),
            scene: "/home/u/my scenes/s.ron".into(),
            sets: vec!["params.k_adh=30".into()],
            out: "/scratch/u/out".into(),
            points: 12,
            name: "tissue-s".into(),
            time: "02:00:00".into(),
            cpus_per_task: 2,
            partition: Some("short".into()),
            max_parallel: Some(4),
            signal_lead: 120,
            tasks: None,
        }
    }

    #[test]
    fn the_array_script_has_one_task_per_point_and_checkpoints_before_the_limit() {
        let s = job().array_script();
        for line in [
            "#SBATCH --array=0-11%4",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --time=02:00:00",
            "#SBATCH --partition=short",
            "#SBATCH --signal=B:TERM@120",
            "#SBATCH --output=/scratch/u/out/slurm/logs/point-%a.log",
            "exec /opt/bin/tissue-ecs scene '/home/u/my scenes/s.ron' --out /scratch/u/out --set params.k_adh=30 --point \"$SLURM_ARRAY_TASK_ID\" --threads \"$SLURM_CPUS_PER_TASK\"",
        ] {
            assert!(s.lines().any(|l| l == line), "missing {line:?} in\n{s}");
        }
        let mut one = job();
        one.max_parallel = None;
        one.partition = None;
        let s = one.array_script();
        assert!(
            s.contains("#SBATCH --array=0-11\n") && !s.contains("partition"),
            "{s}"
        );
    }

    #[test]
    fn the_summary_script_summarizes_the_same_sweep() {
        let s = job().summary_script();
        assert!(
            s.contains(
                "exec /opt/bin/tissue-ecs scene '/home/u/my scenes/s.ron' --out /scratch/u/out --set params.k_adh=30 --summarize"
            ),
            "{s}"
        );
        let [a, b] = sbatch_lines(Path::new("/x/array.sbatch"), Path::new("/x/summary.sbatch"));
        assert_eq!(a, "ARRAY=$(sbatch --parsable /x/array.sbatch)");
        assert_eq!(b, "sbatch --dependency=afterany:$ARRAY /x/summary.sbatch");
    }

    #[test]
    fn shell_quoting_survives_quotes_and_spaces() {
        assert_eq!(shell_quote("plain/path.ron"), "plain/path.ron");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(
            shell_quote("output.frames.trigger=Periodic(period: 100)"),
            "'output.frames.trigger=Periodic(period: 100)'"
        );
    }
}
