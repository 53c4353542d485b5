//! The `tissue-ecs` command line: `scene` runs a scene, `check` validates one.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

mod cli;

use cli::bench::{BenchArgs, bench};
use cli::sweep::{run_sweep, slurm};

use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sim::{Existing, OpenOptions, Progress, RunMeta, Simulation, Status};

#[derive(Parser)]
#[command(
    name = "tissue-ecs",
    version,
    about = "Bead-spring simulations of active tissue monolayers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene (RON) and write its tables (Parquet) into a run directory.
    Scene(SceneArgs),
    /// Validate a scene without running it and print its derived quantities.
    Check(CheckArgs),
    /// Continue a killed or interrupted run from its newest intact checkpoint.
    Resume(ResumeArgs),
    /// Measure throughput on a paper-density tissue of a given size (bead-steps/s, memory).
    Bench(BenchArgs),
    /// Analyse a run's tables: MSD, D_eff, phase, shapes, contacts, T1, Voronoi, psi6, mobility.
    ///
    /// Every setting not given is the one of the scene's `analysis` section, as the run's
    /// manifest records it, so a run is analysed again as its in-run analysis did; the defaults
    /// below apply where the scene has none.
    Analyze(AnalyzeArgs),
    /// Draw a frame of a run as a PNG: cells coloured by tension, shape, mobility or Z.
    Render(RenderArgs),
    /// Write a run's frames for ParaView or OVITO: VTK XML PolyData and .pvd time series.
    Export(ExportArgs),
    /// List the shipped scenes (`scenes show NAME` prints one, to copy and edit).
    Scenes(ScenesArgs),
    /// Write (and with --submit, submit) the Slurm job array of a sweep and its summary job.
    Slurm(SlurmArgs),
}

#[derive(Args)]
struct SlurmArgs {
    /// The sweep scene file, or the name of a shipped sweep scene.
    scene: PathBuf,
    /// The sweep's output directory (default: runs/<scene name>); scripts go to OUT/slurm/.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override a scene field in every task, as for `scene`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    sets: Vec<String>,
    /// Time limit of each task (sbatch --time).
    #[arg(long, default_value = "24:00:00")]
    time: String,
    /// CPUs (worker threads) of each task.
    #[arg(long, default_value_t = 1)]
    cpus_per_task: u32,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// At most this many tasks running at once.
    #[arg(long)]
    max_parallel: Option<u32>,
    /// Seconds before the time limit at which a task checkpoints and stops (sbatch --signal).
    #[arg(long, default_value_t = 120)]
    signal_lead: u32,
    /// Job name (default: tissue-<scene name>).
    #[arg(long)]
    name: Option<String>,
    /// Submit the two jobs with sbatch instead of printing the commands.
    #[arg(long)]
    submit: bool,
    /// Boundary searches: take completed runs into the search first, as for `scene`.
    #[arg(long, value_name = "DIR")]
    seed_from: Vec<PathBuf>,
}

#[derive(Args)]
struct ScenesArgs {
    #[command(subcommand)]
    action: Option<ScenesAction>,
}

#[derive(Subcommand)]
enum ScenesAction {
    /// Print a shipped scene's RON text (redirect it into a file to edit it).
    Show {
        /// The scene's name (with or without `.ron`).
        name: String,
    },
}

#[derive(Args)]
struct RenderArgs {
    /// The run directory (finished or killed).
    dir: PathBuf,
    /// The frame's step (default: the last frame).
    #[arg(long)]
    step: Option<i64>,
    /// What colours the cells (tension colours the bonds).
    #[arg(long, value_enum, default_value = "shape")]
    color: tissue_ecs::render::ColorBy,
    /// The PNG to write (default: RUN_DIR/render/<step>-<color>.png).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Image width in pixels.
    #[arg(long, default_value_t = 1000)]
    size: u32,
    /// Draw the centre trajectories from --from to the frame.
    #[arg(long)]
    trajectories: bool,
    /// Draw the displacement field from --from to the frame as arrows.
    #[arg(long)]
    arrows: bool,
    /// Start of the window for mobility, trajectories and arrows (default: the first sample);
    /// with --movie, also the first frame.
    #[arg(long)]
    from: Option<i64>,
    /// Mark the rosettes (five or more cells at a junction): cells outlined, points circled.
    #[arg(long)]
    rosettes: bool,
    /// Render frames into an animated file instead: FILE.gif (written here) or FILE.mp4 (and
    /// .mkv, .mov, .webm, .avi; through ffmpeg), one colour bar for the whole movie.
    #[arg(long, value_name = "FILE", conflicts_with = "step")]
    movie: Option<PathBuf>,
    /// With --movie: the last frame (default: the last of the run).
    #[arg(long, requires = "movie")]
    to: Option<i64>,
    /// With --movie: every k-th frame.
    #[arg(long, default_value_t = 1, requires = "movie")]
    every: usize,
    /// With --movie: frames per second.
    #[arg(long, default_value_t = 10, requires = "movie")]
    fps: u32,
}

