//! Boundary searches from the command line: rounds of runs on all cores with one progress bar
//! per round, the interval printed after each round.

use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Result;
use tissue_ecs::manifest::RunStatus;
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sweep::search::{self, Ended, Hooks};

use crate::{SceneArgs, SlurmArgs, default_out, stop_flag, terminal_bar, thread_count};

/// Runs (or continues) the boundary search of a scene into `--out`.
pub fn run_boundary(a: &SceneArgs, base: &LoadedScene) -> Result<ExitCode> {
    anyhow::ensure!(
        !a.list_points && !a.summarize,
        "{}: --list-points and --summarize are for sweeps; a boundary search chooses its own runs (its tables are OUT/boundary/)",
        a.file.display()
    );
    let out = a.out.clone().unwrap_or_else(|| default_out(&a.file));
    let threads = thread_count(a.threads)?;
    let stop = stop_flag()?;
    take_runs(base, &a.sets, &out, &a.seed_from)?;
    let started = Instant::now();
    eprintln!(
        "boundary search {} -> {} on {threads} thread(s)",
        a.file.display(),
        out.display()
    );
    let bar = std::sync::Mutex::new(None::<indicatif::ProgressBar>);
    let progress = AtomicU64::new(0);
    let finished = AtomicUsize::new(0);
    let in_round = AtomicUsize::new(0);
    let print = |msg: &str| match bar.lock().ok().as_ref().and_then(|b| b.as_ref()) {
        Some(b) => b.println(msg),
        None => eprintln!("{msg}"),
    };
    let advanced = |steps: u64| {
        let at = progress.fetch_add(steps, Ordering::Relaxed) + steps;
        if let Ok(b) = bar.lock()
            && let Some(b) = b.as_ref()
        {
            b.set_position(at);
        }
    };
    let done = |r: &tissue_ecs::sweep::SweepRun, o: &tissue_ecs::sweep::runner::Outcome| {
        let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
        let label: Vec<String> = r
            .values
            .iter()
            .map(|(n, _, v)| format!("{n}={v:.5e}"))
            .collect();
        print(&format!(
            "run {} ({}) {o} [{n}/{}]; {:.0} s elapsed",
            r.index,
            label.join(" "),
            in_round.load(Ordering::Relaxed),
            started.elapsed().as_secs_f64()
        ));
    };
    let say = |msg: &str| print(msg);
    let round_started = |runs: usize, steps: u64| {
        progress.store(0, Ordering::Relaxed);
        finished.store(0, Ordering::Relaxed);
        in_round.store(runs, Ordering::Relaxed);
        if let Ok(mut b) = bar.lock() {
            if let Some(old) = b.take() {
                old.finish_and_clear();
            }
            *b = terminal_bar(
                steps * runs as u64,
                "{pos}/{len} steps of this round's runs",
            );
        }
    };
    let hooks = Hooks {
        advanced: &advanced,
        finished: &done,
        say: &say,
        round_started: &round_started,
    };
    let options = tissue_ecs::sweep::runner::RunOptions {
        threads,
        overwrite: false,
        break_lock: a.break_lock,
        command_line: std::env::args().collect(),
    };
    if let Some(k) = a.point {
        // One run of the search, as a Slurm array task runs it.
        let locked = search::run_one(base, &a.sets, &out, k, &options, &stop, &hooks)?;
        if stop.load(Ordering::Relaxed) {
            return Ok(ExitCode::from(130));
        }
        anyhow::ensure!(locked.is_empty(), "{}", locked.join("; "));
        let status = RunStatus::of(&out.join("runs").join(format!("run={k:04}")));
        return Ok(if status == RunStatus::Completed {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        });
    }
    let ended = search::run(base, &a.sets, &out, &options, &stop, &hooks);
    if let Ok(mut b) = bar.lock()
        && let Some(old) = b.take()
    {
        old.finish_and_clear();
    }
    match ended? {
        Ended::Interrupted => {
            eprintln!(
                "interrupted: every finished run is kept and the running ones checkpointed; run the same command again to go on"
            );
            Ok(ExitCode::from(130))
        }
        Ended::Done(crossings) => {
            print_crossings(base, &crossings);
            let failed = crossings
                .iter()
                .any(|c| c.status.as_deref() == Some("failed"));
            eprintln!(
                "tables: {}",
                out.join("boundary").join("crossings").display()
            );
            Ok(if failed {
                ExitCode::FAILURE
            } else {
                ExitCode::SUCCESS
            })
        }
    }
}

