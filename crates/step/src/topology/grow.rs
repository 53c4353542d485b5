//! The growth law's system: cells grow toward their target area and divide (`docs/model.md`
//! section 8).

use bevy_ecs::prelude::*;
use rand::RngExt;

use tissue_ecs_model::growth::{self, GrowthSpec};
use tissue_ecs_model::tissue::{Beads, CellId, Clock, Mechanics, Slot, StepParams, TargetArea};

use super::{Edit, Ending, TissueEdits, TopologyRng};

/// The growth law of the scene (configuration; present only when the scene has `growth`).
#[derive(Resource, Clone, Debug)]
pub struct GrowthLaw(pub GrowthSpec);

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
