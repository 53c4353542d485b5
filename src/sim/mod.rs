//! The run driver: [`Simulation`] sets a scene's world up, steps it through the scene's
//! stages, and finishes it (tables, analysis, manifest) however the stepping ended.
//!
//! `build.rs` makes the world of a scene (cells, parameters, schedule, probes); `report.rs`
//! holds what a run reports.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;

use crate::analysis::run::AnalyzeError;
use crate::checkpoint;
use crate::init::InitError;
use crate::lock::{LockError, RunLock};
use crate::manifest::{BoxKind, Dimensionless, Manifest, RunStatus, StageRecord, TableRecord};
use crate::output::{OutputError, Tables};
use crate::scene::{LoadedScene, Stage};
use crate::schedule::{SampleOnly, SetTimers, StepSet};
use crate::systems::*;
use crate::tissue::*;

mod build;
pub mod launch;
mod report;

pub use build::WorldConfig;
pub use launch::{LaunchError, Launched, launch, relaunch, thread_count, worker_pool};
pub use report::{Progress, RunMeta, RunReport, Status};

/// Why a simulation could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The initial configuration failed.
    #[error(transparent)]
    Init(#[from] InitError),
    /// The output directory is unusable.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A run cannot be resumed.
    #[error("{0}: cannot resume: {1}")]
    Resume(PathBuf, String),
    /// The run directory already holds a run.
    #[error(
        "{0}: the directory already holds a run (manifest.json); choose another --out, pass --overwrite to replace it, or continue it with `tissue-ecs resume {0}`"
    )]
    Exists(PathBuf),
    /// The run in the directory completed (a sweep run finished by another process meanwhile).
    #[error("{0}: the run is already completed")]
    Completed(PathBuf),
    /// Another process writes the run directory.
    #[error(transparent)]
    Locked(#[from] Box<LockError>),
    /// The in-run analysis cannot start.
    #[error("analysis: {0}")]
    Analysis(#[source] crate::analysis::pipeline::PipelineError),
}

/// A ready-to-run simulation: the world, its step schedule and the protocol.
pub struct Simulation {
    /// The ECS world (components, state resources, workspace).
    pub world: World,
    schedule: Schedule,
    stages: Vec<Stage>,
    scene: Option<LoadedScene>,
    meta: RunMeta,
    started: Option<chrono::DateTime<chrono::Utc>>,
    /// The stepping under way when [`Self::run_to`] paused before the end.
    session: Option<Started>,
    stop: Option<Arc<std::sync::atomic::AtomicBool>>,
    resumes: Vec<u64>,
    /// CPU seconds of the invocations before this one that recorded theirs (a resumed run's).
    earlier_cpu_seconds: f64,
    /// Whether [`Self::finish`] ran.
    finished: bool,
    /// Held while the run writes its directory; released on drop.
    lock: Option<RunLock>,
    lock_note: Option<String>,
}

/// When and at which step the stepping started (for the report's rate and step count).
#[derive(Clone, Copy, Debug)]
struct Started {
    at: Instant,
    step: u64,
}

/// How the stepping ended; [`Simulation::finish`] turns it into the run's status.
#[derive(Clone, Debug)]
enum Ending {
    Completed,
    /// [`Simulation::run_to`] reached its step before the end of the stages.
    Paused,
    Interrupted,
    Failed(Fault),
}

/// What [`Simulation::open`] does with a run directory that already holds a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Existing {
    /// Refuse it ([`SetupError::Exists`]).
    #[default]
    Refuse,
    /// Replace it.
    Replace,
    /// Replace it unless it is completed ([`SetupError::Completed`]); checked under the lock, so
    /// a run finished meanwhile by another process is never replaced (sweeps).
    ReplaceUnlessCompleted,
}

/// How [`Simulation::open`] treats the run directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct OpenOptions {
    /// A run already in the directory.
    pub existing: Existing,
    /// Take over a lock held from another host (`--break-lock`).
    pub break_lock: bool,
}

/// How [`Simulation::build`] treats the run directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum OpenMode {
    /// A new run, with what to do about one already there.
    New(Existing),
    /// Continue the run in the directory (refused if it completed meanwhile).
    Resume,
}

impl Simulation {
    /// Builds the world of a scene. With `out = Some(dir)`, tables and the manifest go to `dir`
    /// (which must not hold a run already unless `overwrite`); with `None` nothing is written.
    ///
    /// # Errors
    /// [`SetupError`] when the cells cannot be made or the output directory is unusable.
    pub fn new(
        loaded: &LoadedScene,
        out: Option<&Path>,
        overwrite: bool,
    ) -> Result<Self, SetupError> {
        let existing = [Existing::Refuse, Existing::Replace][usize::from(overwrite)];
        Self::build(loaded, out, OpenMode::New(existing), false)
    }

