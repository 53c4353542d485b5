//! The `lineage` table: a row for every cell that ends, and for those alive at the end.

use bevy_ecs::prelude::*;

use tissue_ecs_model::output::{Columns, Tables};
use tissue_ecs_model::tissue::{Birth, CellId, Clock, Slot};

use super::Ending;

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
