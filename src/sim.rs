//! The step schedule and the run driver.
//!
//! One step of the simulation is one run of a bevy_ecs [`Schedule`] on the single-threaded
//! executor; heavy systems use rayon inside. The sets run in this order:
//!
//! ```text
//! StepSet::Bin        maintain_neighbour_list   rebuild the Verlet list if a bead drifted > skin/2
//! StepSet::Forces     gather_cells              per-cell constants, F_mot and polarity angle
//!                     compute_forces            ring (Eq. 1) + motility F_mot (cos, sin), pairs (Eq. 2)
//!                     freeze_wall_beads         rigid walls: zero the force of beads < rc_rep away
//! StepSet::Integrate  euler_step                r += dt/c (F - <F>)   (<F> only in the CoM frame)
//!                     rotate_polarity           theta += sqrt(2 D_r dt) xi   (active stages)
//!                     advance_clock             t += 1
//! StepSet::Constrain  check_walls               rigid walls: a bead outside the box stops the run
//! StepSet::Observe    check_overlap, record_observables,      on their triggers, at the new t
//!                     user probes
//! StepSet::Write      write_frames, write_cells, flush_tables on their triggers
//! ```
//!
//! By default `compute_forces` also takes the Euler step, in the same parallel pass
//! ([`kernels::forces_and_euler`], the same bits), and `euler_step` and `freeze_wall_beads`
//! only check what it measured; [`Simulation::add_systems`] into `Forces` or `Integrate` turns
//! that off ([`Workspace::fused`]), so a system added there sees the forces before the move.
//!
//! The parallel systems (list build, forces, Euler step) run their rayon loops through
//! [`crate::par::region`], which keeps idle workers awake until the next one; a user's heavy
//! system can do the same. The fused force pass hands its shares to those waiting workers
//! directly ([`crate::par::fork`]).
//!
//! Before the first step the driver runs `Observe` and `Write` alone once, at `t = 0`, so the
//! initial configuration is sampled by every trigger that fires at 0 (see [`crate::trigger`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use arrow_array::{ArrayRef, Float32Array, Float64Array, Int32Array, Int64Array};
use arrow_schema::{DataType, Field, SchemaRef};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::analysis::pipeline::{Analyzer, RunInfo, Summary, default_from};
use crate::checkpoint::{self, Checkpoint};
use crate::geometry;
use crate::init::{self, Configuration, InitError};
use crate::kernels::{self, PairLaw, RingConstants};
use crate::lock::{LockError, RunLock};
use crate::neighbour::build_verlet_list;
use crate::output::{self, OutputError, Tables};
use crate::params::Params;
use crate::scene::{CellsSpec, LoadedScene, Precision, Stage};
use crate::tissue::*;

/// The ordered sets of one step; see the module documentation for what runs in each.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StepSet {
    /// Neighbour binning and Verlet-list maintenance.
    Bin,
    /// Force evaluation.
    Forces,
    /// Euler step, polarity diffusion, clock.
    Integrate,
    /// Position constraints (walls).
    Constrain,
    /// Probes: analysis on triggers.
    Observe,
    /// Writers: output on triggers.
    Write,
}

/// The six sets in order.
pub const STEP_SETS: [StepSet; 6] = [
    StepSet::Bin,
    StepSet::Forces,
    StepSet::Integrate,
    StepSet::Constrain,
    StepSet::Observe,
    StepSet::Write,
];

/// Label of the step schedule.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct StepSchedule;

/// Timing marks between the sets (internal).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Mark(usize);

/// When true, only `Observe` and `Write` run (the sample at t = 0).
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct SampleOnly(pub bool);

/// Wall time spent in each set.
#[derive(Resource, Clone, Debug)]
pub struct SetTimers {
    last: Instant,
    /// Accumulated time per set, in [`STEP_SETS`] order.
    pub totals: [Duration; 6],
}

impl Default for SetTimers {
    fn default() -> Self {
        Self {
            last: Instant::now(),
            totals: [Duration::ZERO; 6],
        }
    }
}

fn mark<const K: usize>(mut t: ResMut<SetTimers>) {
    let now = Instant::now();
    if K > 0 {
        let d = now - t.last;
        t.totals[K - 1] += d;
    }
    t.last = now;
}

fn stepping(s: Res<SampleOnly>) -> bool {
    !s.0
}

/// Marker of the built-in observables probe.
#[derive(Component)]
pub struct ObservablesProbe;
/// Marker of the frame writer.
#[derive(Component)]
pub struct FramesProbe;
/// Marker of the per-cell table writer.
#[derive(Component)]
pub struct CellsProbe;
/// Marker of the flush trigger.
#[derive(Component)]
pub struct FlushProbe;

/// Precision of frame coordinates.
#[derive(Resource, Clone, Copy, Debug)]
pub struct FramePrecision(pub Precision);

/// Rebuilds the Verlet list when a bead may have drifted more than half the skin since the last
/// build (its drift from the rounded reference plus the rounding's size exceeds it).
pub fn maintain_neighbour_list(
    beads: Res<Beads>,
    sbox: Res<SimBox>,
    law: Res<InterCell>,
    mut ws: ResMut<Workspace>,
) {
    let ws = &mut *ws;
    // The drift is measured from the references rounded to f32, which are within `ref_error`
    // of the build's positions.
    let allowed = (0.5 * ws.skin - ws.list.ref_error).max(0.0);
    if ws.list.builds == 0 || ws.max_drift_squared > allowed * allowed {
        ws.max_drift_squared = 0.0;
        crate::par::region(|| {
            build_verlet_list(
                &mut ws.list,
                &mut ws.bins,
                &beads.x,
                &beads.y,
                &beads.cell,
                sbox.search_side(law.0.rc_adh + ws.skin),
                law.0.rc_adh + ws.skin,
            )
        });
    }
}

/// Rigid walls, part 1 (MODEL.md 3): a bead closer than rc_rep to a wall is not moved in this
/// step, so its force is zeroed before the Euler step (the frame is `Lab` with walls, so a zero
/// force is a zero move).
pub fn freeze_wall_beads(
    beads: Res<Beads>,
    sbox: Res<SimBox>,
    law: Res<InterCell>,
    mut ws: ResMut<Workspace>,
) {
    // The fused pass freezes wall beads itself (and has already moved the others).
    if !sbox.rigid || ws.moved.is_some() {
        return;
    }
    let ws = &mut *ws;
    kernels::freeze_near_walls(
        (&beads.x, &beads.y),
        (&mut ws.fx, &mut ws.fy),
        sbox.side,
        law.0.rc_rep,
    );
}

