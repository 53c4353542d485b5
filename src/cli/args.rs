//! The command line's arguments, as clap parses them.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::cli::bench::BenchArgs;

#[derive(Parser)]
#[command(
    name = "tissue-ecs",
    version,
    about = "Bead-spring simulations of active tissue monolayers"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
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
pub(crate) struct SlurmArgs {
    /// The sweep scene file, or the name of a shipped sweep scene.
    pub(crate) scene: PathBuf,
    /// The sweep's output directory (default: runs/<scene name>); scripts go to OUT/slurm/.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Override a scene field in every task, as for `scene`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub(crate) sets: Vec<String>,
    /// Time limit of each task (sbatch --time).
    #[arg(long, default_value = "24:00:00")]
    pub(crate) time: String,
    /// CPUs (worker threads) of each task.
    #[arg(long, default_value_t = 1)]
    pub(crate) cpus_per_task: u32,
    /// Slurm partition.
    #[arg(long)]
    pub(crate) partition: Option<String>,
    /// At most this many tasks running at once.
    #[arg(long)]
    pub(crate) max_parallel: Option<u32>,
    /// Seconds before the time limit at which a task checkpoints and stops (sbatch --signal).
    #[arg(long, default_value_t = 120)]
    pub(crate) signal_lead: u32,
    /// Job name (default: tissue-<scene name>).
    #[arg(long)]
    pub(crate) name: Option<String>,
    /// Submit the two jobs with sbatch instead of printing the commands.
    #[arg(long)]
    pub(crate) submit: bool,
    /// Boundary searches: take completed runs into the search first, as for `scene`.
    #[arg(long, value_name = "DIR")]
    pub(crate) seed_from: Vec<PathBuf>,
}

#[derive(Args)]
pub(crate) struct ScenesArgs {
    #[command(subcommand)]
    pub(crate) action: Option<ScenesAction>,
}

#[derive(Subcommand)]
pub(crate) enum ScenesAction {
    /// Print a shipped scene's RON text (redirect it into a file to edit it).
    Show {
        /// The scene's name (with or without `.ron`).
        name: String,
    },
}

#[derive(Args)]
pub(crate) struct RenderArgs {
    /// The run directory (finished or killed).
    pub(crate) dir: PathBuf,
    /// The frame's step (default: the last frame).
    #[arg(long)]
    pub(crate) step: Option<i64>,
    /// What colours the cells (tension colours the bonds).
    #[arg(long, value_enum, default_value = "shape")]
    pub(crate) color: tissue_ecs::render::ColorBy,
    /// The PNG to write (default: RUN_DIR/render/<step>-<color>.png).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Image width in pixels.
    #[arg(long, default_value_t = 1000)]
    pub(crate) size: u32,
    /// Draw the centre trajectories from --from to the frame.
    #[arg(long)]
    pub(crate) trajectories: bool,
    /// Draw the displacement field from --from to the frame as arrows.
    #[arg(long)]
    pub(crate) arrows: bool,
    /// Start of the window for mobility, trajectories and arrows (default: the first sample);
    /// with --movie, also the first frame.
    #[arg(long)]
    pub(crate) from: Option<i64>,
    /// Mark the rosettes (five or more cells at a junction): cells outlined, points circled.
    #[arg(long)]
    pub(crate) rosettes: bool,
    /// Render frames into an animated file instead: FILE.gif (written here) or FILE.mp4 (and
    /// .mkv, .mov, .webm, .avi; through ffmpeg), one colour bar for the whole movie.
    #[arg(long, value_name = "FILE", conflicts_with = "step")]
    pub(crate) movie: Option<PathBuf>,
    /// With --movie: the last frame (default: the last of the run).
    #[arg(long, requires = "movie")]
    pub(crate) to: Option<i64>,
    /// With --movie: every k-th frame.
    #[arg(long, default_value_t = 1, requires = "movie")]
    pub(crate) every: usize,
    /// With --movie: frames per second.
    #[arg(long, default_value_t = 10, requires = "movie")]
    pub(crate) fps: u32,
}

