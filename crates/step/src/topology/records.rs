//! One cell as a rebuild of the tissue sees it, captured from the world and installed into it.

use bevy_ecs::prelude::*;

use tissue_ecs_model::tissue::{
    Beads, CellId, CellIds, CellState, CellStateQuery, Ring, Slot, StepState, Workspace,
    force_group_beads,
};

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