/// Rigid walls, part 2: a bead that left the box (a step longer than rc_rep towards a wall)
/// stops the run with the step, cell and bead.
pub fn check_walls(
    clock: Res<Clock>,
    beads: Res<Beads>,
    sbox: Res<SimBox>,
    mut health: ResMut<Health>,
) {
    if !sbox.rigid {
        return;
    }
    let side = sbox.side;
    if let Some(i) = beads
        .x
        .iter()
        .zip(&beads.y)
        .position(|(x, y)| !(0.0..=side).contains(x) || !(0.0..=side).contains(y))
    {
        health.raise(Fault::Escaped {
            step: clock.step,
            bead: i,
            cell: beads.cell[i],
            x: beads.x[i],
            y: beads.y[i],
        });
    }
}

/// Copies per-cell mechanics, the motility magnitude (zero in passive stages) and the polarity
/// angle into the workspace (the force pass turns the angle into the motility force).
pub fn gather_cells(
    clock: Res<Clock>,
    cells: Query<(&CellId, &Mechanics, &Motility, &Polarity)>,
    mut ws: ResMut<Workspace>,
) {
    // One change-detection deref for the loop, not one per cell.
    let constants = &mut ws.constants;
    let active = clock.active;
    for (id, m, mot, pol) in &cells {
        constants[id.0 as usize] = RingConstants {
            k_s: m.k_s,
            l0: m.l0,
            pressure: m.pressure,
            motility: if active { mot.f_mot } else { 0.0 },
            polarity: pol.theta,
        };
    }
}

/// Ring + motility forces, then the inter-cell pair forces, then the net force. When
/// [`Workspace::fused`] is set (the default unless systems were added to the `Forces` or
/// `Integrate` sets), it also takes the Euler step in the same parallel pass
/// ([`kernels::forces_and_euler`]), leaving [`euler_step`] only its checks; the result is the
/// same to the bit.
pub fn compute_forces(
    mut beads: ResMut<Beads>,
    law: Res<InterCell>,
    integ: Res<Integrator>,
    sbox: Res<SimBox>,
    mut ws: ResMut<Workspace>,
) {
    let ws = &mut *ws;
    let centre_of_mass = integ.frame == crate::scene::Frame::CentreOfMass;
    // A parallel region only after a list build (most steps have nothing to rederive).
    if !ws.pairs.is_current(&ws.list, &ws.groups) {
        crate::par::region(|| ws.pairs.rebuild(&ws.list, beads.layout(), &ws.groups));
    }
    if ws.fused {
        // The beads' packed positions are where the last pass moved them unless something else
        // changed the beads since (a user system, a restore: bevy's change detection sees it).
        let packed = ws.scratch.packed && !beads.is_changed();
        let beads = &mut *beads;
        let layout = kernels::RingLayout {
            starts: &beads.ring_start,
        };
        let euler = kernels::EulerParams {
            scale: integ.dt / integ.drag,
            centre_of_mass,
            walls: sbox.rigid.then_some((sbox.side, law.0.rc_rep)),
        };
        // Not a region: the pass hands its shares to the waiting spinners (`par::fork`).
        let stats = kernels::forces_and_euler(
            &mut beads.x,
            &mut beads.y,
            layout,
            &ws.constants,
            &ws.groups,
            &ws.list,
            &ws.pairs,
            &law.0,
            &mut ws.scratch,
            &mut ws.fx,
            &mut ws.fy,
            (&ws.list.ref32_x, &ws.list.ref32_y),
            euler,
            packed,
        );
        ws.net_force = if centre_of_mass {
            stats.net
        } else {
            (0.0, 0.0)
        };
        ws.moved = Some(stats);
        return;
    }
    let net = crate::par::region(|| {
        kernels::all_forces(
            &beads.x,
            &beads.y,
            beads.layout(),
            &ws.constants,
            &ws.groups,
            &ws.list,
            &ws.pairs,
            &law.0,
            &mut ws.scratch,
            &mut ws.fx,
            &mut ws.fy,
        )
    });
    ws.net_force = if centre_of_mass { net } else { (0.0, 0.0) };
}

/// Overdamped Euler step `r += dt/c (F - <F>)` (unless [`compute_forces`] already took it);
/// flags non-finite positions and jumps.
pub fn euler_step(
    mut beads: ResMut<Beads>,
    mut ws: ResMut<Workspace>,
    integ: Res<Integrator>,
    clock: Res<Clock>,
    mut health: ResMut<Health>,
) {
    let n = beads.x.len();
    let scale = integ.dt / integ.drag;
    let (mx, my) = (ws.net_force.0 / n as f64, ws.net_force.1 / n as f64);
    let ws = &mut *ws;
    let stats = match ws.moved.take() {
        Some(stats) => stats,
        None => {
            let beads = &mut *beads;
            let (fx, fy) = (&ws.fx, &ws.fy);
            let (rx, ry) = (&ws.list.ref32_x, &ws.list.ref32_y);
            // Per chunk: (largest squared step, largest squared drift since the last list
            // build, and a sum that is finite exactly when every new position is).
            let chunks: Vec<(f64, f64, f64)> = crate::par::region(|| {
                beads
                    .x
                    .par_chunks_mut(BEAD_CHUNK)
                    .zip(beads.y.par_chunks_mut(BEAD_CHUNK))
                    .enumerate()
                    .with_max_len(crate::par::job_len(2))
                    .map(|(k, (x, y))| {
                        let r = k * BEAD_CHUNK..k * BEAD_CHUNK + x.len();
                        kernels::euler_chunk::<false>(
                            x,
                            y,
                            (&fx[r.clone()], &fy[r.clone()]),
                            (&rx[r.clone()], &ry[r]),
                            scale,
                            (mx, my),
                            &mut [],
                        )
                    })
                    .collect()
            });
            kernels::StepStats::from_parts(ws.net_force, chunks)
        }
    };
    let (fx, fy) = (&ws.fx, &ws.fy);
    let (big, finite) = (stats.max_step_squared, stats.finite);
    let drift_max = ws.max_drift_squared.max(stats.max_drift_squared);
    if !finite {
        let bad = (0..n)
            .find(|&i| !(beads.x[i].is_finite() && beads.y[i].is_finite()))
            .unwrap_or(0);
        health.raise(Fault::NonFinite {
            step: clock.step + 1,
            bead: bad,
            cell: beads.cell[bad],
        });
    }
    let last_max_step = big.sqrt();
    if last_max_step > integ.max_step {
        // Rare: find which bead it was.
        let at = (0..n)
            .max_by(|&i, &j| {
                let d = |i: usize| (scale * (fx[i] - mx)).hypot(scale * (fy[i] - my));
                d(i).total_cmp(&d(j))
            })
            .unwrap_or(0);
        health.raise(Fault::Jump {
            step: clock.step + 1,
            bead: at,
            cell: beads.cell[at],
            distance: last_max_step,
            bound: integ.max_step,
        });
    }
    ws.max_drift_squared = drift_max;
    ws.last_max_step = last_max_step;
}