#[derive(Args)]
struct ExportArgs {
    /// The run directory (finished or killed).
    dir: PathBuf,
    /// The directory to write (must not exist): cells.pvd, bonds.pvd and frames/*.vtp.
    #[arg(long, value_name = "DIR")]
    vtk: PathBuf,
    /// The first step exported (default: the first frame).
    #[arg(long)]
    from: Option<i64>,
    /// The last step exported (default: the last frame).
    #[arg(long)]
    to: Option<i64>,
    /// Every k-th frame of the range.
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// Add the periodic copies of the cells that cross the box's edge (marked `image` > 0).
    #[arg(long)]
    images: bool,
}

#[derive(Args)]
struct AnalyzeArgs {
    /// The run directory (finished or killed).
    dir: PathBuf,
    /// Reference step t0 (default: the scene's `analysis.from`, else 1e5 steps into the last
    /// active stage).
    #[arg(long)]
    from: Option<i64>,
    /// Last step used (default: the scene's `analysis.to`, else the last sample).
    #[arg(long)]
    to: Option<i64>,
    /// D_eff above which the tissue is called fluid (default: the scene's, else 0.001).
    #[arg(long)]
    fluid_threshold: Option<f64>,
    /// Which D_eff decides the phase: the paper's estimator (slope of the MSD from t0 over lags
    /// 5e6-1e7 iterations; the ratio where the run is shorter), the ratio MSD / (4 D0 dt) or the
    /// time-averaged MSD's slope (default: the scene's, else paper).
    #[arg(long, value_enum)]
    phase_rule: Option<tissue_ecs::analysis::pipeline::PhaseRule>,
    /// Analyses to run (repeat the flag; default: all, whatever the scene chose).
    #[arg(long, value_enum)]
    probe: Vec<tissue_ecs::analysis::pipeline::ProbeKind>,
    /// Frames a contact change must persist to count for T1 events (default: the scene's,
    /// else 3).
    #[arg(long, value_parser = clap::value_parser!(usize))]
    t1_persist: Option<usize>,
    /// Lag of the displacement distributions, in steps (default: the scene's, else dt*, the
    /// alpha2 peak).
    #[arg(long)]
    displacement_lag: Option<i64>,
    /// Where the tables go (default: RUN_DIR/analysis, replaced).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args)]
struct ResumeArgs {
    /// The run directory.
    dir: PathBuf,
    /// Take over the run's lock when it is held from another host whose process is gone.
    #[arg(long)]
    break_lock: bool,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Args)]
struct SceneArgs {
    /// The scene file, or the name of a shipped scene (`tissue-ecs scenes` lists them).
    file: PathBuf,
    /// Take over a run's lock when it is held from another host whose process is gone.
    #[arg(long)]
    break_lock: bool,
    /// Run directory (default: runs/<scene name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override a scene field, e.g. `--set params.k_adh=30 --set stages[1].steps=1000`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    sets: Vec<String>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Replace a run already in the output directory (a sweep: re-run completed runs too).
    #[arg(long)]
    overwrite: bool,
    /// Sweep scenes: run only the run with this index (see --list-points), e.g. from a job array.
    #[arg(long)]
    point: Option<usize>,
    /// Sweep scenes: list the runs (index, directory, parameters, status) and exit.
    #[arg(long)]
    list_points: bool,
    /// Sweep scenes: write OUT/summary from the runs as they are, run nothing; fails when a run
    /// is not completed (the summary job of `tissue-ecs slurm`).
    #[arg(long, conflicts_with_all = ["point", "list_points", "overwrite"])]
    summarize: bool,
    /// Boundary searches: before the first round, take the completed runs of the same scene
    /// under this directory (a sweep's or a run's) into the search, one run per seed.
    #[arg(long, value_name = "DIR")]
    seed_from: Vec<PathBuf>,
}

