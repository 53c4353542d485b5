//! Sweeps from the command line: running a sweep scene's runs with one progress bar and its
//! status, and writing (and submitting) its Slurm job array.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use tissue_ecs::manifest::RunStatus;
use tissue_ecs::scene::LoadedScene;

use crate::{SceneArgs, SlurmArgs, default_out, stop_flag, terminal_bar, thread_count};

/// The scene of every run of a sweep, each validated; the error names the run.
fn point_scenes(
    base: &LoadedScene,
    sets: &[String],
    runs: &[tissue_ecs::sweep::SweepRun],
) -> Result<Vec<LoadedScene>> {
    runs.iter()
        .map(|r| {
            tissue_ecs::sweep::run_scene(base, sets, r)
                .with_context(|| format!("sweep run {} ({})", r.index, r.label()))
        })
        .collect()
}

/// `tissue-ecs slurm`: writes the sweep's job-array and summary scripts, and submits them with
/// `--submit`.
pub fn slurm(a: &SlurmArgs) -> Result<ExitCode> {
    use tissue_ecs::{slurm, sweep};
    let (scene, shipped) = LoadedScene::load(&a.scene, &a.sets)?;
    if scene.scene.boundary.is_some() {
        return crate::cli::boundary::slurm_boundary(a, &scene, shipped);
    }
    anyhow::ensure!(
        a.seed_from.is_empty(),
        "{}: --seed-from is for scenes with a `boundary` section",
        a.scene.display()
    );
    let spec = scene.scene.sweep.clone().with_context(|| {
        format!(
            "{}: not a sweep (no `sweep` section); put `tissue-ecs scene {}` in an sbatch script of your own",
            a.scene.display(),
            a.scene.display()
        )
    })?;
    let runs = sweep::runs(&spec, scene.scene.seed).map_err(|m| anyhow::anyhow!("{m}"))?;
    point_scenes(&scene, &a.sets, &runs)?;
    let job = crate::cli::jobs::slurm_job(a, shipped, runs.len(), None, "sweep")?;
    let out = job.out.clone();
    let (array, summary) = job
        .write()
        .with_context(|| format!("cannot write the scripts into {}", job.dir().display()))?;
    eprintln!(
        "{} points -> {}; scripts {} and {}",
        runs.len(),
        out.display(),
        array.display(),
        summary.display()
    );
    if !a.submit {
        for line in slurm::sbatch_lines(&array, &summary) {
            println!("{line}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    let array_id = crate::cli::jobs::sbatch(&[array.as_os_str()])?;
    let dependency = format!("--dependency=afterany:{array_id}");
    let summary_id =
        crate::cli::jobs::sbatch(&[std::ffi::OsStr::new(&dependency), summary.as_os_str()])?;
    println!("array job {array_id} ({} tasks)", runs.len());
    println!("summary job {summary_id} (after the array)");
    Ok(ExitCode::SUCCESS)
}

/// Runs (or lists) the runs of a sweep scene, several at once, with one progress bar.
pub fn run_sweep(a: &SceneArgs, base: &LoadedScene) -> Result<ExitCode> {
    use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
    use tissue_ecs::sweep;
    let spec = base.scene.sweep.clone().context("not a sweep")?;
    let out = a.out.clone().unwrap_or_else(|| default_out(&a.file));
    let runs = sweep::runs(&spec, base.scene.seed).map_err(|m| anyhow::anyhow!("{m}"))?;
    if a.list_points {
        use std::io::Write;
        let mut stdout = std::io::stdout().lock();
        for r in &runs {
            // A closed pipe (`| head`) ends the listing quietly.
            let _ = writeln!(
                stdout,
                "{}\t{}\t{}\tseed={}\t{}",
                r.index,
                out.join(&r.dir).display(),
                r.label(),
                r.seed,
                RunStatus::of(&out.join(&r.dir))
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    if a.summarize {
        let summary = sweep::write_summary(&out, &runs)?;
        // By name, so that the line reads the same whatever the enum's order.
        let mut counts = std::collections::BTreeMap::<&str, usize>::new();
        for r in &runs {
            *counts
                .entry(RunStatus::of(&out.join(&r.dir)).as_str())
                .or_default() += 1;
        }
        let list: Vec<String> = counts.iter().map(|(s, n)| format!("{n} {s}")).collect();
        eprintln!(
            "summary of {} run(s) ({}): {}",
            runs.len(),
            list.join(", "),
            summary.display()
        );
        let done = counts
            .get(RunStatus::Completed.as_str())
            .copied()
            .unwrap_or(0);
        if done < runs.len() {
            eprintln!(
                "error: {} run(s) not completed; run the sweep again (or resubmit its array) to finish them",
                runs.len() - done
            );
            return Ok(ExitCode::FAILURE);
        }
        return Ok(ExitCode::SUCCESS);
    }
    // Every run's scene is built (and validated) before anything runs.
    let scenes = point_scenes(base, &a.sets, &runs)?;
    let chosen: Vec<usize> = match a.point {
        Some(k) => {
            anyhow::ensure!(
                k < runs.len(),
                "--point {k}: the sweep has {} runs (0 to {})",
                runs.len(),
                runs.len() - 1
            );
            vec![k]
        }
        None => (0..runs.len()).collect(),
    };
    let (todo, done): (Vec<usize>, Vec<usize>) = chosen.into_iter().partition(|&k| {
        a.overwrite || RunStatus::of(&out.join(&runs[k].dir)) != RunStatus::Completed
    });
    if !done.is_empty() {
        eprintln!(
            "{}: skipping {} run(s) already completed (--overwrite re-runs them)",
            out.display(),
            done.len()
        );
    }
    let threads = thread_count(a.threads)?;
    let (workers, per_run) = sweep::runner::shares(threads, todo.len());
    let steps_per_run: u64 = base.scene.stages.iter().map(|s| s.steps()).sum();
    let total = steps_per_run * todo.len() as u64;
    eprintln!(
        "sweep {} -> {}: {} run(s) to do, {workers} at a time x {per_run} thread(s)",
        a.file.display(),
        out.display(),
        todo.len()
    );
    let stop = stop_flag()?;
    let progress = AtomicU64::new(0);
    let bar = terminal_bar(total, "{pos}/{len} steps of all runs, {msg}");
    let started = Instant::now();
    let failures = std::sync::Mutex::new(Vec::<String>::new());
    let finished = AtomicUsize::new(0);
    let options = sweep::runner::RunOptions {
        threads,
        overwrite: a.overwrite,
        break_lock: a.break_lock,
        command_line: std::env::args().collect(),
    };
    let advanced = |steps: u64| {
        let at = progress.fetch_add(steps, Ordering::Relaxed) + steps;
        if let Some(bar) = &bar {
            bar.set_position(at);
            let done = finished.load(Ordering::Relaxed);
            bar.set_message(format!("{done} of {} runs done", todo.len()));
        }
    };
    let report = |r: &sweep::SweepRun, outcome: &sweep::runner::Outcome| {
        let line = format!("run {} ({}) {outcome}", r.index, r.label());
        if outcome.is_failure()
            && let Ok(mut f) = failures.lock()
        {
            f.push(format!("run {} ({}): {outcome}", r.index, r.label()));
        }
        let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
        let msg = format!("{line} [{n}/{}]", todo.len());
        match &bar {
            Some(bar) => bar.println(msg),
            None => eprintln!("{msg}; {:.0} s elapsed", started.elapsed().as_secs_f64()),
        }
    };
    sweep::runner::execute(
        (&runs, &scenes),
        &todo,
        &out,
        &options,
        &stop,
        &advanced,
        &report,
    );
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let failures = failures.into_inner().unwrap_or_default();
    if stop.load(Ordering::Relaxed) {
        eprintln!(
            "interrupted: the finished runs are kept; run the same command again to do the rest"
        );
        return Ok(ExitCode::from(130));
    }
    if a.point.is_none() {
        let summary = sweep::write_summary(&out, &runs)?;
        eprintln!(
            "sweep done in {:.1} s: {} run(s), summary {}",
            started.elapsed().as_secs_f64(),
            runs.len(),
            summary.display()
        );
    }
    for f in &failures {
        eprintln!("error: {f}");
    }
    Ok(if failures.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
