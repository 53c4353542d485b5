//! The saved state: everything a run needs to continue, as one type that a checkpoint serialises
//! whole ([`crate::checkpoint`] frames it). What is not in it is configuration, read again from
//! the scene, or scratch, rebuilt from it ([`tissue_ecs_model::tissue::Workspace`]).
//!
//! [`SavedState::capture`] reads it from a world and [`SavedState::restore`] puts it back, so a
//! system that changes a saved component (a cell's [`Mechanics`], say) survives a resume without
//! either side naming it.

use bevy_ecs::prelude::*;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::topology::{CellRecord, TopologyRng};
use tissue_ecs_model::output::Tables;
use tissue_ecs_model::tissue::{
    Beads, CellId, CellIds, CellState, Clock, NoiseRng, Ring, SceneCrc, SimBox, StepParams,
    StepState, Workspace,
};

/// Where a run stands: the clock of [`Clock`] without its configuration (`dt`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SavedClock {
    /// Global step.
    pub step: u64,
    /// Stage index.
    pub stage: u32,
    /// Global step at which the stage started.
    pub stage_start: u64,
    /// Whether the stage is active.
    pub active: bool,
}

/// One cell: its entity's saved components.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SavedCell {
    /// [`CellId`].
    pub id: u32,
    /// [`Ring`]: its beads in [`SavedState::x`], [`SavedState::y`].
    pub ring: Ring,
    /// Its per-cell components ([`CellState`]: on the wire, in its fields' order).
    pub state: CellState,
}

/// Everything a run needs to continue to the bit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SavedState {
    /// The clock.
    pub clock: SavedClock,
    /// The polarity noise's generator (seed, stream and position).
    pub noise: ChaCha8Rng,
    /// The generator of the tissue's changes ([`TopologyRng`]).
    pub topology: ChaCha8Rng,
    /// The id the next new cell gets ([`CellIds::next`]).
    pub next_id: u32,
    /// The neighbour list's reference positions, build count and drift, and the last step's
    /// largest move.
    pub step: StepState,
    /// Per table: name, parts written, rows written (a resume cuts every table back to them).
    pub tables: Vec<(String, u32, u64)>,
    /// CRC-32 of the scene text the run was started with.
    pub scene_crc: u32,
    /// The cells, in [`Slot`](tissue_ecs_model::tissue::Slot) order.
    pub cells: Vec<SavedCell>,
    /// Bead x, each cell's ring contiguous as its [`Ring`] says.
    pub x: Vec<f64>,
    /// Bead y.
    pub y: Vec<f64>,
}

impl SavedState {
    /// The state of `world` now (the tables' counts as they stand: flush them first for a
    /// checkpoint whose parts hold exactly its rows).
    #[must_use]
    pub fn capture(world: &mut World) -> Self {
        // The records of an edit batch, in slot order: their rings tile the bead arrays.
        let records = crate::topology::records(world);
        let beads = records.iter().map(|r| r.1.x.len()).sum();
        let (mut x, mut y) = (Vec::with_capacity(beads), Vec::with_capacity(beads));
        let mut cells = Vec::with_capacity(records.len());
        for (_, r) in records {
            let ring = Ring {
                first: x.len() as u32,
                len: r.x.len() as u32,
            };
            x.extend_from_slice(&r.x);
            y.extend_from_slice(&r.y);
            cells.push(SavedCell {
                id: r.id,
                ring,
                state: r.state,
            });
        }
        let clock = world.resource::<Clock>();
        Self {
            clock: SavedClock {
                step: clock.step,
                stage: clock.stage,
                stage_start: clock.stage_start,
                active: clock.active,
            },
            noise: world.resource::<NoiseRng>().0.clone(),
            topology: world.resource::<TopologyRng>().0.clone(),
            next_id: world.resource::<CellIds>().next,
            step: world.resource::<StepState>().clone(),
            tables: world.resource::<Tables>().summary(),
            scene_crc: world.resource::<SceneCrc>().0,
            cells,
            x,
            y,
        }
    }

    /// The bead count the state describes.
    #[must_use]
    pub fn beads(&self) -> usize {
        self.x.len()
    }

    /// `ring_start[a] .. ring_start[a + 1]` are the beads of cell `a`, as [`Beads::ring_start`].
    #[must_use]
    pub fn ring_start(&self) -> Vec<u32> {
        let mut starts: Vec<u32> = self.cells.iter().map(|c| c.ring.first).collect();
        starts.push(self.x.len() as u32);
        starts
    }

