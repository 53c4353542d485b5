//! Boundary searches from the command line: rounds of runs on all cores with one progress bar
//! per round, the interval printed after each round.

use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Result;
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sweep::search::{self, Ended, Hooks};

use crate::{SceneArgs, default_out, stop_flag, terminal_bar, thread_count};

/// Runs (or continues) the boundary search of a scene into `--out`.
pub fn run_boundary(a: &SceneArgs, base: &LoadedScene) -> Result<ExitCode> {
    anyhow::ensure!(
        a.point.is_none() && !a.list_points && !a.summarize,
        "{}: --point, --list-points and --summarize are for sweeps; a boundary search chooses its own runs",
        a.file.display()
    );
    let out = a.out.clone().unwrap_or_else(|| default_out(&a.file));
    let threads = thread_count(a.threads)?;
    let stop = stop_flag()?;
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
            let level = base.scene.boundary.as_ref().map_or(0.9, |b| b.level);
            let mut failed = false;
            for c in &crossings {
                let at = c.line.map_or(String::new(), |v| format!("at {v}: "));
                let status = c.status.as_deref().unwrap_or("unfinished");
                failed |= status == "failed";
                eprintln!(
                    "{at}{status}: {}{}",
                    search::describe(c.answer.as_ref(), level),
                    c.reason
                        .as_ref()
                        .map_or(String::new(), |r| format!(" ({r})"))
                );
            }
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