/// Rotational diffusion of the polarity, `theta += sqrt(2 D_r dt) xi`, in active stages only.
/// The Gaussian draws are taken in cell order from one stream, so the result does not depend on
/// query order or threads.
pub fn rotate_polarity(
    clock: Res<Clock>,
    mut rng: ResMut<NoiseRng>,
    mut ws: ResMut<Workspace>,
    mut cells: Query<(&CellId, &Motility, &mut Polarity)>,
) {
    if !clock.active {
        return;
    }
    let rng = &mut rng.0;
    let noise = &mut ws.noise;
    for xi in noise.iter_mut() {
        *xi = StandardNormal.sample(rng);
    }
    let dt = clock.dt;
    for (id, mot, mut pol) in &mut cells {
        pol.theta += (2.0 * mot.d_r * dt).sqrt() * noise[id.0 as usize];
    }
}

/// `t += 1`.
pub fn advance_clock(mut clock: ResMut<Clock>) {
    clock.step += 1;
}

/// Per-cell geometry of the current configuration, in cell order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CellGeometry {
    /// Centre (mean bead position), unwrapped.
    pub centre: (f64, f64),
    /// Area (shoelace).
    pub area: f64,
    /// Perimeter.
    pub perimeter: f64,
    /// Sum of `|l_i - l0|` over the ring's bonds.
    pub tension_sum: f64,
}

/// Geometry of every cell (parallel over cells, deterministic).
#[must_use]
pub fn cell_geometry(beads: &Beads, l0: &[f64]) -> Vec<CellGeometry> {
    (0..beads.cells())
        .into_par_iter()
        .map(|a| {
            let (x, y) = beads.ring(a);
            CellGeometry {
                centre: geometry::centre(x, y),
                area: geometry::area(x, y),
                perimeter: geometry::perimeter(x, y),
                tension_sum: geometry::tension_sum(x, y, l0[a]),
            }
        })
        .collect()
}

/// Tissue-level observables of one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TissueObservables {
    /// `phi = sum A / L^2`.
    pub area_fraction: f64,
    /// Mean over cells of `P / sqrt(A)`.
    pub mean_shape_index: f64,
    /// Mean over all bonds of `|l - l0|`.
    pub mean_tension: f64,
}

/// Computes [`TissueObservables`] from cell geometry.
#[must_use]
pub fn tissue_observables(geo: &[CellGeometry], bonds: usize, side: f64) -> TissueObservables {
    let n = geo.len() as f64;
    TissueObservables {
        area_fraction: geo.iter().map(|g| g.area).sum::<f64>() / (side * side),
        mean_shape_index: geo
            .iter()
            .map(|g| g.perimeter / g.area.abs().sqrt())
            .sum::<f64>()
            / n,
        mean_tension: geo.iter().map(|g| g.tension_sum).sum::<f64>() / bonds as f64,
    }
}

fn rest_lengths(cells: &Query<(&CellId, &Mechanics)>, n: usize) -> Vec<f64> {
    let mut l0 = vec![0.0; n];
    for (id, m) in cells {
        l0[id.0 as usize] = m.l0;
    }
    l0
}

/// Schema of the `observables` table.
#[must_use]
pub fn observables_schema() -> SchemaRef {
    output::schema(vec![
        Field::new("step", DataType::Int64, false),
        Field::new("stage", DataType::Int32, false),
        Field::new("time", DataType::Float64, false),
        Field::new("area_fraction", DataType::Float64, false),
        Field::new("mean_shape_index", DataType::Float64, false),
        Field::new("mean_tension", DataType::Float64, false),
        Field::new("max_bead_step", DataType::Float64, false),
        Field::new("list_builds", DataType::Int64, false),
    ])
}

/// Schema of the `frames` table.
#[must_use]
pub fn frames_schema(precision: Precision) -> SchemaRef {
    let float = match precision {
        Precision::F64 => DataType::Float64,
        Precision::F32 => DataType::Float32,
    };
    output::schema(vec![
        Field::new("step", DataType::Int64, false),
        Field::new("stage", DataType::Int32, false),
        Field::new("time", DataType::Float64, false),
        Field::new("cell", DataType::Int32, false),
        Field::new("bead", DataType::Int32, false),
        Field::new("x", float.clone(), false),
        Field::new("y", float, false),
    ])
}

/// Schema of the `cells` table.
#[must_use]
pub fn cells_schema() -> SchemaRef {
    output::schema(vec![
        Field::new("step", DataType::Int64, false),
        Field::new("stage", DataType::Int32, false),
        Field::new("time", DataType::Float64, false),
        Field::new("cell", DataType::Int32, false),
        Field::new("x", DataType::Float64, false),
        Field::new("y", DataType::Float64, false),
        Field::new("polarity", DataType::Float64, false),
        Field::new("area", DataType::Float64, false),
        Field::new("perimeter", DataType::Float64, false),
        Field::new("shape_index", DataType::Float64, false),
    ])
}

fn push_batch(
    step: u64,
    tables: &mut Tables,
    health: &mut Health,
    name: &str,
    schema: SchemaRef,
    cols: Vec<ArrayRef>,
) {
    if let Err(e) = tables.append_columns(name, schema, cols) {
        health.raise(Fault::Output {
            step,
            message: e.to_string(),
        });
    }
}

/// Appends one row of tissue observables.
pub fn record_observables(
    clock: Res<Clock>,
    beads: Res<Beads>,
    sbox: Res<SimBox>,
    ws: Res<Workspace>,
    cells: Query<(&CellId, &Mechanics)>,
    mut tables: ResMut<Tables>,
    mut health: ResMut<Health>,
) {
    let l0 = rest_lengths(&cells, beads.cells());
    let geo = cell_geometry(&beads, &l0);
    let o = tissue_observables(&geo, beads.len(), sbox.side);
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(vec![clock.step as i64])),
        Arc::new(Int32Array::from(vec![clock.stage as i32])),
        Arc::new(Float64Array::from(vec![clock.time()])),
        Arc::new(Float64Array::from(vec![o.area_fraction])),
        Arc::new(Float64Array::from(vec![o.mean_shape_index])),
        Arc::new(Float64Array::from(vec![o.mean_tension])),
        Arc::new(Float64Array::from(vec![ws.last_max_step])),
        Arc::new(Int64Array::from(vec![ws.list.builds as i64])),
    ];
    push_batch(
        clock.step,
        &mut tables,
        &mut health,
        "observables",
        observables_schema(),
        cols,
    );
}

