//! The step schedule: its ordered sets, the built-in systems in them, and the set timers.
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
//! StepSet::Topology   grow_cells, apply_edits   growth law (scene `growth`), then queued edits
//! StepSet::Observe    check_overlap, record_observables,      on their triggers, at the new t
//!                     user probes
//! StepSet::Write      write_frames, write_cells, flush_tables on their triggers
//! ```
//!
//! By default `compute_forces` also takes the Euler step, in the same parallel pass
//! ([`kernels::forces_and_euler`](tissue_ecs_kernels::kernels::forces_and_euler), the same bits), and `euler_step` and `freeze_wall_beads`
//! only check what it measured; [`Simulation::add_systems`](crate::sim::Simulation::add_systems) into `Forces` or `Integrate` turns
//! that off ([`StepParams::fused`](tissue_ecs_model::tissue::StepParams::fused)), so a system added there sees the forces before the move.
//!
//! The parallel systems (list build, forces, Euler step) run their rayon loops through
//! [`tissue_ecs_kernels::par::region`], which keeps idle workers awake until the next one; a user's heavy
//! system can do the same. The fused force pass hands its shares to those waiting workers
//! directly ([`tissue_ecs_kernels::par::fork`]).
//!
//! Before the first step the driver runs `Observe` and `Write` alone once, at `t = 0`, so the
//! initial configuration is sampled by every trigger that fires at 0 (see [`tissue_ecs_model::trigger`]).

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};

use crate::systems::*;
use crate::topology;
use tissue_ecs_model::tissue::probe_due;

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
    /// Changes to the tissue: the growth law, then the queued edits ([`crate::topology`]).
    Topology,
    /// Probes: analysis on triggers.
    Observe,
    /// Writers: output on triggers.
    Write,
}

/// Number of sets of the step.
pub const SETS: usize = 7;

/// The sets in order.
pub const STEP_SETS: [StepSet; SETS] = [
    StepSet::Bin,
    StepSet::Forces,
    StepSet::Integrate,
    StepSet::Constrain,
    StepSet::Topology,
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
    pub totals: [Duration; SETS],
}

impl Default for SetTimers {
    fn default() -> Self {
        Self {
            last: Instant::now(),
            totals: [Duration::ZERO; SETS],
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

fn edits_queued(edits: Res<topology::TissueEdits>) -> bool {
    !edits.is_empty()
}

fn stepping(s: Res<SampleOnly>) -> bool {
    !s.0
}

/// The step schedule on the single-threaded executor: the sets chained, with a timing mark
/// between each two, and the built-in systems in their sets. Only `Observe` and `Write` run while
/// [`SampleOnly`] is set.
#[must_use]
pub fn step_schedule() -> Schedule {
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
            StepSet::Topology,
            Mark(5),
            StepSet::Observe,
            Mark(6),
            StepSet::Write,
            Mark(7),
        )
            .chain(),
    );
    for set in [
        StepSet::Bin,
        StepSet::Forces,
        StepSet::Integrate,
        StepSet::Constrain,
        StepSet::Topology,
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
        mark::<7>.in_set(Mark(7)),
    ));
    schedule.add_systems(maintain_neighbour_list.in_set(StepSet::Bin));
    schedule.add_systems(
        (gather_cells, compute_forces, freeze_wall_beads)
            .chain()
            .in_set(StepSet::Forces),
    );
    schedule.add_systems(check_walls.in_set(StepSet::Constrain));
    schedule.add_systems(
        (
            topology::grow_cells.run_if(topology::growth_due),
            topology::apply_edits.run_if(edits_queued),
        )
            .chain()
            .in_set(StepSet::Topology),
    );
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
    schedule
}