    /// As [`Self::new`], with the handling of an existing run and of a foreign lock spelled out.
    /// The run directory is locked ([`RunLock`]) before anything in it changes.
    ///
    /// # Errors
    /// [`SetupError`]: the cells cannot be made, the directory is locked by another process or
    /// unusable, or it holds a run that `options` does not replace.
    pub fn open(
        loaded: &LoadedScene,
        out: Option<&Path>,
        o: &OpenOptions,
    ) -> Result<Self, SetupError> {
        Self::build(loaded, out, OpenMode::New(o.existing), o.break_lock)
    }

    /// A note when a stale lock was taken over (its holder no longer runs).
    #[must_use]
    pub fn lock_note(&self) -> Option<&str> {
        self.lock_note.as_deref()
    }

    /// Adds systems to one of the step's sets, e.g. a probe gated by [`probe_due`]. Adding to
    /// `Forces` or `Integrate` clears [`StepParams::fused`](crate::tissue::StepParams::fused), so that the force pass and the Euler
    /// step run as separate systems with the added ones between them (a little slower).
    ///
    /// A custom analysis: the largest cell area every 100 steps, into a table of its own written
    /// through the same [`Tables`] resource as the built-in tables.
    ///
    /// ```
    /// use bevy_ecs::prelude::*;
    /// use tissue_ecs::{geometry, output, scene::LoadedScene, trigger::Trigger};
    /// use tissue_ecs::schedule::StepSet;
    /// use tissue_ecs::sim::Simulation;
    /// use tissue_ecs::tissue::{probe_due, Beads, Now, Probe, Ring};
    ///
    /// #[derive(Component)]
    /// struct LargestCell;
    ///
    /// fn largest_cell(now: Now, beads: Res<Beads>, rings: Query<&Ring>,
    ///                 mut tables: ResMut<output::Tables>) {
    ///     let biggest = rings.iter().map(|r| {
    ///         let range = r.range();
    ///         geometry::area(&beads.x[range.clone()], &beads.y[range])
    ///     }).fold(0.0, f64::max);
    ///     tables.write("largest_cell", now.columns(1).f64("largest_area", [biggest])).unwrap();
    /// }
    ///
    /// let text = "(seed: 2, box: Periodic(side: 12.0), cells: Random(count: 2, beads: 30),
    ///              stages: [Passive(steps: 300)])";
    /// let scene = LoadedScene::from_text("doc.ron".into(), text, &[]).unwrap();
    /// let mut sim = Simulation::new(&scene, None, false).unwrap();
    /// sim.world.spawn((Probe::new("largest_cell", Trigger::every(100)), LargestCell));
    /// sim.add_systems(StepSet::Observe, largest_cell.run_if(probe_due::<LargestCell>));
    /// let report = sim.run(&mut |_| {}).unwrap();
    /// let rows = report.tables.iter().find(|t| t.0 == "largest_cell").unwrap().2;
    /// assert_eq!(rows, 4); // steps 0, 100, 200, 300
    /// ```
    pub fn add_systems<M>(
        &mut self,
        set: StepSet,
        systems: impl IntoScheduleConfigs<bevy_ecs::system::ScheduleSystem, M>,
    ) -> &mut Self {
        if matches!(set, StepSet::Forces | StepSet::Integrate) {
            // A system between the forces and the step must see them apart.
            self.world.resource_mut::<StepParams>().fused = false;
        }
        self.schedule.add_systems(systems.in_set(set));
        self
    }

    /// Sets the provenance written into the manifest.
    pub fn set_meta(&mut self, meta: RunMeta) {
        self.meta = meta;
    }

    /// Sets stage `index` of a protocol as current (clock, motility switch).
    fn enter_stage(&mut self, index: usize, active: bool) {
        let mut clock = self.world.resource_mut::<Clock>();
        clock.stage = index as u32;
        clock.stage_start = clock.step;
        clock.active = active;
    }

    /// Runs `steps` steps in the current stage, or as a free-standing active (`active = true`) or
    /// passive stretch; no sampling at t = 0, no manifest. Returns the first fault, if any.
    pub fn advance(&mut self, steps: u64, active: bool) -> Option<Fault> {
        self.world.resource_mut::<Clock>().active = active;
        for _ in 0..steps {
            self.schedule.run(&mut self.world);
            if let Some(f) = self.world.resource::<Health>().fault.clone() {
                return Some(f);
            }
        }
        None
    }