/// `--seed-from`: the completed runs taken into the search before its first round, and those
/// left out with why.
fn take_runs(
    base: &LoadedScene,
    sets: &[String],
    out: &std::path::Path,
    dirs: &[std::path::PathBuf],
) -> Result<()> {
    if dirs.is_empty() {
        return Ok(());
    }
    let got = tissue_ecs::sweep::import::import(base, sets, out, dirs)?;
    if got.already {
        eprintln!("--seed-from: these runs were taken in when the search began");
        return Ok(());
    }
    for (dir, why) in &got.left_out {
        eprintln!("--seed-from: left out {}: {why}", dir.display());
    }
    let axis = base.scene.boundary.as_ref().map_or("", |b| b.axis.as_str());
    eprintln!(
        "--seed-from: {} run(s) taken into the search at {axis} = {}",
        got.taken.len(),
        got.taken
            .iter()
            .map(|r| format!("{:.4e}", r.x))
            .collect::<Vec<_>>()
            .join(", ")
    );
    anyhow::ensure!(
        !got.taken.is_empty(),
        "--seed-from: no run under {} can be taken into this search (above: why each was left out)",
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// Each crossing's status, estimate and interval, and why it stopped, a line each.
fn print_crossings(scene: &LoadedScene, crossings: &[search::Crossing]) {
    let level = scene.scene.boundary.as_ref().map_or(0.9, |b| b.level);
    for c in crossings {
        let at = c.line.map_or(String::new(), |v| format!("at {v}: "));
        eprintln!(
            "{at}{}: {}{}",
            c.status.as_deref().unwrap_or("unfinished"),
            search::describe(c.answer.as_ref(), level),
            c.reason
                .as_ref()
                .map_or(String::new(), |r| format!(" ({r})"))
        );
    }
}

/// `tissue-ecs slurm SEARCH.ron`: plans the search's next round from its finished runs, writes
/// it as a job array (one task per run) and a planner job that runs this command again after
/// the array, and submits both with `--submit`; the chain ends when the search stops.
pub fn slurm_boundary(
    a: &SlurmArgs,
    scene: &LoadedScene,
    shipped: Option<&tissue_ecs::shipped::ShippedScene>,
) -> Result<ExitCode> {
    use anyhow::Context;
    use tissue_ecs::slurm;
    // The job's scene, output directory and name, before anything is planned.
    let mut job = crate::cli::jobs::slurm_job(a, shipped, 0, None, "search")?;
    let out = job.out.clone();
    take_runs(scene, &a.sets, &out, &a.seed_from)?;
    let batch = a.max_parallel.map_or(4, |k| k as usize);
    let next = search::plan(scene, &a.sets, &out, batch, &|m| eprintln!("{m}"))?;
    let runs = match next {
        search::Next::Done(crossings) => {
            print_crossings(scene, &crossings);
            println!(
                "search done; nothing to submit ({})",
                out.join("boundary").display()
            );
            return Ok(ExitCode::SUCCESS);
        }
        search::Next::Run(runs) => runs,
    };
    job.points = runs.len();
    job.tasks = Some(runs.iter().map(|r| r.index).collect());
    let dir = job.dir();
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("cannot write {}", dir.display()))?;
    let array = dir.join("array.sbatch");
    let planner = dir.join("planner.sbatch");
    std::fs::write(&array, job.array_script())
        .and_then(|()| std::fs::write(&planner, job.planner_script()))
        .with_context(|| format!("cannot write the scripts into {}", dir.display()))?;
    eprintln!(
        "{} run(s) of the search -> {}; scripts {} and {}",
        runs.len(),
        out.display(),
        array.display(),
        planner.display()
    );
    if !a.submit {
        for line in slurm::sbatch_lines(&array, &planner) {
            println!("{line}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    let array_id = crate::cli::jobs::sbatch(&[array.as_os_str()])?;
    let dependency = format!("--dependency=afterany:{array_id}");
    let planner_id =
        crate::cli::jobs::sbatch(&[std::ffi::OsStr::new(&dependency), planner.as_os_str()])?;
    println!("array job {array_id} ({} tasks)", runs.len());
    println!("planner job {planner_id} (after the array)");
    Ok(ExitCode::SUCCESS)
}
