//! The `tissue-ecs` command line: `scene` runs a scene, `check` validates one.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

mod cli;

use cli::args::{CheckArgs, Cli, Command, ScenesAction, ScenesArgs};
pub(crate) use cli::args::{SceneArgs, SlurmArgs};
use cli::bench::bench;
use cli::run::{resume, run_scene};
use cli::sweep::slurm;
use cli::tools::{analyze, export, render};

use tissue_ecs::scene::LoadedScene;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Scene(a) => run_scene(&a),
        Command::Check(a) => check(&a),
        Command::Resume(a) => resume(&a),
        Command::Bench(a) => bench(&a),
        Command::Analyze(a) => analyze(&a),
        Command::Render(a) => render(&a),
        Command::Export(a) => export(&a),
        Command::Scenes(a) => scenes(&a),
        Command::Slurm(a) => slurm(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, each cause left out when a message before it already says it.
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let s = cause.to_string();
        if !text.contains(&s) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&s);
        }
    }
    text
}

/// A progress bar on a terminal (`None` elsewhere: the callers log lines instead);
/// `counts` is the part of the template between the bar and the ETA.
fn terminal_bar(total: u64, counts: &str) -> Option<ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{{spinner}} [{{elapsed_precise}}] {{bar:40}} {counts}, ETA {{eta}}"
            ))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar
    })
}

/// Loads the scene an argument names and says so when it is a shipped one.
fn load_scene(file: &Path, sets: &[String]) -> Result<LoadedScene> {
    let (scene, shipped) = LoadedScene::load(file, sets)?;
    if let Some(s) = shipped {
        eprintln!(
            "using the shipped scene `{}` (no file {} here; `tissue-ecs scenes show {}` prints it)",
            s.name,
            file.display(),
            s.name
        );
    }
    Ok(scene)
}

fn scenes(a: &ScenesArgs) -> Result<ExitCode> {
    use std::io::Write;
    use tissue_ecs::shipped;
    let mut stdout = std::io::stdout().lock();
    match &a.action {
        None => {
            let width = shipped::SCENES
                .iter()
                .map(|s| s.name.len())
                .max()
                .unwrap_or(0);
            for s in shipped::SCENES {
                let _ = writeln!(stdout, "{:<width$}  {}", s.name, s.description());
            }
            let _ = writeln!(
                stdout,
                "\nrun one with `tissue-ecs scene NAME`; `tissue-ecs scenes show NAME > NAME.ron` to edit it"
            );
        }
        Some(ScenesAction::Show { name }) => {
            let s = shipped::find(name).with_context(|| {
                format!("no shipped scene `{name}` (shipped: {})", shipped::names())
            })?;
            let _ = stdout.write_all(s.text.as_bytes());
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn check(a: &CheckArgs) -> Result<ExitCode> {
    let scene = load_scene(&a.file, &a.sets)?;
    let report = tissue_ecs::check::report(&scene);
    print!("{}", report.text);
    if report.unstable {
        eprintln!(
            "error: {}: the scene is numerically unstable (see ERROR above)",
            a.file.display()
        );
        return Ok(ExitCode::FAILURE);
    }
    println!("ok: {} is valid", a.file.display());
    Ok(ExitCode::SUCCESS)
}

fn default_out(file: &Path) -> PathBuf {
    let stem = file
        .file_stem()
        .map_or_else(|| "run".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from("runs").join(stem)
}

/// `--threads`, all cores by default.
fn thread_count(threads: Option<usize>) -> Result<usize> {
    Ok(tissue_ecs::sim::thread_count(threads)?)
}

fn worker_pool(threads: Option<usize>) -> Result<(rayon::ThreadPool, usize)> {
    Ok(tissue_ecs::sim::worker_pool(threads)?)
}

/// SIGINT and SIGTERM set this flag; the run stops at the end of the step, checkpointed.
fn stop_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag))
            .context("cannot install the signal handlers")?;
    }
    Ok(flag)
}
