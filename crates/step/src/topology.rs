//! Changing the tissue: cells added, removed, divided or given new rings, by the growth law
//! ([`grow_cells`], `docs/model.md` section 8) or by a user's system, through one queue,
//! [`TissueEdits`], that [`apply_edits`] empties in [`crate::schedule::StepSet::Topology`].
//!
//! A batch of edits rewrites the bead arrays once (each ring stays contiguous; a daughter takes
//! the slot after its mother's, so the cell order stays compact in space), renumbers the
//! [`Slot`]s, resizes the workspace and forces one neighbour-list build at the next step. Cells
//! that live on keep their entities (and whatever components a user put on them); daughters
//! and added cells are new entities with ids never used before. Every cell that ends leaves a
//! row in the `lineage` table.

use bevy_ecs::prelude::*;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use tissue_ecs_kernels::neighbour::{KeptBeads, patch_verlet_list};
use tissue_ecs_model::growth::{self, GrowthSpec};
use tissue_ecs_model::output::{Columns, Tables};
use tissue_ecs_model::tissue::{
    Beads, Birth, CellId, CellIds, CellState, CellStateQuery, Clock, Health, Mechanics, Motility,
    Polarity, Ring, SimBox, Slot, StepParams, StepState, TargetArea, Workspace, force_group_beads,
};

/// How a cell's life ended (the `end` column of the `lineage` table).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// It divided into two daughters.
    Divided,
    /// A system removed it ([`TissueEdits::remove`]).
    Removed,
    /// The growth law's death rate removed it.
    Died,
    /// The growth law removed it for being compressed below `extrude_below`.
    Extruded,
}

impl Ending {
    /// The `end` value of the `lineage` table.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Divided => "divided",
            Self::Removed => "removed",
            Self::Died => "died",
            Self::Extruded => "extruded",
        }
    }
}

/// A cell to add ([`TissueEdits::add`]).
#[derive(Clone, Debug, PartialEq)]
pub struct NewCell {
    /// Bead x, counter-clockwise (at least 3 beads).
    pub x: Vec<f64>,
    /// Bead y.
    pub y: Vec<f64>,
    /// Polarity angle; `None` draws one uniformly from the run's topology stream.
    pub theta: Option<f64>,
    /// Its mechanics.
    pub mechanics: Mechanics,
    /// Its motility.
    pub motility: Motility,
    /// Its target area (zero: it does not grow).
    pub target: TargetArea,
    /// The cell it comes from, if any (recorded in the `lineage` table).
    pub parent: Option<u32>,
}

/// One change to the tissue.
#[derive(Clone, Debug, PartialEq)]
pub enum Edit {
    /// A new cell.
    Add(NewCell),
    /// The cell ends.
    Remove {
        /// Its id.
        cell: u32,
        /// Why.
        ending: Ending,
    },
    /// The cell divides across its long axis (`docs/model.md` 8); it stays whole if its ring is
    /// too bent for one cut.
    Divide {
        /// Its id.
        cell: u32,
    },
    /// The cell's ring is replaced (beads inserted or removed, say).
    Reshape {
        /// Its id.
        cell: u32,
        /// New bead x, counter-clockwise (at least 3 beads).
        x: Vec<f64>,
        /// New bead y.
        y: Vec<f64>,
    },
}

/// The queue of edits, applied in order at the next [`apply_edits`]. Any system may push to it:
///
/// ```
/// use bevy_ecs::prelude::*;
/// use tissue_ecs_model::tissue::CellId;
/// use tissue_ecs_step::topology::TissueEdits;
///
/// // Remove cell 3 at step 500.
/// fn cull(clock: Res<tissue_ecs_model::tissue::Clock>, mut edits: ResMut<TissueEdits>) {
///     if clock.step == 500 {
///         edits.remove(CellId(3));
///     }
/// }
/// ```
#[derive(Resource, Clone, Debug, Default)]
pub struct TissueEdits(Vec<Edit>);