/// Appends the bead positions of the current step.
pub fn write_frames(
    clock: Res<Clock>,
    beads: Res<Beads>,
    precision: Res<FramePrecision>,
    mut tables: ResMut<Tables>,
    mut health: ResMut<Health>,
) {
    let n = beads.len();
    let mut bead = Vec::with_capacity(n);
    for a in 0..beads.cells() {
        let r = beads.layout().range(a);
        bead.extend((0..r.len()).map(|k| k as i32));
    }
    let (xs, ys): (ArrayRef, ArrayRef) = match precision.0 {
        Precision::F64 => (
            Arc::new(Float64Array::from(beads.x.clone())),
            Arc::new(Float64Array::from(beads.y.clone())),
        ),
        Precision::F32 => (
            Arc::new(Float32Array::from_iter_values(
                beads.x.iter().map(|&v| v as f32),
            )),
            Arc::new(Float32Array::from_iter_values(
                beads.y.iter().map(|&v| v as f32),
            )),
        ),
    };
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(vec![clock.step as i64; n])),
        Arc::new(Int32Array::from(vec![clock.stage as i32; n])),
        Arc::new(Float64Array::from(vec![clock.time(); n])),
        Arc::new(Int32Array::from_iter_values(
            beads.cell.iter().map(|&c| c as i32),
        )),
        Arc::new(Int32Array::from(bead)),
        xs,
        ys,
    ];
    push_batch(
        clock.step,
        &mut tables,
        &mut health,
        "frames",
        frames_schema(precision.0),
        cols,
    );
}

/// Appends the per-cell table of the current step.
pub fn write_cells(
    clock: Res<Clock>,
    beads: Res<Beads>,
    cells: Query<(&CellId, &Mechanics)>,
    polarity: Query<(&CellId, &Polarity)>,
    mut tables: ResMut<Tables>,
    mut health: ResMut<Health>,
) {
    let n = beads.cells();
    let l0 = rest_lengths(&cells, n);
    let geo = cell_geometry(&beads, &l0);
    let mut theta = vec![0.0; n];
    for (id, p) in &polarity {
        theta[id.0 as usize] = p.theta;
    }
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(vec![clock.step as i64; n])),
        Arc::new(Int32Array::from(vec![clock.stage as i32; n])),
        Arc::new(Float64Array::from(vec![clock.time(); n])),
        Arc::new(Int32Array::from_iter_values(0..n as i32)),
        Arc::new(Float64Array::from_iter_values(
            geo.iter().map(|g| g.centre.0),
        )),
        Arc::new(Float64Array::from_iter_values(
            geo.iter().map(|g| g.centre.1),
        )),
        Arc::new(Float64Array::from(theta)),
        Arc::new(Float64Array::from_iter_values(geo.iter().map(|g| g.area))),
        Arc::new(Float64Array::from_iter_values(
            geo.iter().map(|g| g.perimeter),
        )),
        Arc::new(Float64Array::from_iter_values(
            geo.iter().map(|g| g.perimeter / g.area.abs().sqrt()),
        )),
    ];
    push_batch(
        clock.step,
        &mut tables,
        &mut health,
        "cells",
        cells_schema(),
        cols,
    );
}

/// Marker of the interpenetration check.
#[derive(Component)]
pub struct OverlapProbe;

/// Margin of the interpenetration check (length).
#[derive(Resource, Clone, Copy, Debug)]
pub struct OverlapMargin(pub f64);

/// Stops the run when a bead is inside another cell (see [`crate::overlap`]).
pub fn check_overlap(
    clock: Res<Clock>,
    beads: Res<Beads>,
    sbox: Res<SimBox>,
    margin: Res<OverlapMargin>,
    mut health: ResMut<Health>,
) {
    if let Some(o) = crate::overlap::first_overlap(&beads, sbox.search_side(margin.0), margin.0) {
        health.raise(Fault::Overlap {
            step: clock.step,
            bead: o.bead,
            cell: o.cell,
            other: o.other,
            depth: o.depth,
        });
    }
}

/// Marker of the in-run analysis probe.
#[derive(Component)]
pub struct AnalysisProbe;

/// The in-run analysis: the [`Analyzer`] the probe feeds, and the first error it met (after
/// which it stops sampling; the run goes on).
#[derive(Resource, Debug, Default)]
pub struct InRunAnalysis {
    /// The analyzer, until the run finishes it.
    pub analyzer: Option<Analyzer>,
    /// Why sampling stopped early.
    pub error: Option<String>,
    /// A resumed run cannot continue the samples of the run before it: when it completes, this
    /// analysis runs on its written tables instead (the same tables, [`crate::analysis::run`]).
    pub after_resume: Option<crate::analysis::pipeline::AnalysisConfig>,
}

/// Feeds the current configuration to the in-run [`Analyzer`]: the cells (centres, areas,
/// shape indices, as the `cells` table has them) and the bead frame.
pub fn analysis_probe(clock: Res<Clock>, beads: Res<Beads>, mut analysis: ResMut<InRunAnalysis>) {
    let InRunAnalysis {
        analyzer, error, ..
    } = &mut *analysis;
    let Some(a) = analyzer.as_mut().filter(|_| error.is_none()) else {
        return;
    };
    let step = clock.step as i64;
    if let Err(e) = a.push_sample(step, clock.stage as i32, clock.time(), &beads) {
        *error = Some(format!("step {step}: {e}"));
    }
}

/// Marker of the checkpoint writer.
#[derive(Component)]
pub struct CheckpointProbe;

/// CRC-32 of the scene text, to match checkpoints with their run.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct SceneCrc(pub u32);

/// Flushes every table, then writes a checkpoint of the world's state into the run directory.
///
/// # Errors
/// A message when flushing or writing fails (the previous checkpoints stay).
pub fn write_checkpoint(world: &mut World) -> Result<PathBuf, String> {
    world
        .resource_mut::<Tables>()
        .flush_all()
        .map_err(|e| e.to_string())?;
    let dir = world
        .resource::<Tables>()
        .dir()
        .map(Path::to_path_buf)
        .ok_or_else(|| "no run directory".to_string())?;
    let mut q = world.query::<(&CellId, &Polarity)>();
    let cells = world.resource::<Beads>().cells();
    let mut theta = vec![0.0; cells];
    for (id, p) in q.iter(world) {
        theta[id.0 as usize] = p.theta;
    }
    let beads = world.resource::<Beads>();
    let clock = world.resource::<Clock>();
    let ws = world.resource::<Workspace>();
    let rng = &world.resource::<NoiseRng>().0;
    let ckpt = Checkpoint {
        header: checkpoint::Header {
            step: clock.step,
            stage: clock.stage,
            stage_start: clock.stage_start,
            active: clock.active,
            beads: beads.len() as u64,
            cells: cells as u64,
            rng_seed: rng.get_seed().to_vec(),
            rng_stream: rng.get_stream(),
            rng_word_pos: rng.get_word_pos().to_string(),
            list_builds: ws.list.builds,
            max_drift_squared_bits: ws.max_drift_squared.to_bits(),
            last_max_step_bits: ws.last_max_step.to_bits(),
            tables: world.resource::<Tables>().summary(),
            scene_crc: world.resource::<SceneCrc>().0,
            ring_start: beads.ring_start.clone(),
        },
        x: beads.x.clone(),
        y: beads.y.clone(),
        ref_x: ws.list.ref_x.clone(),
        ref_y: ws.list.ref_y.clone(),
        theta,
    };
    checkpoint::write(&dir, &ckpt).map_err(|e| e.to_string())
}