    /// Runs `Observe` and `Write` alone at the current step (the sample at t = 0).
    pub fn sample_now(&mut self) {
        self.world.resource_mut::<SampleOnly>().0 = true;
        self.schedule.run(&mut self.world);
        self.world.resource_mut::<SampleOnly>().0 = false;
    }

    /// Runs every stage of the scene, calling `observe` about every second of wall time, and
    /// finishes (flushes tables, writes the manifest) whether or not a fault stopped it: setup
    /// ([`Self::new`], [`Self::resume`]), then `start`, the steps, and `finish`,
    /// which a normal end, an interrupt and a fault all go through.
    ///
    /// # Errors
    /// Writing the manifest failed; a fault inside the run is reported in the [`RunReport`].
    pub fn run(&mut self, observe: &mut dyn FnMut(&Progress)) -> Result<RunReport, OutputError> {
        let report = self.run_to(None, observe)?;
        Ok(report.expect("a run without a step limit ends"))
    }

    /// As [`Self::run`], but stops after the step `until` (a global step count) if the stages
    /// go on past it: the tables are flushed (every row so far is readable) and `None` is
    /// returned, and a later call continues the same stepping. With `until = None`, or once the
    /// stages end, a fault is raised or the stop flag is set, the run finishes as in
    /// [`Self::run`] and its report is returned.
    ///
    /// # Errors
    /// Writing the manifest or flushing the tables failed.
    pub fn run_to(
        &mut self,
        until: Option<u64>,
        observe: &mut dyn FnMut(&Progress),
    ) -> Result<Option<RunReport>, OutputError> {
        let started = match self.session.take() {
            Some(s) => s,
            None => self.start()?,
        };
        let ending = match self.world.resource::<Health>().fault.clone() {
            Some(fault) => Ending::Failed(fault),
            None => self.step_stages(until, observe),
        };
        if matches!(ending, Ending::Paused) {
            self.world.resource_mut::<Tables>().flush_all()?;
            self.session = Some(started);
            return Ok(None);
        }
        self.finish(started, ending).map(Some)
    }

    /// Whether the run has ended (its report was returned), so that stepping it again does
    /// nothing.
    #[must_use]
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// Marks the run `running` in its manifest and, on a fresh run, enters the first stage and
    /// samples the configuration at t = 0 (with a first checkpoint). A fault met here is in
    /// [`Health`].
    ///
    /// # Errors
    /// Writing the manifest failed.
    fn start(&mut self) -> Result<Started, OutputError> {
        self.started.get_or_insert_with(chrono::Utc::now);
        self.write_manifest(RunStatus::Running, None, None)?;
        self.world.resource_mut::<SetTimers>().totals = [Duration::ZERO; crate::schedule::SETS];
        let started = Started {
            at: Instant::now(),
            step: self.world.resource::<Clock>().step,
        };
        if started.step == 0 && self.resumes.is_empty() {
            if let Some(first) = self.stages.first() {
                self.enter_stage(0, first.is_active());
            }
            self.sample_now();
            if self.world.resource::<Health>().fault.is_none() {
                checkpoint_system(&mut self.world);
            }
        }
        Ok(started)
    }

    /// Steps through what is left of the stages until they end, a fault is raised, or the stop
    /// flag is set (then after a checkpoint).
    fn step_stages(&mut self, until: Option<u64>, observe: &mut dyn FnMut(&Progress)) -> Ending {
        let total: u64 = self.stages.iter().map(Stage::steps).sum();
        let stages = self.stages.clone();
        let mut last_report = Instant::now();
        let mut stage_end = 0u64;
        for (k, stage) in stages.iter().enumerate() {
            let stage_first = stage_end;
            stage_end += stage.steps();
            let now = self.world.resource::<Clock>().step;
            if now >= stage_end {
                continue; // done before a resume
            }
            if now == stage_first {
                self.enter_stage(k, stage.is_active());
            }
            while self.world.resource::<Clock>().step < stage_end {
                if until.is_some_and(|u| self.world.resource::<Clock>().step >= u) {
                    return Ending::Paused;
                }
                self.schedule.run(&mut self.world);
                if let Some(f) = &self.world.resource::<Health>().fault {
                    return Ending::Failed(f.clone());
                }
                if self
                    .stop
                    .as_ref()
                    .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
                {
                    checkpoint_system(&mut self.world);
                    return match self.world.resource::<Health>().fault.clone() {
                        Some(f) => Ending::Failed(f),
                        None => Ending::Interrupted,
                    };
                }
                if last_report.elapsed() >= Duration::from_millis(500) {
                    last_report = Instant::now();
                    observe(&Progress {
                        step: self.world.resource::<Clock>().step,
                        total,
                        stage: k,
                        stage_name: stage.name(),
                    });
                }
            }
        }
        Ending::Completed
    }

