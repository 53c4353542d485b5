//! The world of a scene: its cells, parameters and schedule ([`WorldConfig`],
//! [`Simulation::with_config`]) and, from a scene, its stages, probes, tables and in-run analysis.

use std::path::Path;

use bevy_ecs::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::analysis::pipeline::{Analyzer, RunInfo, default_from};
use crate::checkpoint;
use crate::init::{self, Configuration, InitError};
use crate::kernels::{self, PairLaw, RingConstants};
use crate::lock::RunLock;
use crate::manifest::RunStatus;
use crate::observe::builtin_schemas;
use crate::output::{OutputError, Tables};
use crate::params::Params;
use crate::scene::{CellsSpec, LoadedScene, Precision};
use crate::schedule::{SampleOnly, SetTimers, step_schedule};
use crate::systems::*;
use crate::tissue::*;
use crate::topology::{GrowthLaw, TissueEdits, TopologyRng};

use super::{Existing, OpenMode, RunMeta, SetupError, Simulation};

/// Everything a world is made of besides its cells' positions: one value, made from the scene
/// (or by [`WorldConfig::uniform`] in tests and benchmarks) before the world is built.
#[derive(Clone, Debug)]
pub struct WorldConfig {
    /// The tissue-wide parameters.
    pub params: Params,
    /// Box side.
    pub side: f64,
    /// Rigid walls (else periodic).
    pub rigid: bool,
    /// Reference frame of the Euler step.
    pub frame: crate::tissue::Frame,
    /// Verlet skin.
    pub skin: f64,
    /// A bead moving further than this in one step stops the run.
    pub max_step: f64,
    /// Precision of the frames table's coordinates.
    pub frame_precision: Precision,
    /// Margin of the interpenetration check.
    pub overlap_margin: f64,
    /// Per-cell parameter overrides, in order (a later one wins).
    pub overrides: Vec<crate::scene::CellOverride>,
    /// The polarity noise's generator.
    pub noise: ChaCha8Rng,
    /// CRC-32 of the scene text (0 without a scene), to match checkpoints with their run.
    pub scene_crc: u32,
    /// The growth law (`None`: the tissue changes only through a system's edits).
    pub growth: Option<crate::growth::GrowthSpec>,
    /// The generator of the tissue's changes (daughters' polarities, deaths).
    pub topology: ChaCha8Rng,
}