/// The checkpoint writer as a system (exclusive: it reads the whole state).
/// Without a run directory (output off) there is nothing to write.
pub fn checkpoint_system(world: &mut World) {
    if world.resource::<Tables>().dir().is_none() {
        return;
    }
    if let Err(message) = write_checkpoint(world) {
        let step = world.resource::<Clock>().step;
        world
            .resource_mut::<Health>()
            .raise(Fault::Output { step, message });
    }
}

/// Writes every table's buffered rows as a new part file.
pub fn flush_tables(clock: Res<Clock>, mut tables: ResMut<Tables>, mut health: ResMut<Health>) {
    if let Err(e) = tables.flush_all() {
        health.raise(Fault::Output {
            step: clock.step,
            message: e.to_string(),
        });
    }
}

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
    Analysis(String),
}

/// Progress of a running simulation, passed to the observer callback.
#[derive(Clone, Debug)]
pub struct Progress {
    /// Global step.
    pub step: u64,
    /// Total steps of all stages.
    pub total: u64,
    /// Stage index.
    pub stage: usize,
    /// Stage name.
    pub stage_name: &'static str,
}

/// Final state of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// All stages ran.
    Completed,
    /// Stopped by a fault.
    Failed,
    /// Stopped on request (SIGINT/SIGTERM) after writing a checkpoint.
    Interrupted,
}

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// How it ended.
    pub status: Status,
    /// The fault, when it failed.
    pub fault: Option<Fault>,
    /// Steps taken in this call.
    pub steps: u64,
    /// Global step at the end.
    pub final_step: u64,
    /// Beads in the tissue.
    pub beads: usize,
    /// Wall time of the stepping loop.
    pub wall: Duration,
    /// Time per set, in [`STEP_SETS`] order.
    pub set_times: [Duration; 6],
    /// Neighbour-list builds.
    pub list_builds: u64,
    /// Entries per bead of the final neighbour list (each pair counts under both beads).
    pub list_entries_per_bead: f64,
    /// Tables written: (name, parts, rows).
    pub tables: Vec<(String, u32, u64)>,
    /// The run directory, when output is on.
    pub dir: Option<PathBuf>,
    /// The in-run analysis, when the scene has one: its summary or why it failed.
    pub analysis: Option<Result<Summary, String>>,
}

impl RunReport {
    /// Throughput in bead-steps per second.
    #[must_use]
    pub fn bead_steps_per_second(&self) -> f64 {
        self.steps as f64 * self.beads as f64 / self.wall.as_secs_f64().max(1e-12)
    }

    /// A LAMMPS-style table of where the time went.
    #[must_use]
    pub fn timing_table(&self) -> String {
        let total: f64 = self.set_times.iter().map(Duration::as_secs_f64).sum();
        let mut s = String::from("section      seconds   share\n");
        for (set, d) in STEP_SETS.iter().zip(self.set_times) {
            let secs = d.as_secs_f64();
            s.push_str(&format!(
                "{:<11} {:>8.3} {:>6.1}%\n",
                format!("{set:?}"),
                secs,
                100.0 * secs / total.max(1e-12)
            ));
        }
        s
    }
}