    /// Ends the run however the stepping ended: finishes the in-run analysis, writes every
    /// table's last rows (and empty tables), analyses a resumed run's whole tables when it
    /// completed, and writes the manifest with the final status.
    ///
    /// # Errors
    /// Writing the manifest failed.
    fn finish(&mut self, started: Started, ending: Ending) -> Result<RunReport, OutputError> {
        let wall = started.at.elapsed();
        self.finished = true;
        let (mut fault, interrupted) = match ending {
            Ending::Completed | Ending::Paused => (None, false),
            Ending::Interrupted => (None, true),
            Ending::Failed(f) => (Some(f), false),
        };
        let mut analysis = {
            let mut a = self.world.resource_mut::<InRunAnalysis>();
            match (a.analyzer.take(), a.error.take()) {
                (_, Some(e)) => Some(Err(e)),
                (Some(analyzer), None) => Some(
                    analyzer
                        .finish()
                        .map_err(|source| AnalyzeError::InRun(None, source)),
                ),
                (None, None) => None,
            }
        };
        let alive = crate::topology::write_alive(&mut self.world);
        let flush = alive.and_then(|()| self.world.resource_mut::<Tables>().finish());
        if let (Err(e), None) = (&flush, &fault) {
            let message = e.to_string();
            let step = self.world.resource::<Clock>().step;
            fault = Some(Fault::Output { step, message });
        }
        let after_resume = self
            .world
            .resource_mut::<InRunAnalysis>()
            .after_resume
            .take();
        if let (Some(config), None, false, Some(dir)) = (
            after_resume,
            &fault,
            interrupted,
            self.world.resource::<Tables>().dir().map(Path::to_path_buf),
        ) {
            analysis = Some(crate::analysis::run::analyze(&dir, config, None));
        }
        let clock = *self.world.resource::<Clock>();
        let status = match (&fault, interrupted) {
            (Some(_), _) => Status::Failed,
            (None, true) => Status::Interrupted,
            (None, false) => Status::Completed,
        };
        let n_beads = self.world.resource::<Beads>().len();
        let report = RunReport {
            status,
            fault: fault.clone(),
            steps: clock.step - started.step,
            final_step: clock.step,
            beads: n_beads,
            wall,
            set_times: self.world.resource::<SetTimers>().totals,
            list_builds: self.world.resource::<StepState>().list_builds,
            list_entries_per_bead: self.world.resource::<Workspace>().list.len() as f64
                / n_beads.max(1) as f64,
            tables: self.world.resource::<Tables>().summary(),
            dir: self.world.resource::<Tables>().dir().map(Path::to_path_buf),
            analysis,
        };
        self.write_manifest(status.into(), fault.as_ref(), Some(&report))?;
        Ok(report)
    }

    /// Stops the run gracefully (checkpoint, `interrupted`) at the end of the step in which `flag`
    /// becomes true; the command line sets it from SIGINT and SIGTERM.
    pub fn set_stop_flag(&mut self, flag: Arc<std::sync::atomic::AtomicBool>) {
        self.stop = Some(flag);
    }

