//! The built-in systems of the step: physics (list, forces, move, polarity, clock, walls),
//! probes (observables, interpenetration, in-run analysis) and writers (frames, cells, flush,
//! checkpoint). [`crate::schedule::step_schedule`] puts each in its set.

use std::path::{Path, PathBuf};

use bevy_ecs::prelude::*;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::checkpoint;
use tissue_ecs_analysis::pipeline::{Analyzer, Roster};
use tissue_ecs_kernels::kernels::{self, RingConstants};
use tissue_ecs_kernels::neighbour::build_verlet_list;
use tissue_ecs_model::observe::{
    cell_geometry, cells_columns, frames_columns, observables_columns, tissue_observables,
};
use tissue_ecs_model::output::Precision;
use tissue_ecs_model::output::{Columns, Tables};
use tissue_ecs_model::tissue::*;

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
    params: Res<StepParams>,
    mut state: ResMut<StepState>,
    mut ws: ResMut<Workspace>,
) {
    let (ws, state) = (&mut *ws, &mut *state);
    let skin = params.skin;
    // The drift is measured from the references rounded to f32, which are within `ref_error`
    // of the build's positions.
    let allowed = (0.5 * skin - ws.list.ref_error).max(0.0);
    if state.list_builds == 0 || state.max_drift_squared > allowed * allowed {
        state.max_drift_squared = 0.0;
        tissue_ecs_kernels::par::region(|| {
            build_verlet_list(
                &mut ws.list,
                &mut ws.bins,
                &beads.x,
                &beads.y,
                &beads.cell,
                sbox.search_side(params.law.rc_adh + skin),
                params.law.rc_adh + skin,
            );
        });
        state.ref_x.clone_from(&beads.x);
        state.ref_y.clone_from(&beads.y);
        state.list_builds += 1;
    }
}

/// Rigid walls, part 1 (MODEL.md 3): a bead closer than rc_rep to a wall is not moved in this
/// step, so its force is zeroed before the Euler step (the frame is `Lab` with walls, so a zero
/// force is a zero move).
pub fn freeze_wall_beads(
    beads: Res<Beads>,
    sbox: Res<SimBox>,
    params: Res<StepParams>,
    pass: Res<PassResult>,
    mut ws: ResMut<Workspace>,
) {
    // The fused pass freezes wall beads itself (and has already moved the others).
    if !sbox.rigid || pass.moved.is_some() {
        return;
    }
    let ws = &mut *ws;
    kernels::freeze_near_walls(
        (&beads.x, &beads.y),
        (&mut ws.fx, &mut ws.fy),
        sbox.side,
        params.law.rc_rep,
    );
}

/// Rigid walls, part 2: a bead that left the box (a step longer than rc_rep towards a wall)
/// stops the run with the step, cell and bead.
pub fn check_walls(
    clock: Res<Clock>,
    beads: Res<Beads>,
    ids: Res<CellIds>,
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
            cell: ids.id(beads.cell[i]),
            x: beads.x[i],
            y: beads.y[i],
        });
    }
}