    /// What makes the state unusable, if anything: arrays of unequal length, ids repeated or not
    /// below the next id, rings that do not tile the beads in order (each at least 3), reference
    /// positions of another size.
    #[must_use]
    pub fn inconsistency(&self) -> Option<String> {
        let n = self.x.len();
        if self.y.len() != n {
            return Some(format!("{n} bead x but {} bead y", self.y.len()));
        }
        let mut next = 0u64;
        let mut seen = std::collections::HashSet::new();
        for (k, c) in self.cells.iter().enumerate() {
            if c.id >= self.next_id || !seen.insert(c.id) {
                return Some(format!(
                    "cell {k} has id {}, repeated or not below the next id {}",
                    c.id, self.next_id
                ));
            }
            if u64::from(c.ring.first) != next || c.ring.len < 3 {
                return Some(format!(
                    "cell {k}'s ring (first {}, {} beads) does not follow the one before",
                    c.ring.first, c.ring.len
                ));
            }
            next += u64::from(c.ring.len);
        }
        if next != n as u64 {
            return Some(format!("the rings hold {next} beads, the arrays {n}"));
        }
        let refs = self.step.ref_x.len();
        if (refs != 0 && refs != n) || self.step.ref_y.len() != refs {
            return Some("the neighbour list's reference positions are of another size".into());
        }
        None
    }

    /// Puts the state into `world`: its tissue (cells that are in both keep their entities,
    /// others are despawned or spawned: the saved tissue may have grown), the clock and the
    /// generators; rebuilds the neighbour list from the saved reference positions (the same
    /// entries in the same order as in the run that never stopped) and cuts the tables back.
    ///
    /// # Errors
    /// The state is inconsistent, or a table cannot be cut back.
    pub fn restore(&self, world: &mut World) -> Result<(), RestoreError> {
        if let Some(why) = self.inconsistency() {
            return Err(RestoreError::Inconsistent(why));
        }
        let by_id: std::collections::HashMap<u32, Entity> = world
            .query::<(Entity, &CellId)>()
            .iter(world)
            .map(|(e, id)| (id.0, e))
            .collect();
        let cells = self
            .cells
            .iter()
            .map(|c| {
                let r = c.ring.range();
                let record = CellRecord {
                    id: c.id,
                    state: c.state,
                    x: self.x[r.clone()].to_vec(),
                    y: self.y[r].to_vec(),
                };
                (by_id.get(&c.id).copied(), record)
            })
            .collect();
        crate::topology::install(world, cells, self.next_id);
        {
            let mut clock = world.resource_mut::<Clock>();
            clock.step = self.clock.step;
            clock.stage = self.clock.stage;
            clock.stage_start = self.clock.stage_start;
            clock.active = self.clock.active;
        }
        world.insert_resource(NoiseRng(self.noise.clone()));
        world.insert_resource(TopologyRng(self.topology.clone()));
        let params = world.resource::<StepParams>();
        let (radius, skin) = (params.law.rc_adh, params.skin);
        let side = world.resource::<SimBox>().search_side(radius + skin);
        let cell_of = world.resource::<Beads>().cell.clone();
        {
            let mut ws = world.resource_mut::<Workspace>();
            let ws = &mut *ws;
            if self.step.ref_x.is_empty() {
                ws.list = tissue_ecs_kernels::neighbour::NeighbourList::default();
            } else {
                tissue_ecs_kernels::neighbour::build_verlet_list(
                    &mut ws.list,
                    &mut ws.bins,
                    &self.step.ref_x,
                    &self.step.ref_y,
                    &cell_of,
                    side,
                    radius + skin,
                );
            }
        }
        world.insert_resource(self.step.clone());
        Ok(world.resource_mut::<Tables>().restore(&self.tables)?)
    }
}

/// Why a saved state could not be put into a world.
#[derive(Debug, thiserror::Error)]
pub enum RestoreError {
    /// The state contradicts itself ([`SavedState::inconsistency`]).
    #[error("the saved state is inconsistent: {0}")]
    Inconsistent(String),
    /// A table could not be cut back to the state's rows.
    #[error(transparent)]
    Table(#[from] tissue_ecs_model::output::OutputError),
}
