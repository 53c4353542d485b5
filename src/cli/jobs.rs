//! A Slurm job from the command line's arguments, and its submission: shared by a sweep's job
//! array and a boundary search's rounds.

use anyhow::{Context, Result};

use crate::{SlurmArgs, default_out};

/// The job of `tissue-ecs slurm` as its arguments give it: the scene as the tasks pass it (a
/// shipped scene's name, else the absolute file), the absolute output directory, the name
/// (default `tissue-<scene name>`, `tissue-<fallback>` without one), `points` tasks, or the ids
/// `tasks`.
pub fn slurm_job(
    a: &SlurmArgs,
    shipped: Option<&tissue_ecs::shipped::ShippedScene>,
    points: usize,
    tasks: Option<Vec<usize>>,
    fallback: &str,
) -> Result<tissue_ecs::slurm::SlurmJob> {
    anyhow::ensure!(a.cpus_per_task >= 1, "--cpus-per-task must be at least 1");
    let cwd = std::env::current_dir().context("the current directory")?;
    let scene = match shipped {
        Some(s) => s.name.to_string(),
        None => std::fs::canonicalize(&a.scene)
            .unwrap_or_else(|_| cwd.join(&a.scene))
            .to_string_lossy()
            .into_owned(),
    };
    let stem = default_out(&a.scene)
        .file_name()
        .map_or_else(|| fallback.into(), |s| s.to_string_lossy().into_owned());
    Ok(tissue_ecs::slurm::SlurmJob {
        binary: std::env::current_exe().context("the path of this program")?,
        scene,
        sets: a.sets.clone(),
        out: cwd.join(a.out.clone().unwrap_or_else(|| default_out(&a.scene))),
        points,
        name: a.name.clone().unwrap_or_else(|| format!("tissue-{stem}")),
        time: a.time.clone(),
        cpus_per_task: a.cpus_per_task,
        partition: a.partition.clone(),
        max_parallel: a.max_parallel,
        signal_lead: a.signal_lead,
        tasks,
    })
}

/// `sbatch --parsable ARGS`: the job id it prints.
pub fn sbatch(args: &[&std::ffi::OsStr]) -> Result<String> {
    let o = std::process::Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .context("cannot run sbatch (is Slurm's client on the PATH?)")?;
    anyhow::ensure!(
        o.status.success(),
        "sbatch failed: {}",
        String::from_utf8_lossy(&o.stderr).trim()
    );
    let id = String::from_utf8_lossy(&o.stdout);
    Ok(id.trim().split(';').next().unwrap_or("").to_string())
}
