//! Running one scene or resuming one run: the launch, the progress bar and the report.

use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;

use tissue_ecs::sim::{Existing, OpenOptions, Progress, RunMeta, Simulation, Status};

use crate::cli::args::{ResumeArgs, SceneArgs};
use crate::cli::sweep::run_sweep;
use crate::{default_out, load_scene, stop_flag, terminal_bar};

pub(crate) fn run_scene(a: &SceneArgs) -> Result<ExitCode> {
    let scene = load_scene(&a.file, &a.sets)?;
    anyhow::ensure!(
        a.seed_from.is_empty() || scene.scene.boundary.is_some(),
        "{}: --seed-from is for scenes with a `boundary` section",
        a.file.display()
    );
    if scene.scene.sweep.is_some() {
        return run_sweep(a, &scene);
    }
    if scene.scene.boundary.is_some() {
        return crate::cli::boundary::run_boundary(a, &scene);
    }
    anyhow::ensure!(
        a.point.is_none() && !a.list_points,
        "{}: --point and --list-points are for scenes with a `sweep`",
        a.file.display()
    );
    let out = a.out.clone().unwrap_or_else(|| default_out(&a.file));
    let existing = [Existing::Refuse, Existing::Replace][usize::from(a.overwrite)];
    let options = OpenOptions {
        existing,
        break_lock: a.break_lock,
    };
    let run = tissue_ecs::sim::launch(&scene, Some(&out), &options, a.threads)?;
    for w in &run.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(note) = run.sim.lock_note() {
        eprintln!("note: {note}");
    }
    eprintln!("running {} -> {}", scene.file.display(), out.display());
    drive(run.sim, &run.pool, run.threads, &out)
}

pub(crate) fn resume(a: &ResumeArgs) -> Result<ExitCode> {
    let dir = a.dir.display();
    anyhow::ensure!(
        a.dir.join("manifest.json").exists(),
        "{dir}: not a run directory (no manifest.json)"
    );
    if tissue_ecs::manifest::RunStatus::of(&a.dir) == tissue_ecs::manifest::RunStatus::Completed {
        eprintln!("{dir}: the run is complete; nothing to resume");
        return Ok(ExitCode::SUCCESS);
    }
    let run = tissue_ecs::sim::relaunch(&a.dir, a.break_lock, a.threads)?;
    if let Some(note) = run.sim.lock_note() {
        eprintln!("note: {note}");
    }
    for r in &run.refused {
        eprintln!("warning: checkpoint refused: {r}");
    }
    let step = run.sim.world.resource::<tissue_ecs::tissue::Clock>().step;
    eprintln!(
        "resuming {} from the checkpoint at step {step}",
        a.dir.display()
    );
    drive(run.sim, &run.pool, run.threads, &a.dir)
}

/// Runs a prepared simulation with progress, summary and signal handling.
pub(crate) fn drive(
    mut sim: Simulation,
    pool: &rayon::ThreadPool,
    threads: usize,
    out: &Path,
) -> Result<ExitCode> {
    sim.set_meta(RunMeta {
        command_line: std::env::args().collect(),
        threads,
    });
    sim.set_stop_flag(stop_flag()?);
    let total: u64 = sim.stages().iter().map(|s| s.steps()).sum();
    let beads = sim.world.resource::<tissue_ecs::tissue::Beads>().len();
    let cells = sim.world.resource::<tissue_ecs::tissue::Beads>().cells();
    eprintln!("  {cells} cells, {beads} beads, {total} steps, {threads} thread(s)");
    let first_step = sim.world.resource::<tissue_ecs::tissue::Clock>().step;
    let bar = terminal_bar(total, "{pos}/{len} steps, {msg}");
    if let Some(bar) = &bar {
        bar.set_position(first_step);
    }
    let started = Instant::now();
    let mut last_line = Instant::now();
    let mut observe = |p: &Progress| {
        let rate = (p.step - first_step) as f64 / started.elapsed().as_secs_f64().max(1e-9);
        if let Some(bar) = &bar {
            bar.set_message(format!(
                "stage {} ({}), {rate:.0} steps/s",
                p.stage, p.stage_name
            ));
            bar.set_position(p.step);
        } else if last_line.elapsed() >= Duration::from_secs(10) {
            last_line = Instant::now();
            let eta = (p.total - p.step) as f64 / rate.max(1e-9);
            eprintln!(
                "step {}/{} ({:.1}%) stage {} ({}): {:.0} steps/s, ETA {:.0} s",
                p.step,
                p.total,
                100.0 * p.step as f64 / p.total as f64,
                p.stage,
                p.stage_name,
                rate,
                eta
            );
        }
    };
    let report = pool.install(|| sim.run(&mut observe))?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    eprintln!(
        "{}: {} steps in {:.2} s, {:.3e} bead-steps/s ({} beads, {threads} thread(s), {} neighbour-list builds, {:.2} list entries per bead)",
        match report.status {
            Status::Completed => "completed",
            Status::Failed => "FAILED",
            Status::Interrupted => "interrupted",
        },
        report.steps,
        report.wall.as_secs_f64(),
        report.bead_steps_per_second(),
        report.beads,
        report.list_builds,
        report.list_entries_per_bead,
    );
    eprint!("{}", report.timing_table());
    for (name, parts, rows) in &report.tables {
        eprintln!("  {name}: {rows} rows in {parts} part(s)");
    }
    match &report.analysis {
        Some(Ok(summary)) => eprintln!("analysis: {summary}"),
        Some(Err(e)) => eprintln!("analysis: not completed: {e}"),
        None => {}
    }
    eprintln!("output: {}", out.display());
    match report.status {
        Status::Completed => Ok(ExitCode::SUCCESS),
        Status::Interrupted => {
            eprintln!(
                "interrupted at step {}: checkpoint written; continue with `tissue-ecs resume {}`",
                report.final_step,
                out.display()
            );
            Ok(ExitCode::from(130))
        }
        Status::Failed => {
            if let Some(f) = &report.fault {
                eprintln!(
                    "error: the run stopped at {f}; everything written before is in {} (manifest status `failed`)",
                    out.display()
                );
            }
            Ok(ExitCode::FAILURE)
        }
    }
}