/// Copies per-cell mechanics, the motility magnitude (zero in passive stages) and the polarity
/// angle into the workspace (the force pass turns the angle into the motility force).
pub fn gather_cells(
    clock: Res<Clock>,
    cells: Query<(&Slot, &Mechanics, &Motility, &Polarity)>,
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
/// [`StepParams::fused`](tissue_ecs_model::tissue::StepParams::fused) is set (the default unless systems were added to the `Forces` or
/// `Integrate` sets), it also takes the Euler step in the same parallel pass
/// ([`kernels::forces_and_euler`]), leaving [`euler_step`] only its checks; the result is the
/// same to the bit.
pub fn compute_forces(
    mut beads: ResMut<Beads>,
    params: Res<StepParams>,
    sbox: Res<SimBox>,
    mut pass: ResMut<PassResult>,
    mut ws: ResMut<Workspace>,
) {
    let ws = &mut *ws;
    let centre_of_mass = params.frame == tissue_ecs_model::tissue::Frame::CentreOfMass;
    // A parallel region only after a list build (most steps have nothing to rederive).
    if !ws.blocks.is_current(&ws.list, &ws.groups) {
        let (blocks, list) = (&mut ws.blocks, &ws.list);
        tissue_ecs_kernels::par::region(|| blocks.rebuild(list, beads.layout(), &ws.groups));
    }
    if params.fused {
        // The beads' packed positions are where the last pass moved them unless something else
        // changed the beads since (a user system, a restore: bevy's change detection sees it).
        let packed = ws.scratch.packed && !beads.is_changed();
        let beads = &mut *beads;
        let inputs = kernels::ForceInputs {
            layout: kernels::RingLayout {
                starts: &beads.ring_start,
            },
            constants: &ws.constants,
            groups: &ws.groups,
            list: &ws.list,
            blocks: &ws.blocks,
            law: &params.law,
        };
        let euler = kernels::EulerParams {
            scale: params.dt / params.drag,
            centre_of_mass,
            walls: sbox.rigid.then_some((sbox.side, params.law.rc_rep)),
        };
        let (positions, forces) = (
            (&mut beads.x[..], &mut beads.y[..]),
            (&mut ws.fx[..], &mut ws.fy[..]),
        );
        let reference = (&ws.list.ref32_x[..], &ws.list.ref32_y[..]);
        // Not a region: the pass hands its shares to the waiting spinners (`par::fork`).
        let stats = kernels::forces_and_euler(
            positions,
            inputs,
            &mut ws.scratch,
            forces,
            reference,
            euler,
            packed,
        );
        pass.net_force = if centre_of_mass {
            stats.net
        } else {
            (0.0, 0.0)
        };
        pass.moved = Some(stats);
        return;
    }
    let inputs = kernels::ForceInputs {
        layout: beads.layout(),
        constants: &ws.constants,
        groups: &ws.groups,
        list: &ws.list,
        blocks: &ws.blocks,
        law: &params.law,
    };
    let (positions, forces) = (
        (&beads.x[..], &beads.y[..]),
        (&mut ws.fx[..], &mut ws.fy[..]),
    );
    let net = tissue_ecs_kernels::par::region(|| {
        kernels::all_forces(positions, inputs, &mut ws.scratch, forces)
    });
    pass.net_force = if centre_of_mass { net } else { (0.0, 0.0) };
}

/// Overdamped Euler step `r += dt/c (F - <F>)` (unless [`compute_forces`] already took it);
/// flags non-finite positions and jumps.
pub fn euler_step(
    mut beads: ResMut<Beads>,
    ws: Res<Workspace>,
    mut pass: ResMut<PassResult>,
    mut state: ResMut<StepState>,
    params: Res<StepParams>,
    (clock, ids): (Res<Clock>, Res<CellIds>),
    mut health: ResMut<Health>,
) {
    let n = beads.x.len();
    let scale = params.dt / params.drag;
    let net_force = pass.net_force;
    let (mx, my) = (net_force.0 / n as f64, net_force.1 / n as f64);
    let stats = match pass.moved.take() {
        Some(stats) => stats,
        None => {
            let beads = &mut *beads;
            let (fx, fy) = (&ws.fx, &ws.fy);
            let (rx, ry) = (&ws.list.ref32_x, &ws.list.ref32_y);
            // Per chunk: (largest squared step, largest squared drift since the last list
            // build, and a sum that is finite exactly when every new position is).
            let chunks: Vec<(f64, f64, f64)> = tissue_ecs_kernels::par::region(|| {
                beads
                    .x
                    .par_chunks_mut(BEAD_CHUNK)
                    .zip(beads.y.par_chunks_mut(BEAD_CHUNK))
                    .enumerate()
                    .with_max_len(tissue_ecs_kernels::par::job_len(2))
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
            kernels::StepStats::from_parts(net_force, chunks)
        }
    };
    let (fx, fy) = (&ws.fx, &ws.fy);
    let (big, finite) = (stats.max_step_squared, stats.finite);
    let drift_max = state.max_drift_squared.max(stats.max_drift_squared);
    if !finite {
        let bad = (0..n)
            .find(|&i| !(beads.x[i].is_finite() && beads.y[i].is_finite()))
            .unwrap_or(0);
        health.raise(Fault::NonFinite {
            step: clock.step + 1,
            bead: bad,
            cell: ids.id(beads.cell[bad]),
        });
    }
    let last_max_step = big.sqrt();
    if last_max_step > params.max_step {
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
            cell: ids.id(beads.cell[at]),
            distance: last_max_step,
            bound: params.max_step,
        });
    }
    state.max_drift_squared = drift_max;
    state.last_max_step = last_max_step;
}

/// Rotational diffusion of the polarity, `theta += sqrt(2 D_r dt) xi`, in active stages only.
/// The Gaussian draws are taken in cell order from one stream, so the result does not depend on
/// query order or threads.
pub fn rotate_polarity(
    now: Now,
    mut rng: ResMut<NoiseRng>,
    mut ws: ResMut<Workspace>,
    mut cells: Query<(&Slot, &Motility, &mut Polarity)>,
) {
    if !now.clock.active {
        return;
    }
    let rng = &mut rng.0;
    let noise = &mut ws.noise;
    for xi in noise.iter_mut() {
        *xi = StandardNormal.sample(rng);
    }
    let dt = now.params.dt;
    for (id, mot, mut pol) in &mut cells {
        pol.theta += (2.0 * mot.d_r * dt).sqrt() * noise[id.0 as usize];
    }
}

/// `t += 1`.
pub fn advance_clock(mut clock: ResMut<Clock>) {
    clock.step += 1;
}

fn rest_lengths(cells: &Query<(&Slot, &Mechanics)>, n: usize) -> Vec<f64> {
    let mut l0 = vec![0.0; n];
    for (id, m) in cells {
        l0[id.0 as usize] = m.l0;
    }
    l0
}

/// Writes a batch of a built-in table; a failure is a fault of the run.
fn write_table(step: u64, tables: &mut Tables, health: &mut Health, name: &str, cols: Columns) {
    if let Err(e) = tables.write(name, cols) {
        health.output_failed(step, &e);
    }
}

/// Appends one row of tissue observables.
pub fn record_observables(
    now: Now,
    beads: Res<Beads>,
    sbox: Res<SimBox>,
    state: Res<StepState>,
    cells: Query<(&Slot, &Mechanics)>,
    mut tables: ResMut<Tables>,
    mut health: ResMut<Health>,
) {
    let l0 = rest_lengths(&cells, beads.cells());
    let geo = cell_geometry(&beads, &l0);
    let o = tissue_observables(&geo, beads.len(), sbox.side);
    let cols = observables_columns(now.columns(1), &o, &state);
    write_table(now.step(), &mut tables, &mut health, "observables", cols);
}

/// Appends the bead positions of the current step.
pub fn write_frames(
    now: Now,
    beads: Res<Beads>,
    ids: Res<CellIds>,
    precision: Res<FramePrecision>,
    mut tables: ResMut<Tables>,
    mut health: ResMut<Health>,
) {
    let cols = frames_columns(now.columns(beads.len()), &beads, &ids.of_slot, precision.0);
    write_table(now.step(), &mut tables, &mut health, "frames", cols);
}

/// Appends the per-cell table of the current step.
pub fn write_cells(
    now: Now,
    beads: Res<Beads>,
    ids: Res<CellIds>,
    cells: Query<(&Slot, &Mechanics)>,
    polarity: Query<(&Slot, &Polarity)>,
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
    let cols = cells_columns(now.columns(n), &geo, &theta, &ids.of_slot);
    write_table(now.step(), &mut tables, &mut health, "cells", cols);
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
    ids: Res<CellIds>,
    margin: Res<OverlapMargin>,
    mut health: ResMut<Health>,
) {
    if let Some(o) = crate::overlap::first_overlap(&beads, sbox.search_side(margin.0), margin.0) {
        health.raise(Fault::Overlap {
            step: clock.step,
            bead: o.bead,
            cell: ids.id(o.cell),
            other: ids.id(o.other),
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
    pub error: Option<tissue_ecs_analysis::run::AnalyzeError>,
    /// A resumed run cannot continue the samples of the run before it: when it completes, this
    /// analysis runs on its written tables instead (the same tables, [`tissue_ecs_analysis::run`]).
    pub after_resume: Option<tissue_ecs_analysis::pipeline::AnalysisConfig>,
}

/// Feeds the current configuration to the in-run [`Analyzer`]: the cells (centres, areas,
/// shape indices, as the `cells` table has them) and the bead frame, rings in ascending id
/// order as the tables have them (a changing tissue's slots are not: the frame is reordered).
pub fn analysis_probe(
    now: Now,
    beads: Res<Beads>,
    ids: Res<CellIds>,
    cells: Query<(&Slot, &Mechanics)>,
    mut analysis: ResMut<InRunAnalysis>,
) {
    let InRunAnalysis {
        analyzer, error, ..
    } = &mut *analysis;
    let Some(a) = analyzer.as_mut().filter(|_| error.is_none()) else {
        return;
    };
    let (step, stage, time) = (now.step() as i64, now.clock.stage as i32, now.time());
    let l0 = rest_lengths(&cells, beads.cells());
    let ascending = ids.of_slot.windows(2).all(|w| w[0] < w[1]);
    let pushed = if ascending {
        let roster = Roster {
            ids: &ids.of_slot,
            l0: &l0,
        };
        a.push_sample(step, stage, time, &beads, roster)
    } else {
        let mut order: Vec<usize> = (0..beads.cells()).collect();
        order.sort_unstable_by_key(|&s| ids.of_slot[s]);
        let sorted = tissue_ecs_model::tissue::reordered(&beads, &order);
        let ids: Vec<u32> = order.iter().map(|&s| ids.of_slot[s]).collect();
        let l0: Vec<f64> = order.iter().map(|&s| l0[s]).collect();
        let roster = Roster { ids: &ids, l0: &l0 };
        a.push_sample(step, stage, time, &sorted, roster)
    };
    if let Err(e) = pushed {
        *error = Some(tissue_ecs_analysis::run::AnalyzeError::InRun(Some(step), e));
    }
}

/// Marker of the checkpoint writer.
#[derive(Component)]
pub struct CheckpointProbe;

/// Flushes every table, then writes a checkpoint of the world's state into the run directory.
///
/// # Errors
/// Flushing or writing fails (the previous checkpoints stay).
pub fn write_checkpoint(world: &mut World) -> Result<PathBuf, checkpoint::CheckpointError> {
    world.resource_mut::<Tables>().flush_all()?;
    let dir = world
        .resource::<Tables>()
        .dir()
        .map(Path::to_path_buf)
        .ok_or(checkpoint::CheckpointError::NoRunDir)?;
    checkpoint::write(&dir, &crate::state::SavedState::capture(world))
}

/// The checkpoint writer as a system (exclusive: it reads the whole state).
/// Without a run directory (output off) there is nothing to write.
pub fn checkpoint_system(world: &mut World) {
    if world.resource::<Tables>().dir().is_none() {
        return;
    }
    if let Err(e) = write_checkpoint(world) {
        let step = world.resource::<Clock>().step;
        world.resource_mut::<Health>().output_failed(step, &e);
    }
}

/// Writes every table's buffered rows as a new part file.
pub fn flush_tables(clock: Res<Clock>, mut tables: ResMut<Tables>, mut health: ResMut<Health>) {
    if let Err(e) = tables.flush_all() {
        health.output_failed(clock.step, &e);
    }
}
