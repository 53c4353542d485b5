//! `apply_edits`: a batch of queued edits applied at once, the bead arrays rewritten once and
//! the neighbour list patched.

use bevy_ecs::prelude::*;
use rand::RngExt;

use tissue_ecs_kernels::neighbour::{KeptBeads, patch_verlet_list};
use tissue_ecs_model::growth::{self};
use tissue_ecs_model::output::Tables;
use tissue_ecs_model::tissue::{
    Beads, Birth, CellIds, CellState, Clock, Health, Polarity, SimBox, StepParams, StepState,
    TargetArea, Workspace,
};

use super::lineage::{LINEAGE, lineage_columns};
use super::records::{CellRecord, install, records};
use super::{Edit, Ending, TissueEdits, TopologyRng};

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
