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

mod apply;
mod grow;
mod lineage;
mod records;

use bevy_ecs::prelude::*;
use rand_chacha::ChaCha8Rng;

use tissue_ecs_model::tissue::{CellId, Mechanics, Motility, TargetArea};

pub use apply::apply_edits;
pub use grow::{GrowthLaw, grow_cells, growth_due};
pub use lineage::{LINEAGE, lineage_columns, write_alive};
pub use records::{CellRecord, install, records};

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