impl WorldConfig {
    /// Uniform parameters `p` in a periodic box of side `side`, the centre-of-mass frame, the
    /// default bounds, and the noise generator seeded with 0.
    #[must_use]
    pub fn uniform(p: &Params, side: f64, skin: f64) -> Self {
        Self {
            params: *p,
            side,
            rigid: false,
            frame: crate::tissue::Frame::CentreOfMass,
            skin,
            max_step: 0.5,
            frame_precision: Precision::F64,
            overlap_margin: p.rc_rep,
            overrides: Vec::new(),
            noise: ChaCha8Rng::seed_from_u64(0),
            scene_crc: 0,
            growth: None,
            topology: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// The mechanics and motility of cell `id`: the tissue's, then the overrides that cover it.
    #[must_use]
    pub fn cell(&self, id: u32) -> (Mechanics, Motility) {
        let p = &self.params;
        let mut m = Mechanics {
            k_s: p.k_s,
            l0: p.l0,
            pressure: p.pressure,
        };
        let mut mot = Motility {
            f_mot: p.f_mot,
            d_r: p.d_r,
        };
        for o in self
            .overrides
            .iter()
            .filter(|o| (o.first..o.first + o.count).contains(&id))
        {
            m.k_s = o.k_s.unwrap_or(m.k_s);
            m.l0 = o.l0.unwrap_or(m.l0);
            m.pressure = o.pressure.unwrap_or(m.pressure);
            mot.f_mot = o.f_mot.unwrap_or(mot.f_mot);
            mot.d_r = o.d_r.unwrap_or(mot.d_r);
        }
        (m, mot)
    }
}

impl Simulation {
    /// The simulation of a scene in `out` (or nowhere), opened as `mode` says.
    pub(super) fn build(
        loaded: &LoadedScene,
        out: Option<&Path>,
        mode: OpenMode,
        break_lock: bool,
    ) -> Result<Self, SetupError> {
        let scene = &loaded.scene;
        let p = loaded.params;
        let side = scene.domain.side();
        let mut place_rng = ChaCha8Rng::seed_from_u64(scene.seed);
        let mut noise_rng = ChaCha8Rng::seed_from_u64(scene.seed);
        noise_rng.set_stream(1);
        let mut topology_rng = ChaCha8Rng::seed_from_u64(scene.seed);
        topology_rng.set_stream(2);
        let conf = match &scene.cells {
            CellsSpec::Random {
                count,
                beads,
                radius,
                gap,
                jitter,
                placement,
            } => init::random_circles(
                &mut place_rng,
                side,
                &init::Circles {
                    count: *count as usize,
                    beads: *beads as usize,
                    radius: *radius,
                    gap: gap.unwrap_or(match placement {
                        init::Placement::Uniform => p.rc_rep,
                        init::Placement::Published => 0.2,
                    }),
                    jitter: *jitter,
                    walls: scene.domain.is_rigid(),
                    placement: *placement,
                },
            )?,
            CellsSpec::FromRun { run, step } => {
                init::from_run(&mut place_rng, &loaded.base_dir.join(run), *step)?
            }
            CellsSpec::FromCheckpoint { file } => {
                let path = loaded.base_dir.join(file);
                let c = checkpoint::read(&path)
                    .map_err(|e| InitError::FromRun(path.clone(), e.to_string()))?;
                Configuration {
                    ring_start: c.ring_start(),
                    theta: c
                        .cells
                        .iter()
                        .map(|cell| cell.state.polarity.theta)
                        .collect(),
                    x: c.x,
                    y: c.y,
                }
            }
        };
        let mut lock = None;
        let tables = match out {
            Some(dir) => {
                let io = |e| OutputError::Io(dir.to_path_buf(), e);
                std::fs::create_dir_all(dir).map_err(io)?;
                lock = Some(RunLock::acquire(dir, break_lock).map_err(Box::new)?);
                if dir.join("manifest.json").exists() {
                    let completed = RunStatus::of(dir) == RunStatus::Completed;
                    match mode {
                        OpenMode::New(Existing::Refuse) => {
                            return Err(SetupError::Exists(dir.to_path_buf()));
                        }
                        OpenMode::New(Existing::ReplaceUnlessCompleted) | OpenMode::Resume
                            if completed =>
                        {
                            return Err(SetupError::Completed(dir.to_path_buf()));
                        }
                        OpenMode::New(_) => {
                            for t in ["frames", "cells", "observables", "checkpoints", "analysis"] {
                                let _ = std::fs::remove_dir_all(dir.join(t));
                            }
                        }
                        OpenMode::Resume => {}
                    }
                }
                Tables::new(Some(dir.to_path_buf()))
            }
            None => Tables::new(None),
        };
        let config = WorldConfig {
            rigid: scene.domain.is_rigid(),
            frame: scene.frame(),
            max_step: scene.safety.max_step,
            frame_precision: scene.output.frames.precision,
            overlap_margin: scene.safety.overlap_margin.unwrap_or(p.rc_rep),
            overrides: scene.overrides.clone(),
            noise: noise_rng,
            scene_crc: crc32fast::hash(loaded.text.as_bytes()),
            growth: scene.growth.clone(),
            topology: topology_rng,
            ..WorldConfig::uniform(&p, side, scene.neighbour.skin)
        };
        let mut sim = Self::with_config(conf, &config, tables)?;
        if let Some((lock, note)) = lock {
            sim.lock = Some(lock);
            sim.lock_note = note;
        }
        let o = &scene.output;
        let cells = o.cells.clone().unwrap_or_else(|| o.frames.trigger.clone());
        let w = &mut sim.world;
        w.spawn((Probe::new("frames", o.frames.trigger.clone()), FramesProbe));
        w.spawn((Probe::new("cells", cells), CellsProbe));
        w.spawn((
            Probe::new("observables", o.observables.clone()),
            ObservablesProbe,
        ));
        w.spawn((Probe::new("flush", o.flush.clone()), FlushProbe));
        w.spawn((
            Probe::new("checkpoint", o.checkpoint.clone()),
            CheckpointProbe,
        ));
        let overlap = scene.safety.overlap_check.clone();
        w.spawn((Probe::new("overlap_check", overlap), OverlapProbe));
        if let Some(config) = &scene.analysis {
            if matches!(mode, OpenMode::Resume) {
                // The tables of the interrupted part's analysis would be stale: they are made
                // again from the whole run when it completes.
                if let Some(dir) = out {
                    let _ = crate::analysis::pipeline::clear_tables(&dir.join("analysis"));
                }
                sim.world.resource_mut::<InRunAnalysis>().after_resume = Some(config.clone());
            } else {
                let mut first = 0i64;
                let stages: Vec<(bool, i64, i64)> = scene
                    .stages
                    .iter()
                    .map(|s| {
                        let row = (s.is_active(), first, s.steps() as i64);
                        first += s.steps() as i64;
                        row
                    })
                    .collect();
                let l0 = {
                    let mut q = sim.world.query::<(&Slot, &Mechanics)>();
                    let mut l0 = vec![p.l0; sim.world.resource::<Beads>().cells()];
                    for (id, m) in q.iter(&sim.world) {
                        l0[id.0 as usize] = m.l0;
                    }
                    l0
                };
                let info = RunInfo {
                    dt: p.dt,
                    d0: p.d0(),
                    side,
                    rc_adh: p.rc_adh,
                    rc_rep: p.rc_rep,
                    l0,
                    rigid: scene.domain.is_rigid(),
                };
                let dir = out.map(|d| d.join("analysis"));
                let analyzer = Analyzer::new(config.clone(), info, default_from(&stages), dir)
                    .map_err(SetupError::Analysis)?;
                sim.world.resource_mut::<InRunAnalysis>().analyzer = Some(analyzer);
                let trigger = config.trigger.clone();
                // The cells table's trigger: the in-run D_eff then has as many samples as
                // `analyze` would read, not the (often much sparser) bead frames'.
                let trigger = trigger
                    .or_else(|| scene.output.cells.clone())
                    .unwrap_or_else(|| scene.output.frames.trigger.clone());
                sim.world
                    .spawn((Probe::new("analysis", trigger), AnalysisProbe));
            }
        }
        sim.stages = scene.stages.clone();
        sim.scene = Some(loaded.clone());
        Ok(sim)
    }

    /// The world of cells `conf` as `config` describes it, with the step schedule but no stages
    /// and no probes; the building block of [`Self::new`].
    ///
    /// # Errors
    /// Registering the built-in tables fails (only with output on).
    pub fn with_config(
        conf: Configuration,
        config: &WorldConfig,
        mut tables: Tables,
    ) -> Result<Self, SetupError> {
        let p = &config.params;
        let mut world = World::new();
        let n_cells = conf.ring_start.len() - 1;
        let n_beads = conf.x.len();
        let mut cell_of = Vec::with_capacity(n_beads);
        for a in 0..n_cells {
            let r = conf.ring_start[a]..conf.ring_start[a + 1];
            cell_of.extend(r.map(|_| a as u32));
        }
        let mut topology = config.topology.clone();
        for a in 0..n_cells {
            let (mechanics, motility) = config.cell(a as u32);
            let len = conf.ring_start[a + 1] - conf.ring_start[a];
            // A growing cell is born with the target its free ring has.
            let target = config
                .growth
                .as_ref()
                .map_or_else(TargetArea::default, |g| {
                    let m = &mechanics;
                    let a0 = crate::growth::free_area(len as usize, m.k_s, m.l0, m.pressure);
                    let phase = if g.random_start {
                        rand::RngExt::random::<f64>(&mut topology)
                    } else {
                        0.0
                    };
                    let now = a0 * g.divide_ratio.powf(phase);
                    TargetArea { now, birth: a0 }
                });
            world.spawn((
                (CellId(a as u32), Slot(a as u32)),
                Ring {
                    first: conf.ring_start[a],
                    len,
                },
                CellState {
                    polarity: Polarity {
                        theta: conf.theta[a],
                    },
                    mechanics,
                    motility,
                    birth: Birth::default(),
                    target,
                },
            ));
        }
        let beads = Beads {
            x: conf.x,
            y: conf.y,
            cell: cell_of,
            ring_start: conf.ring_start,
        };
        let groups = kernels::cell_groups(beads.layout(), force_group_beads(beads.len()));
        world.insert_resource(Workspace {
            fx: vec![0.0; n_beads],
            fy: vec![0.0; n_beads],
            constants: vec![
                RingConstants {
                    k_s: p.k_s,
                    l0: p.l0,
                    pressure: p.pressure,
                    motility: 0.0,
                    polarity: 0.0,
                };
                n_cells
            ],
            groups,
            noise: vec![0.0; n_cells],
            ..Workspace::default()
        });
        world.insert_resource(StepState::default());
        world.insert_resource(PassResult::default());
        world.insert_resource(beads);
        world.insert_resource(SimBox {
            side: config.side,
            rigid: config.rigid,
        });
        world.insert_resource(StepParams {
            dt: p.dt,
            drag: p.drag,
            frame: config.frame,
            max_step: config.max_step,
            law: PairLaw {
                k_rep: p.k_rep,
                rc_rep: p.rc_rep,
                k_adh: p.k_adh,
                rc_adh: p.rc_adh,
            },
            skin: config.skin,
            fused: true,
        });
        world.insert_resource(Clock::default());
        world.insert_resource(NoiseRng(config.noise.clone()));
        world.insert_resource(CellIds::first(n_cells));
        world.insert_resource(TopologyRng(topology));
        world.insert_resource(TissueEdits::default());
        if let Some(growth) = &config.growth {
            world.insert_resource(GrowthLaw(growth.clone()));
            let schema = crate::topology::lineage_columns(&[], 0, &[]).schema();
            tables.register(crate::topology::LINEAGE, schema)?;
        }
        world.insert_resource(Health::default());
        world.insert_resource(SampleOnly(false));
        world.insert_resource(InRunAnalysis::default());
        world.insert_resource(SetTimers::default());
        world.insert_resource(FramePrecision(config.frame_precision));
        world.insert_resource(SceneCrc(config.scene_crc));
        world.insert_resource(OverlapMargin(config.overlap_margin));
        for (name, schema) in builtin_schemas(config.frame_precision) {
            tables.register(name, schema)?;
        }
        world.insert_resource(tables);
        let schedule = step_schedule();
        Ok(Self {
            world,
            schedule,
            stages: Vec::new(),
            scene: None,
            meta: RunMeta::default(),
            started: None,
            session: None,
            stop: None,
            resumes: Vec::new(),
            earlier_cpu_seconds: 0.0,
            finished: false,
            lock: None,
            lock_note: None,
        })
    }
}