impl TissueEdits {
    /// Adds a cell.
    pub fn add(&mut self, cell: NewCell) {
        self.0.push(Edit::Add(cell));
    }
    /// Removes a cell.
    pub fn remove(&mut self, cell: CellId) {
        self.0.push(Edit::Remove {
            cell: cell.0,
            ending: Ending::Removed,
        });
    }
    /// Divides a cell.
    pub fn divide(&mut self, cell: CellId) {
        self.0.push(Edit::Divide { cell: cell.0 });
    }
    /// Gives a cell a new ring.
    pub fn reshape(&mut self, cell: CellId, x: Vec<f64>, y: Vec<f64>) {
        self.0.push(Edit::Reshape { cell: cell.0, x, y });
    }
    /// Queues any edit.
    pub fn push(&mut self, edit: Edit) {
        self.0.push(edit);
    }
    /// Whether nothing is queued.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// The random stream of the tissue's changes (daughters' polarities, deaths), saved with the
/// state; separate from the polarity noise so that a run without growth draws the same noise.
#[derive(Resource, Clone, Debug)]
pub struct TopologyRng(pub ChaCha8Rng);

/// The growth law of the scene (configuration; present only when the scene has `growth`).
#[derive(Resource, Clone, Debug)]
pub struct GrowthLaw(pub GrowthSpec);

/// One cell as the tissue's rebuild sees it: everything saved about it and its beads.
#[derive(Clone, Debug, PartialEq)]
pub struct CellRecord {
    /// Its id.
    pub id: u32,
    /// Its per-cell components.
    pub state: CellState,
    /// Bead x.
    pub x: Vec<f64>,
    /// Bead y.
    pub y: Vec<f64>,
}

/// The name of the lineage table.
pub const LINEAGE: &str = "lineage";

/// The `lineage` rows of cells that ended at `step` (or are alive then, `ending` None).
#[must_use]
pub fn lineage_columns(rows: &[(u32, Birth)], step: u64, ending: &[Option<Ending>]) -> Columns {
    Columns::new()
        .i32("cell", rows.iter().map(|r| r.0 as i32))
        .opt_i32("parent", rows.iter().map(|r| r.1.parent.map(|p| p as i32)))
        .i32("generation", rows.iter().map(|r| r.1.generation as i32))
        .i64("birth_step", rows.iter().map(|r| r.1.step as i64))
        .i64("end_step", rows.iter().map(|_| step as i64))
        .str(
            "end",
            ending.iter().map(|e| e.map_or("alive", Ending::name)),
        )
}

/// The cells of `world` in slot order, with their entities.
#[must_use]
pub fn records(world: &mut World) -> Vec<(Entity, CellRecord)> {
    let mut q = world.query::<(Entity, &CellId, &Slot, CellStateQuery)>();
    let mut cells: Vec<(u32, Entity, CellRecord)> = {
        let beads = world.resource::<Beads>();
        q.iter(world)
            .map(|(e, id, slot, state)| {
                let (x, y) = beads.ring(slot.0 as usize);
                let rec = CellRecord {
                    id: id.0,
                    state: state.state(),
                    x: x.to_vec(),
                    y: y.to_vec(),
                };
                (slot.0, e, rec)
            })
            .collect()
    };
    cells.sort_by_key(|c| c.0);
    cells.into_iter().map(|(_, e, r)| (e, r)).collect()
}

/// Makes `cells` (in slot order) the tissue of `world`: a cell with an entity keeps it (its
/// components set from the record), one without is spawned; cell entities not named are
/// despawned. The bead arrays, [`CellIds`] (with `next` as the next id) and the workspace are
/// rebuilt; the neighbour list is rebuilt at the next step (the reference positions are the new
/// ones, the drift infinite), unless [`apply_edits`] patches it right after.
pub fn install(world: &mut World, cells: Vec<(Option<Entity>, CellRecord)>, next: u32) {
    let keep: std::collections::HashSet<Entity> = cells.iter().filter_map(|c| c.0).collect();
    let gone: Vec<Entity> = world
        .query_filtered::<Entity, With<CellId>>()
        .iter(world)
        .filter(|e| !keep.contains(e))
        .collect();
    for e in gone {
        world.despawn(e);
    }
    let mut beads = Beads {
        ring_start: vec![0],
        ..Beads::default()
    };
    let mut ids = CellIds {
        of_slot: Vec::with_capacity(cells.len()),
        next,
    };
    for (slot, (entity, c)) in cells.into_iter().enumerate() {
        let ring = Ring {
            first: beads.x.len() as u32,
            len: c.x.len() as u32,
        };
        beads.x.extend_from_slice(&c.x);
        beads.y.extend_from_slice(&c.y);
        beads
            .cell
            .extend(std::iter::repeat_n(slot as u32, c.x.len()));
        beads.ring_start.push(beads.x.len() as u32);
        ids.of_slot.push(c.id);
        let bundle = (CellId(c.id), Slot(slot as u32), ring, c.state);
        match entity {
            Some(e) => {
                world.entity_mut(e).insert(bundle);
            }
            None => {
                world.spawn(bundle);
            }
        }
    }
    let n = beads.len();
    let cells = beads.cells();
    {
        let mut ws = world.resource_mut::<Workspace>();
        ws.fx = vec![0.0; n];
        ws.fy = vec![0.0; n];
        let fill = tissue_ecs_kernels::kernels::RingConstants {
            k_s: 0.0,
            l0: 0.0,
            pressure: 0.0,
            motility: 0.0,
            polarity: 0.0,
        };
        ws.constants.resize(cells, fill);
        ws.noise = vec![0.0; cells];
        ws.groups = tissue_ecs_kernels::kernels::cell_groups(beads.layout(), force_group_beads(n));
        // The list, its pairs and the packed positions are stale; the next step rebuilds them
        // into the same allocations (the drift below forces the build, which re-stamps them).
        ws.scratch.packed = false;
    }
    {
        let mut state = world.resource_mut::<StepState>();
        state.ref_x.clone_from(&beads.x);
        state.ref_y.clone_from(&beads.y);
        state.max_drift_squared = f64::INFINITY;
    }
    world.insert_resource(beads);
    world.insert_resource(ids);
}

/// Where an edited cell stands in the batch.
enum Fate {
    Lives,
    Ended(Ending),
}

/// Applies the queued [`TissueEdits`] (an exclusive system; nothing to do, nothing done).
/// Edits that name a cell that is gone, or give a ring of fewer than 3 beads or non-finite
/// positions, are refused: the run stops with a [`tissue_ecs_model::tissue::Fault::Topology`].
pub fn apply_edits(world: &mut World) {
    let edits = std::mem::take(&mut world.resource_mut::<TissueEdits>().0);
    if edits.is_empty() {
        return;
    }
    let step = world.resource::<Clock>().step;
    let gap = 0.5 * world.resource::<StepParams>().law.rc_rep;
    let mut next = world.resource::<CellIds>().next;
    let mut cells: Vec<(Option<Entity>, CellRecord, Fate, Vec<CellRecord>)> = records(world)
        .into_iter()
        .map(|(e, r)| (Some(e), r, Fate::Lives, Vec::new()))
        .collect();
    // Where each cell's ring starts in the bead arrays, while its beads stay as they are.
    let mut kept_first: Vec<Option<u32>> = cells
        .iter()
        .scan(0u32, |first, c| {
            let f = *first;
            *first += c.1.x.len() as u32;
            Some(Some(f))
        })
        .collect();
    let mut added = Vec::new();
    let mut fault = None;
    {
        let mut rng = world.resource_mut::<TopologyRng>();
        let new_id = |next: &mut u32| {
            *next += 1;
            *next - 1
        };
        for edit in edits {
            let find = |cells: &[(Option<Entity>, CellRecord, Fate, Vec<CellRecord>)], id: u32| {
                cells
                    .iter()
                    .position(|c| c.1.id == id && matches!(c.2, Fate::Lives))
            };
            match edit {
                Edit::Add(c) => {
                    if let Some(why) = ring_problem(&c.x, &c.y) {
                        fault.get_or_insert(format!("a cell to add: {why}"));
                        continue;
                    }
                    let id = new_id(&mut next);
                    let theta = c
                        .theta
                        .unwrap_or_else(|| rng.0.random_range(0.0..std::f64::consts::TAU));
                    let generation = c.parent.map_or(0, |_| 1);
                    added.push(CellRecord {
                        id,
                        state: CellState {
                            polarity: Polarity { theta },
                            mechanics: c.mechanics,
                            motility: c.motility,
                            birth: Birth {
                                parent: c.parent,
                                step,
                                generation,
                            },
                            target: c.target,
                        },
                        x: c.x,
                        y: c.y,
                    });
                }
                Edit::Remove { cell, ending } => match find(&cells, cell) {
                    Some(k) => cells[k].2 = Fate::Ended(ending),
                    None => {
                        fault.get_or_insert(format!("cell {cell} to remove does not live"));
                    }
                },
                Edit::Reshape { cell, x, y } => match (find(&cells, cell), ring_problem(&x, &y)) {
                    (Some(k), None) => {
                        (cells[k].1.x, cells[k].1.y) = (x, y);
                        kept_first[k] = None;
                    }
                    (None, _) => {
                        fault.get_or_insert(format!("cell {cell} to reshape does not live"));
                    }
                    (_, Some(why)) => {
                        fault.get_or_insert(format!("cell {cell}'s new ring: {why}"));
                    }
                },
                Edit::Divide { cell } => {
                    let Some(k) = find(&cells, cell) else {
                        fault.get_or_insert(format!("cell {cell} to divide does not live"));
                        continue;
                    };
                    let mother = &cells[k].1;
                    let (x, y) = (&mother.x, &mother.y);
                    let spacing = tissue_ecs_kernels::geometry::perimeter(x, y) / x.len() as f64;
                    let axis = growth::long_axis(x, y);
                    let Some(halves) = growth::divide(x, y, axis, gap, spacing) else {
                        continue;
                    };
                    let target = TargetArea {
                        now: 0.5 * mother.state.target.now,
                        birth: 0.5 * mother.state.target.now,
                    };
                    let daughters: Vec<CellRecord> = halves
                        .into_iter()
                        .map(|(x, y)| CellRecord {
                            id: new_id(&mut next),
                            state: CellState {
                                polarity: Polarity {
                                    theta: rng.0.random_range(0.0..std::f64::consts::TAU),
                                },
                                birth: Birth {
                                    parent: Some(mother.id),
                                    step,
                                    generation: mother.state.birth.generation + 1,
                                },
                                target,
                                ..mother.state
                            },
                            x,
                            y,
                        })
                        .collect();
                    cells[k].2 = Fate::Ended(Ending::Divided);
                    cells[k].3 = daughters;
                }
            }
        }
    }
    if let Some(message) = fault {
        world
            .resource_mut::<Health>()
            .raise(tissue_ecs_model::tissue::Fault::Topology { step, message });
        return;
    }
    let ended: Vec<((u32, Birth), Option<Ending>)> = cells
        .iter()
        .filter_map(|c| match c.2 {
            Fate::Ended(e) => Some(((c.1.id, c.1.state.birth), Some(e))),
            Fate::Lives => None,
        })
        .collect();
    if !ended.is_empty() {
        let (rows, endings): (Vec<_>, Vec<_>) = ended.into_iter().unzip();
        let cols = lineage_columns(&rows, step, &endings);
        if let Err(e) = world.resource_mut::<Tables>().write(LINEAGE, cols) {
            world.resource_mut::<Health>().output_failed(step, &e);
        }
    }
    let mut tissue = Vec::with_capacity(cells.len() + added.len());
    // Per bead of the new tissue: its index now, if its cell kept its beads, else fresh.
    let mut kept = Vec::new();
    for ((entity, rec, fate, daughters), first) in cells.into_iter().zip(kept_first) {
        if matches!(fate, Fate::Lives) {
            let len = rec.x.len() as u32;
            match first {
                Some(f) => kept.extend(f..f + len),
                None => kept.extend(std::iter::repeat_n(KeptBeads::FRESH, len as usize)),
            }
            tissue.push((entity, rec));
        }
        for d in daughters {
            kept.extend(std::iter::repeat_n(KeptBeads::FRESH, d.x.len()));
            tissue.push((None, d));
        }
    }
    for a in added {
        kept.extend(std::iter::repeat_n(KeptBeads::FRESH, a.x.len()));
        tissue.push((None, a));
    }
    let before = world.resource::<StepState>().clone();
    install(world, tissue, next);
    patch_list(world, &kept, &before);
}

/// After [`install`] of an edited tissue: the neighbour list patched ([`patch_verlet_list`])
/// instead of rebuilt at the next step, when the list had been built and the kept beads keep
/// their order (they always do: an edit batch removes, replaces and appends cells). `before` is
/// the step state before the edit, `kept` each new bead's old index or fresh.
fn patch_list(world: &mut World, kept: &[u32], before: &StepState) {
    let old: Vec<u32> = kept
        .iter()
        .copied()
        .filter(|&o| o != KeptBeads::FRESH)
        .collect();
    if before.list_builds == 0
        || before.ref_x.is_empty()
        || !old.windows(2).all(|w| w[0] < w[1])
        || old
            .last()
            .is_some_and(|&o| o as usize >= before.ref_x.len())
    {
        return;
    }
    let beads = world.resource::<Beads>();
    let reference = |now: &[f64], then: &[f64]| -> Vec<f64> {
        kept.iter()
            .zip(now)
            .map(|(&o, &v)| {
                if o == KeptBeads::FRESH {
                    v
                } else {
                    then[o as usize]
                }
            })
            .collect()
    };
    let (ref_x, ref_y) = (
        reference(&beads.x, &before.ref_x),
        reference(&beads.y, &before.ref_y),
    );
    let cell_of = beads.cell.clone();
    let params = world.resource::<StepParams>();
    let radius = params.law.rc_adh + params.skin;
    let side = world.resource::<SimBox>().search_side(radius);
    {
        let mut ws = world.resource_mut::<Workspace>();
        let ws = &mut *ws;
        tissue_ecs_kernels::par::region(|| {
            patch_verlet_list(
                &mut ws.list,
                &mut ws.bins,
                &ref_x,
                &ref_y,
                &cell_of,
                side,
                radius,
                &KeptBeads { of: kept },
            );
        });
    }
    let mut state = world.resource_mut::<StepState>();
    state.ref_x = ref_x;
    state.ref_y = ref_y;
    // The kept beads' largest drift from their references so far; fresh beads have none.
    state.max_drift_squared = before.max_drift_squared;
}

/// What makes a ring unusable, if anything.
fn ring_problem(x: &[f64], y: &[f64]) -> Option<String> {
    if x.len() != y.len() {
        return Some(format!("{} x but {} y", x.len(), y.len()));
    }
    if x.len() < 3 {
        return Some(format!("{} beads (at least 3)", x.len()));
    }
    if !x.iter().chain(y).all(|v| v.is_finite()) {
        return Some("a non-finite position".into());
    }
    None
}

/// Run condition of [`grow_cells`]: the scene has a growth law and this is one of its steps.
#[must_use]
pub fn growth_due(clock: Res<Clock>, law: Option<Res<GrowthLaw>>) -> bool {
    law.is_some_and(|law| {
        (clock.active || law.0.in_passive) && clock.step.is_multiple_of(law.0.check_every)
    })
}

/// The growth law (`docs/model.md` 8), every `check_every` steps: per cell in slot order,
/// extrusion, death, growth of the target area (unless contact-inhibited), division at the
/// ratio, else one bead more or fewer towards the target (the ring re-sampled evenly). A cell whose birth target is 0
/// does not take part. Only queues edits; [`apply_edits`] applies them.
pub fn grow_cells(
    params: Res<StepParams>,
    law: Res<GrowthLaw>,
    beads: Res<Beads>,
    mut rng: ResMut<TopologyRng>,
    mut cells: Query<(&CellId, &Slot, &Mechanics, &mut TargetArea)>,
    mut edits: ResMut<TissueEdits>,
) {
    let law = &law.0;
    let span = params.dt * law.check_every as f64;
    let growth = (law.rate * span).exp();
    let death = -(-law.death_rate * span).exp_m1();
    let mut order: Vec<_> = cells.iter_mut().collect();
    order.sort_by_key(|c| c.1.0);
    for (id, slot, m, mut target) in order {
        if target.birth <= 0.0 {
            continue;
        }
        let (x, y) = beads.ring(slot.0 as usize);
        let free = |n: usize| growth::free_area(n, m.k_s, m.l0, m.pressure);
        let area = tissue_ecs_kernels::geometry::area(x, y);
        let free_now = free(x.len());
        if law.extrude_below.is_some_and(|f| area < f * free_now) {
            edits.push(Edit::Remove {
                cell: id.0,
                ending: Ending::Extruded,
            });
            continue;
        }
        if law.death_rate > 0.0 && rng.0.random::<f64>() < death {
            edits.push(Edit::Remove {
                cell: id.0,
                ending: Ending::Died,
            });
            continue;
        }
        if !law.inhibit_below.is_some_and(|f| area < f * free_now) {
            target.now *= growth;
        }
        if target.now >= law.divide_ratio * target.birth {
            edits.divide(*id);
            continue;
        }
        let m = growth::bead_count(x.len(), target.now, free);
        if m != x.len() {
            let (nx, ny) = growth::resample(x, y, m);
            edits.reshape(*id, nx, ny);
        }
    }
}

/// Writes the `lineage` rows of the cells alive at the end of a run (when the table is in use).
///
/// # Errors
/// The write fails.
pub fn write_alive(world: &mut World) -> Result<(), tissue_ecs_model::output::OutputError> {
    if !world.resource::<Tables>().has(LINEAGE) {
        return Ok(());
    }
    let step = world.resource::<Clock>().step;
    // Only ids and births: the cells' beads (which `records` copies) are not needed here.
    let mut cells: Vec<(u32, u32, Birth)> = world
        .query::<(&Slot, &CellId, &Birth)>()
        .iter(world)
        .map(|(slot, id, birth)| (slot.0, id.0, *birth))
        .collect();
    cells.sort_by_key(|c| c.0);
    let rows: Vec<(u32, Birth)> = cells.into_iter().map(|c| (c.1, c.2)).collect();
    let endings = vec![None; rows.len()];
    let cols = lineage_columns(&rows, step, &endings);
    world.resource_mut::<Tables>().write(LINEAGE, cols)
}