    /// Reopens the run in `dir` at its newest intact checkpoint: the scene is rebuilt from the
    /// manifest, the state restored, and every table cut back to the rows of that checkpoint, so
    /// that [`Self::run`] continues exactly where the checkpoint was taken. Returns the simulation
    /// and one message per newer checkpoint that was refused (damaged, or of another scene);
    /// `break_lock` takes over a lock held from another host.
    ///
    /// # Errors
    /// No manifest, a manifest without its scene, no intact checkpoint, unusable files, or
    /// [`SetupError::Locked`] when another process writes the run.
    pub fn resume(dir: &Path, break_lock: bool) -> Result<(Self, Vec<String>), SetupError> {
        let resume_err = |m: String| SetupError::Resume(dir.to_path_buf(), m);
        let manifest = Manifest::read(dir).map_err(|e| resume_err(e.to_string()))?;
        let scene_text = manifest
            .scene_text
            .clone()
            .ok_or_else(|| resume_err("the manifest has no scene_text".into()))?;
        let scene_file = manifest
            .scene_file
            .clone()
            .unwrap_or_else(|| "scene.ron".into());
        let mut loaded = LoadedScene::from_text(PathBuf::from(&scene_file), &scene_text, &[])
            .map_err(|e| resume_err(format!("the recorded scene no longer loads: {e}")))?;
        if let Some(base) = &manifest.scene_dir {
            loaded.base_dir = PathBuf::from(base);
        }
        let (ckpt, refused) = checkpoint::latest_valid(dir, crc32fast::hash(scene_text.as_bytes()));
        let ckpt = ckpt.ok_or_else(|| {
            resume_err(format!(
                "no intact checkpoint in {}{}",
                checkpoint::dir_of(dir).display(),
                if refused.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", refused.join("; "))
                }
            ))
        })?;
        let mut sim = Self::build(&loaded, Some(dir), OpenMode::Resume, break_lock)?;
        sim.started = manifest
            .start_time
            .as_deref()
            .and_then(|t| chrono::DateTime::parse_from_rfc3339(t).ok())
            .map(|t| t.with_timezone(&chrono::Utc));
        sim.earlier_cpu_seconds = manifest.cpu_seconds.unwrap_or_else(|| {
            manifest.wall_seconds.unwrap_or(0.0) * manifest.threads.max(1) as f64
        });
        sim.resumes = manifest.resumed_from_steps;
        sim.resumes.push(ckpt.clock.step);
        ckpt.restore(&mut sim.world)
            .map_err(|e| resume_err(e.to_string()))?;
        Ok((sim, refused))
    }

    /// The scene's stages.
    #[must_use]
    pub fn stages(&self) -> &[Stage] {
        &self.stages
    }

    fn write_manifest(
        &self,
        status: RunStatus,
        fault: Option<&Fault>,
        report: Option<&RunReport>,
    ) -> Result<(), OutputError> {
        let tables = self.world.resource::<Tables>();
        let Some(dir) = tables.dir() else {
            return Ok(());
        };
        let mut first = 0u64;
        let stages = self
            .stages
            .iter()
            .enumerate()
            .map(|(index, s)| {
                let r = StageRecord {
                    index,
                    kind: s.name().into(),
                    steps: s.steps(),
                    first_step: first + 1,
                    last_step: first + s.steps(),
                };
                first += s.steps();
                r
            })
            .collect();
        let beads = self.world.resource::<Beads>();
        let scene = self.scene.as_ref();
        let sim_box = self.world.resource::<SimBox>();
        let manifest = Manifest {
            format: Manifest::FORMAT.into(),
            format_version: 1,
            crate_version: env!("CARGO_PKG_VERSION").into(),
            status,
            message: fault.map(ToString::to_string),
            scene_file: scene.map(|s| s.file.display().to_string()),
            scene_text: scene.map(|s| s.text.clone()),
            sets: scene.map(|s| s.sets.clone()),
            scene_dir: scene.map(|s| s.base_dir.display().to_string()),
            resumed_from_steps: self.resumes.clone(),
            scene: scene.and_then(|s| serde_json::to_value(&s.scene).ok()),
            seed: scene.map(|s| s.scene.seed),
            params: scene.map(|s| s.params),
            dimensionless: scene.map(|s| Dimensionless {
                p_tilde: s.params.p_tilde(),
                k_adh_tilde: s.params.k_adh_tilde(),
                v0_tilde: s.params.v0_tilde(),
                d_r_tilde: s.params.d_r_tilde(),
            }),
            box_side: sim_box.side,
            box_kind: if sim_box.rigid {
                BoxKind::Rigid
            } else {
                BoxKind::Periodic
            },
            cells: beads.cells(),
            beads: beads.len(),
            stages,
            command_line: self.meta.command_line.clone(),
            threads: self.meta.threads,
            start_time: self.started.map(|t| t.to_rfc3339()),
            end_time: report.map(|_| chrono::Utc::now().to_rfc3339()),
            steps_done: report.map(|r| r.steps),
            wall_seconds: report.map(|r| r.wall.as_secs_f64()),
            cpu_seconds: Some(
                self.earlier_cpu_seconds
                    + report.map_or(0.0, |r| {
                        r.wall.as_secs_f64() * self.meta.threads.max(1) as f64
                    }),
            ),
            bead_steps_per_second: report.map(RunReport::bead_steps_per_second),
            tables: tables
                .summary()
                .iter()
                .map(|(name, parts, rows)| TableRecord {
                    name: name.clone(),
                    parts: *parts as u64,
                    rows: *rows,
                })
                .collect(),
        };
        manifest.write(dir)
    }
}