/// Provenance recorded in the manifest.
#[derive(Clone, Debug, Default)]
pub struct RunMeta {
    /// The command line.
    pub command_line: Vec<String>,
    /// Threads of the rayon pool.
    pub threads: usize,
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
    stop: Option<Arc<std::sync::atomic::AtomicBool>>,
    resumes: Vec<u64>,
    /// Held while the run writes its directory; released on drop.
    lock: Option<RunLock>,
    lock_note: Option<String>,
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
        let existing = if overwrite {
            Existing::Replace
        } else {
            Existing::Refuse
        };
        Self::open(
            loaded,
            out,
            &OpenOptions {
                existing,
                break_lock: false,
            },
        )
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
        options: &OpenOptions,
    ) -> Result<Self, SetupError> {
        Self::build(
            loaded,
            out,
            OpenMode::New(options.existing),
            options.break_lock,
        )
    }

    /// A note when a stale lock was taken over (its holder no longer runs).
    #[must_use]
    pub fn lock_note(&self) -> Option<&str> {
        self.lock_note.as_deref()
    }

    fn build(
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
                let c = checkpoint::read(&path).map_err(|e| InitError::FromRun {
                    run: path.clone(),
                    message: e.to_string(),
                })?;
                Configuration {
                    x: c.x,
                    y: c.y,
                    ring_start: c.header.ring_start,
                    theta: c.theta,
                }
            }
        };
        let mut lock = None;
        let tables = match out {
            Some(dir) => {
                std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
                    path: dir.to_path_buf(),
                    source,
                })?;
                lock = Some(RunLock::acquire(dir, break_lock).map_err(Box::new)?);
                if dir.join("manifest.json").exists() {
                    let completed = crate::sweep::status(dir) == "completed";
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
        let mut sim = Self::from_configuration(conf, &p, side, scene.neighbour.skin, tables)?;
        if let Some((lock, note)) = lock {
            sim.lock = Some(lock);
            sim.lock_note = note;
        }
        sim.apply_overrides(loaded);
        sim.world.insert_resource(NoiseRng(noise_rng));
        sim.world.resource_mut::<SimBox>().rigid = scene.domain.is_rigid();
        sim.world.resource_mut::<Integrator>().frame = scene.frame();
        let precision = scene.output.frames.precision;
        sim.world.insert_resource(FramePrecision(precision));
        {
            let mut tables = sim.world.resource_mut::<Tables>();
            tables.register("frames", frames_schema(precision))?;
        }
        let frames = scene.output.frames.trigger.clone();
        let cells = scene.output.cells.clone().unwrap_or_else(|| frames.clone());
        sim.world.spawn((
            Probe {
                name: "frames".into(),
                trigger: frames,
            },
            FramesProbe,
        ));
        sim.world.spawn((
            Probe {
                name: "cells".into(),
                trigger: cells,
            },
            CellsProbe,
        ));
        sim.world.spawn((
            Probe {
                name: "observables".into(),
                trigger: scene.output.observables.clone(),
            },
            ObservablesProbe,
        ));
        sim.world.spawn((
            Probe {
                name: "flush".into(),
                trigger: scene.output.flush.clone(),
            },
            FlushProbe,
        ));
        sim.world.spawn((
            Probe {
                name: "checkpoint".into(),
                trigger: scene.output.checkpoint.clone(),
            },
            CheckpointProbe,
        ));
        sim.world
            .insert_resource(SceneCrc(crc32fast::hash(loaded.text.as_bytes())));
        sim.world.resource_mut::<Integrator>().max_step = scene.safety.max_step;
        sim.world.spawn((
            Probe {
                name: "overlap_check".into(),
                trigger: scene.safety.overlap_check.clone(),
            },
            OverlapProbe,
        ));
        sim.world.insert_resource(OverlapMargin(
            scene.safety.overlap_margin.unwrap_or(p.rc_rep),
        ));
        if let Some(config) = &scene.analysis {
            if matches!(mode, OpenMode::Resume) {
                // The tables of the interrupted part's analysis would be stale: they are made
                // again from the whole run when it completes.
                if let Some(dir) = out {
                    let _ = std::fs::remove_dir_all(dir.join("analysis"));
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
                    let mut q = sim.world.query::<(&CellId, &Mechanics)>();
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
                    .map_err(|e| SetupError::Analysis(e.to_string()))?;
                sim.world.resource_mut::<InRunAnalysis>().analyzer = Some(analyzer);
                sim.world.spawn((
                    Probe {
                        name: "analysis".into(),
                        trigger: config
                            .trigger
                            .clone()
                            .unwrap_or_else(|| scene.output.frames.trigger.clone()),
                    },
                    AnalysisProbe,
                ));
            }
        }
        sim.stages = scene.stages.clone();
        sim.scene = Some(loaded.clone());
        Ok(sim)
    }

    /// A world from an explicit configuration with uniform parameters `p`, no stages and no
    /// probes; the building block of [`Self::new`], and handy in tests and benchmarks.
    ///
    /// # Errors
    /// Registering the built-in tables fails (only with output on).
    pub fn from_configuration(
        conf: Configuration,
        p: &Params,
        side: f64,
        skin: f64,
        mut tables: Tables,
    ) -> Result<Self, SetupError> {
        let mut world = World::new();
        let n_cells = conf.ring_start.len() - 1;
        let n_beads = conf.x.len();
        let mut cell_of = Vec::with_capacity(n_beads);
        for a in 0..n_cells {
            let r = conf.ring_start[a]..conf.ring_start[a + 1];
            cell_of.extend(r.map(|_| a as u32));
        }
        for a in 0..n_cells {
            world.spawn((
                CellId(a as u32),
                Ring {
                    first: conf.ring_start[a],
                    len: conf.ring_start[a + 1] - conf.ring_start[a],
                },
                Polarity {
                    theta: conf.theta[a],
                },
                Mechanics {
                    k_s: p.k_s,
                    l0: p.l0,
                    pressure: p.pressure,
                },
                Motility {
                    f_mot: p.f_mot,
                    d_r: p.d_r,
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
            skin,
            noise: vec![0.0; n_cells],
            fused: true,
            ..Workspace::default()
        });
        world.insert_resource(beads);
        world.insert_resource(SimBox { side, rigid: false });
        world.insert_resource(InterCell(PairLaw {
            k_rep: p.k_rep,
            rc_rep: p.rc_rep,
            k_adh: p.k_adh,
            rc_adh: p.rc_adh,
        }));
        world.insert_resource(Integrator {
            dt: p.dt,
            drag: p.drag,
            frame: crate::scene::Frame::CentreOfMass,
            max_step: 0.5,
        });
        world.insert_resource(Clock {
            dt: p.dt,
            ..Clock::default()
        });
        world.insert_resource(NoiseRng(ChaCha8Rng::seed_from_u64(0)));
        world.insert_resource(Health::default());
        world.insert_resource(SampleOnly(false));
        world.insert_resource(InRunAnalysis::default());
        world.insert_resource(SetTimers::default());
        world.insert_resource(FramePrecision(Precision::F64));
        world.insert_resource(SceneCrc::default());
        world.insert_resource(OverlapMargin(p.rc_rep));
        tables.register("observables", observables_schema())?;
        tables.register("cells", cells_schema())?;
        world.insert_resource(tables);
        let mut schedule = Schedule::new(StepSchedule);
        schedule.set_executor(SingleThreadedExecutor::new());
        schedule.configure_sets(
            (
                Mark(0),
                StepSet::Bin,
                Mark(1),
                StepSet::Forces,
                Mark(2),
                StepSet::Integrate,
                Mark(3),
                StepSet::Constrain,
                Mark(4),
                StepSet::Observe,
                Mark(5),
                StepSet::Write,
                Mark(6),
            )
                .chain(),
        );
        for set in [
            StepSet::Bin,
            StepSet::Forces,
            StepSet::Integrate,
            StepSet::Constrain,
        ] {
            schedule.configure_sets(set.run_if(stepping));
        }
        schedule.add_systems((
            mark::<0>.in_set(Mark(0)),
            mark::<1>.in_set(Mark(1)),
            mark::<2>.in_set(Mark(2)),
            mark::<3>.in_set(Mark(3)),
            mark::<4>.in_set(Mark(4)),
            mark::<5>.in_set(Mark(5)),
            mark::<6>.in_set(Mark(6)),
        ));
        schedule.add_systems(maintain_neighbour_list.in_set(StepSet::Bin));
        schedule.add_systems(
            (gather_cells, compute_forces, freeze_wall_beads)
                .chain()
                .in_set(StepSet::Forces),
        );
        schedule.add_systems(check_walls.in_set(StepSet::Constrain));
        schedule.add_systems(
            (euler_step, rotate_polarity, advance_clock)
                .chain()
                .in_set(StepSet::Integrate),
        );
        schedule.add_systems(
            (
                check_overlap.run_if(probe_due::<OverlapProbe>),
                record_observables.run_if(probe_due::<ObservablesProbe>),
                analysis_probe.run_if(probe_due::<AnalysisProbe>),
            )
                .chain()
                .in_set(StepSet::Observe),
        );
        schedule.add_systems(
            (
                write_frames.run_if(probe_due::<FramesProbe>),
                write_cells.run_if(probe_due::<CellsProbe>),
                flush_tables.run_if(probe_due::<FlushProbe>),
                checkpoint_system.run_if(probe_due::<CheckpointProbe>),
            )
                .chain()
                .in_set(StepSet::Write),
        );
        Ok(Self {
            world,
            schedule,
            stages: Vec::new(),
            scene: None,
            meta: RunMeta::default(),
            started: None,
            stop: None,
            resumes: Vec::new(),
            lock: None,
            lock_note: None,
        })
    }

    fn apply_overrides(&mut self, loaded: &LoadedScene) {
        let overrides = loaded.scene.overrides.clone();
        let mut q = self
            .world
            .query::<(&CellId, &mut Mechanics, &mut Motility)>();
        for (id, mut m, mut mot) in q.iter_mut(&mut self.world) {
            for o in &overrides {
                if (o.first..o.first + o.count).contains(&id.0) {
                    m.k_s = o.k_s.unwrap_or(m.k_s);
                    m.l0 = o.l0.unwrap_or(m.l0);
                    m.pressure = o.pressure.unwrap_or(m.pressure);
                    mot.f_mot = o.f_mot.unwrap_or(mot.f_mot);
                    mot.d_r = o.d_r.unwrap_or(mot.d_r);
                }
            }
        }
    }

    /// Adds systems to one of the step's sets, e.g. a probe gated by [`probe_due`]. Adding to
    /// `Forces` or `Integrate` clears [`Workspace::fused`], so that the force pass and the Euler
    /// step run as separate systems with the added ones between them (a little slower).
    ///
    /// A custom analysis: the largest cell area every 100 steps, into a table of its own written
    /// through the same [`Tables`] resource as the built-in tables.
    ///
    /// ```
    /// use std::sync::Arc;
    /// use arrow_array::{Float64Array, Int64Array};
    /// use arrow_schema::{DataType, Field};
    /// use bevy_ecs::prelude::*;
    /// use tissue_ecs::{geometry, output, scene::LoadedScene, trigger::Trigger};
    /// use tissue_ecs::sim::{Simulation, StepSet};
    /// use tissue_ecs::tissue::{probe_due, Beads, Clock, Probe, Ring};
    ///
    /// #[derive(Component)]
    /// struct LargestCell;
    ///
    /// fn largest_cell(clock: Res<Clock>, beads: Res<Beads>, rings: Query<&Ring>,
    ///                 mut tables: ResMut<output::Tables>) {
    ///     let biggest = rings.iter().map(|r| {
    ///         let range = r.range();
    ///         geometry::area(&beads.x[range.clone()], &beads.y[range])
    ///     }).fold(0.0, f64::max);
    ///     let schema = output::schema(vec![Field::new("step", DataType::Int64, false),
    ///                                      Field::new("largest_area", DataType::Float64, false)]);
    ///     tables.append_columns("largest_cell", schema, vec![
    ///         Arc::new(Int64Array::from(vec![clock.step as i64])),
    ///         Arc::new(Float64Array::from(vec![biggest]))]).unwrap();
    /// }
    ///
    /// let text = "(seed: 2, box: Periodic(side: 12.0), cells: Random(count: 2, beads: 30),
    ///              stages: [Passive(steps: 300)])";
    /// let scene = LoadedScene::from_text("doc.ron".into(), text, &[]).unwrap();
    /// let mut sim = Simulation::new(&scene, None, false).unwrap();
    /// sim.world.spawn((Probe { name: "largest_cell".into(), trigger: Trigger::every(100) }, LargestCell));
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
            self.world.resource_mut::<Workspace>().fused = false;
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
    /// finishes (flushes tables, writes the manifest) whether or not a fault stopped it.
    ///
    /// # Errors
    /// Writing the manifest failed; a fault inside the run is reported in the [`RunReport`].
    pub fn run(&mut self, observe: &mut dyn FnMut(&Progress)) -> Result<RunReport, OutputError> {
        self.started.get_or_insert_with(chrono::Utc::now);
        self.write_manifest("running", None, None)?;
        let total: u64 = self.stages.iter().map(Stage::steps).sum();
        let n_beads = self.world.resource::<Beads>().len();
        let t0 = Instant::now();
        let mut last_report = Instant::now();
        let steps_before = self.world.resource::<Clock>().step;
        let stages = self.stages.clone();
        self.world.resource_mut::<SetTimers>().totals = [Duration::ZERO; 6];
        let mut fault = None;
        let mut interrupted = false;
        if steps_before == 0 && self.resumes.is_empty() {
            if let Some(first) = stages.first() {
                self.enter_stage(0, first.is_active());
            }
            self.sample_now();
            fault = self.world.resource::<Health>().fault.clone();
            if fault.is_none()
                && self.world.resource::<Tables>().dir().is_some()
                && let Err(message) = write_checkpoint(&mut self.world)
            {
                fault = Some(Fault::Output { step: 0, message });
            }
        }
        let mut stage_end = 0u64;
        'stages: for (k, stage) in stages.iter().enumerate() {
            let stage_first = stage_end;
            stage_end += stage.steps();
            if fault.is_some() {
                break;
            }
            let now = self.world.resource::<Clock>().step;
            if now >= stage_end {
                continue; // done before a resume
            }
            if now == stage_first {
                self.enter_stage(k, stage.is_active());
            }
            while self.world.resource::<Clock>().step < stage_end {
                self.schedule.run(&mut self.world);
                if let Some(f) = &self.world.resource::<Health>().fault {
                    fault = Some(f.clone());
                    break 'stages;
                }
                if self
                    .stop
                    .as_ref()
                    .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
                {
                    interrupted = true;
                    if self.world.resource::<Tables>().dir().is_some()
                        && let Err(message) = write_checkpoint(&mut self.world)
                    {
                        let step = self.world.resource::<Clock>().step;
                        fault = Some(Fault::Output { step, message });
                    }
                    break 'stages;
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
        let wall = t0.elapsed();
        let mut analysis = {
            let mut a = self.world.resource_mut::<InRunAnalysis>();
            match (a.analyzer.take(), a.error.take()) {
                (_, Some(e)) => Some(Err(e)),
                (Some(analyzer), None) => Some(analyzer.finish().map_err(|e| e.to_string())),
                (None, None) => None,
            }
        };
        let flush = self.world.resource_mut::<Tables>().finish();
        if let (Err(e), None) = (&flush, &fault) {
            fault = Some(Fault::Output {
                step: self.world.resource::<Clock>().step,
                message: e.to_string(),
            });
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
            analysis =
                Some(crate::analysis::run::analyze(&dir, config, None).map_err(|e| e.to_string()));
        }
        let clock = *self.world.resource::<Clock>();
        let status = match (&fault, interrupted) {
            (Some(_), _) => Status::Failed,
            (None, true) => Status::Interrupted,
            (None, false) => Status::Completed,
        };
        let report = RunReport {
            status,
            fault: fault.clone(),
            steps: clock.step - steps_before,
            final_step: clock.step,
            beads: n_beads,
            wall,
            set_times: self.world.resource::<SetTimers>().totals,
            list_builds: self.world.resource::<Workspace>().list.builds,
            list_entries_per_bead: self.world.resource::<Workspace>().list.len() as f64
                / n_beads.max(1) as f64,
            tables: self.world.resource::<Tables>().summary(),
            dir: self.world.resource::<Tables>().dir().map(Path::to_path_buf),
            analysis,
        };
        let name = match status {
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
            Status::Completed => "completed",
        };
        self.write_manifest(name, fault.as_ref(), Some(&report))?;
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
    /// and one message per newer checkpoint that was refused (damaged, or of another scene).
    ///
    /// # Errors
    /// No manifest, a manifest without its scene, no intact checkpoint, or unusable files.
    pub fn resume(dir: &Path) -> Result<(Self, Vec<String>), SetupError> {
        Self::resume_with(dir, false)
    }

    /// As [`Self::resume`]; `break_lock` takes over a lock held from another host.
    ///
    /// # Errors
    /// As [`Self::resume`], and [`SetupError::Locked`] when another process writes the run.
    pub fn resume_with(dir: &Path, break_lock: bool) -> Result<(Self, Vec<String>), SetupError> {
        let resume_err = |m: String| SetupError::Resume(dir.to_path_buf(), m);
        let text = std::fs::read_to_string(dir.join("manifest.json"))
            .map_err(|e| resume_err(format!("cannot read manifest.json: {e}")))?;
        let manifest: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| resume_err(format!("manifest.json is not valid JSON: {e}")))?;
        let field = |k: &str| manifest[k].as_str().map(str::to_string);
        let scene_text = field("scene_text")
            .ok_or_else(|| resume_err("the manifest has no scene_text".into()))?;
        let scene_file = field("scene_file").unwrap_or_else(|| "scene.ron".into());
        let mut loaded = LoadedScene::from_text(PathBuf::from(&scene_file), &scene_text, &[])
            .map_err(|e| resume_err(format!("the recorded scene no longer loads: {e}")))?;
        if let Some(base) = field("scene_dir") {
            loaded.base_dir = PathBuf::from(base);
        }
        let beads_expected = manifest["beads"].as_u64().unwrap_or(0) as usize;
        let (ckpt, refused) =
            checkpoint::latest_valid(dir, crc32fast::hash(scene_text.as_bytes()), beads_expected);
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
        sim.started = field("start_time")
            .and_then(|t| chrono::DateTime::parse_from_rfc3339(&t).ok())
            .map(|t| t.with_timezone(&chrono::Utc));
        sim.resumes = manifest["resumed_from_steps"]
            .as_array()
            .map(|v| v.iter().filter_map(serde_json::Value::as_u64).collect())
            .unwrap_or_default();
        sim.resumes.push(ckpt.header.step);
        sim.restore(&ckpt).map_err(resume_err)?;
        Ok((sim, refused))
    }

    /// Puts the state of a checkpoint into the world and cuts the tables back to it.
    fn restore(&mut self, c: &Checkpoint) -> Result<(), String> {
        let h = &c.header;
        {
            let mut beads = self.world.resource_mut::<Beads>();
            if beads.len() != c.x.len() || beads.cells() != c.theta.len() {
                return Err("the checkpoint's tissue size differs from the scene's".into());
            }
            beads.x.clone_from(&c.x);
            beads.y.clone_from(&c.y);
        }
        let mut q = self.world.query::<(&CellId, &mut Polarity)>();
        for (id, mut p) in q.iter_mut(&mut self.world) {
            p.theta = c.theta[id.0 as usize];
        }
        {
            let mut clock = self.world.resource_mut::<Clock>();
            clock.step = h.step;
            clock.stage = h.stage;
            clock.stage_start = h.stage_start;
            clock.active = h.active;
        }
        let seed: [u8; 32] = h
            .rng_seed
            .as_slice()
            .try_into()
            .map_err(|_| "the checkpoint's generator seed is not 32 bytes".to_string())?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(h.rng_stream);
        rng.set_word_pos(
            h.rng_word_pos
                .parse::<u128>()
                .map_err(|_| "the checkpoint's generator position is unreadable".to_string())?,
        );
        self.world.insert_resource(NoiseRng(rng));
        let radius = self.world.resource::<InterCell>().0.rc_adh;
        let skin = self.world.resource::<Workspace>().skin;
        let side = self.world.resource::<SimBox>().search_side(radius + skin);
        let cell_of = self.world.resource::<Beads>().cell.clone();
        let mut ws = self.world.resource_mut::<Workspace>();
        let ws = &mut *ws;
        if c.ref_x.is_empty() {
            ws.list = crate::neighbour::NeighbourList::default();
        } else {
            // The list is a deterministic function of the positions it was built from: rebuilding
            // from them gives the same entries in the same order as the run that never stopped.
            build_verlet_list(
                &mut ws.list,
                &mut ws.bins,
                &c.ref_x,
                &c.ref_y,
                &cell_of,
                side,
                radius + ws.skin,
            );
        }
        ws.list.builds = h.list_builds;
        ws.max_drift_squared = f64::from_bits(h.max_drift_squared_bits);
        ws.last_max_step = f64::from_bits(h.last_max_step_bits);
        self.world
            .resource_mut::<Tables>()
            .restore(&h.tables)
            .map_err(|e| e.to_string())
    }

    /// The scene's stages.
    #[must_use]
    pub fn stages(&self) -> &[Stage] {
        &self.stages
    }

    fn write_manifest(
        &self,
        status: &str,
        fault: Option<&Fault>,
        report: Option<&RunReport>,
    ) -> Result<(), OutputError> {
        let tables = self.world.resource::<Tables>();
        let Some(dir) = tables.dir() else {
            return Ok(());
        };
        let mut first = 0u64;
        let stages: Vec<serde_json::Value> = self
            .stages
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let v = serde_json::json!({
                    "index": k, "kind": s.name(), "steps": s.steps(),
                    "first_step": first + 1, "last_step": first + s.steps(),
                });
                first += s.steps();
                v
            })
            .collect();
        let beads = self.world.resource::<Beads>();
        let scene = self.scene.as_ref();
        let value = serde_json::json!({
            "format": "tissue-ecs run",
            "format_version": 1,
            "crate_version": env!("CARGO_PKG_VERSION"),
            "status": status,
            "message": fault.map(ToString::to_string),
            "scene_file": scene.map(|s| s.file.display().to_string()),
            "scene_text": scene.map(|s| s.text.clone()),
            "sets": scene.map(|s| s.sets.clone()),
            "scene_dir": scene.map(|s| s.base_dir.display().to_string()),
            "resumed_from_steps": self.resumes,
            "scene": scene.and_then(|s| serde_json::to_value(&s.scene).ok()),
            "seed": scene.map(|s| s.scene.seed),
            "params": scene.map(|s| s.params),
            "box_side": self.world.resource::<SimBox>().side,
            "box_kind": if self.world.resource::<SimBox>().rigid { "rigid" } else { "periodic" },
            "cells": beads.cells(),
            "beads": beads.len(),
            "stages": stages,
            "command_line": self.meta.command_line,
            "threads": self.meta.threads,
            "start_time": self.started.map(|t| t.to_rfc3339()),
            "end_time": report.map(|_| chrono::Utc::now().to_rfc3339()),
            "steps_done": report.map(|r| r.steps),
            "wall_seconds": report.map(|r| r.wall.as_secs_f64()),
            "bead_steps_per_second": report.map(RunReport::bead_steps_per_second),
            "tables": tables.summary().iter().map(|(n, p, r)| serde_json::json!({"name": n, "parts": p, "rows": r})).collect::<Vec<_>>(),
        });
        output::write_json_atomic(&dir.join("manifest.json"), &value)
    }
}