#[derive(Args)]
pub(crate) struct ExportArgs {
    /// The run directory (finished or killed).
    pub(crate) dir: PathBuf,
    /// The directory to write (must not exist): cells.pvd, bonds.pvd and frames/*.vtp.
    #[arg(long, value_name = "DIR")]
    pub(crate) vtk: PathBuf,
    /// The first step exported (default: the first frame).
    #[arg(long)]
    pub(crate) from: Option<i64>,
    /// The last step exported (default: the last frame).
    #[arg(long)]
    pub(crate) to: Option<i64>,
    /// Every k-th frame of the range.
    #[arg(long, default_value_t = 1)]
    pub(crate) every: usize,
    /// Add the periodic copies of the cells that cross the box's edge (marked `image` > 0).
    #[arg(long)]
    pub(crate) images: bool,
}

#[derive(Args)]
pub(crate) struct AnalyzeArgs {
    /// The run directory (finished or killed).
    pub(crate) dir: PathBuf,
    /// Reference step t0 (default: the scene's `analysis.from`, else 1e5 steps into the last
    /// active stage).
    #[arg(long)]
    pub(crate) from: Option<i64>,
    /// Last step used (default: the scene's `analysis.to`, else the last sample).
    #[arg(long)]
    pub(crate) to: Option<i64>,
    /// D_eff above which the tissue is called fluid (default: the scene's, else 0.001).
    #[arg(long)]
    pub(crate) fluid_threshold: Option<f64>,
    /// Which D_eff decides the phase: the paper's estimator (slope of the MSD from t0 over lags
    /// 5e6-1e7 iterations; the ratio where the run is shorter), the ratio MSD / (4 D0 dt) or the
    /// time-averaged MSD's slope (default: the scene's, else paper).
    #[arg(long, value_enum)]
    pub(crate) phase_rule: Option<tissue_ecs::analysis::pipeline::PhaseRule>,
    /// Analyses to run (repeat the flag; default: all, whatever the scene chose).
    #[arg(long, value_enum)]
    pub(crate) probe: Vec<tissue_ecs::analysis::pipeline::ProbeKind>,
    /// Frames a contact change must persist to count for T1 events (default: the scene's,
    /// else 3).
    #[arg(long, value_parser = clap::value_parser!(usize))]
    pub(crate) t1_persist: Option<usize>,
    /// Lag of the displacement distributions, in steps (default: the scene's, else dt*, the
    /// alpha2 peak).
    #[arg(long)]
    pub(crate) displacement_lag: Option<i64>,
    /// Where the tables go (default: RUN_DIR/analysis, replaced).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
}

#[derive(Args)]
pub(crate) struct ResumeArgs {
    /// The run directory.
    pub(crate) dir: PathBuf,
    /// Take over the run's lock when it is held from another host whose process is gone.
    #[arg(long)]
    pub(crate) break_lock: bool,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub(crate) threads: Option<usize>,
}

#[derive(Args)]
pub(crate) struct SceneArgs {
    /// The scene file, or the name of a shipped scene (`tissue-ecs scenes` lists them).
    pub(crate) file: PathBuf,
    /// Take over a run's lock when it is held from another host whose process is gone.
    #[arg(long)]
    pub(crate) break_lock: bool,
    /// Run directory (default: runs/<scene name>).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Override a scene field, e.g. `--set params.k_adh=30 --set stages[1].steps=1000`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub(crate) sets: Vec<String>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// Replace a run already in the output directory (a sweep: re-run completed runs too).
    #[arg(long)]
    pub(crate) overwrite: bool,
    /// Sweep scenes: run only the run with this index (see --list-points), e.g. from a job array.
    #[arg(long)]
    pub(crate) point: Option<usize>,
    /// Sweep scenes: list the runs (index, directory, parameters, status) and exit.
    #[arg(long)]
    pub(crate) list_points: bool,
    /// Sweep scenes: write OUT/summary from the runs as they are, run nothing; fails when a run
    /// is not completed (the summary job of `tissue-ecs slurm`).
    #[arg(long, conflicts_with_all = ["point", "list_points", "overwrite"])]
    pub(crate) summarize: bool,
    /// Boundary searches: before the first round, take the completed runs of the same scene
    /// under this directory (a sweep's or a run's) into the search, one run per seed.
    #[arg(long, value_name = "DIR")]
    pub(crate) seed_from: Vec<PathBuf>,
}

#[derive(Args)]
pub(crate) struct CheckArgs {
    /// The scene file, or the name of a shipped scene.
    pub(crate) file: PathBuf,
    /// Override a scene field, as for `scene`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub(crate) sets: Vec<String>,
}