#[derive(Args)]
struct CheckArgs {
    /// The scene file, or the name of a shipped scene.
    file: PathBuf,
    /// Override a scene field, as for `scene`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    sets: Vec<String>,
}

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
    let all = || std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let threads = threads.unwrap_or_else(all);
    anyhow::ensure!(threads >= 1, "--threads must be at least 1");
    Ok(threads)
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

fn run_scene(a: &SceneArgs) -> Result<ExitCode> {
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
        return cli::boundary::run_boundary(a, &scene);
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

fn resume(a: &ResumeArgs) -> Result<ExitCode> {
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
fn drive(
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

fn analyze(a: &AnalyzeArgs) -> Result<ExitCode> {
    let config = tissue_ecs::analysis::run::Reanalysis {
        from: a.from,
        to: a.to,
        probes: a.probe.clone(),
        fluid_threshold: a.fluid_threshold,
        phase_rule: a.phase_rule,
        t1_persist: a.t1_persist,
        displacement_lag: a.displacement_lag,
    }
    .config(&a.dir)?;
    let s = tissue_ecs::analysis::run::analyze(&a.dir, config, a.out.clone())?;
    println!("{}: {s}", a.dir.display());
    Ok(ExitCode::SUCCESS)
}

fn export(a: &ExportArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let bar = terminal_bar(0, "{pos} frames written");
    let opts = tissue_ecs::export::VtkOptions {
        from: a.from,
        to: a.to,
        every: a.every,
        images: a.images,
    };
    let report = tissue_ecs::export::export_vtk(&a.dir, &opts, &a.vtk, &mut |done| {
        if let Some(bar) = &bar {
            bar.set_position(done as u64);
        }
    })?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    if let Some(status) = &report.unfinished {
        eprintln!(
            "warning: {} is not completed (status {status}); its frames are exported as far as they were written",
            a.dir.display()
        );
    }
    println!(
        "{}: {} frames (steps {} - {}), {:.1} MB in {:.1} s; open cells.pvd (and bonds.pvd) in ParaView",
        a.vtk.display(),
        report.frames,
        report.steps.0,
        report.steps.1,
        report.bytes as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

fn render(a: &RenderArgs) -> Result<ExitCode> {
    let opts = tissue_ecs::render::RenderOptions {
        step: a.step,
        color: a.color,
        size: a.size,
        trajectories: a.trajectories,
        arrows: a.arrows,
        from: a.from,
        rosettes: a.rosettes,
    };
    if let Some(file) = &a.movie {
        anyhow::ensure!(a.every >= 1, "--every must be at least 1");
        let started = Instant::now();
        let bar = terminal_bar(0, "{pos}/{len} frames");
        let m = tissue_ecs::render::MovieOptions {
            from: a.from,
            to: a.to,
            every: a.every,
            fps: a.fps,
        };
        let report = tissue_ecs::render::movie(&a.dir, &opts, &m, file, &mut |done, total| {
            if let Some(bar) = &bar {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            }
        })?;
        if let Some(bar) = &bar {
            bar.finish_and_clear();
        }
        let bytes = std::fs::metadata(file).map_or(0, |m| m.len());
        println!(
            "{}: {} frames of {}x{} ({}), {:.1} MB in {:.1} s",
            file.display(),
            report.frames,
            report.size.0,
            report.size.1,
            report.encoder,
            bytes as f64 / 1e6,
            started.elapsed().as_secs_f64()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| tissue_ecs::render::default_output(&a.dir, a.step, a.color));
    let step = tissue_ecs::render::render(&a.dir, &opts, &out)?;
    println!("step {step}: {}", out.display());
    Ok(ExitCode::SUCCESS)
}
