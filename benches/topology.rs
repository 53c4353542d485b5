//! The cost of changing the tissue: one step of the paper's tissue (256 cells of 50 beads,
//! relaxed), against the same step after a batch of edits (one cell divided, another removed,
//! so the count stays put) applied by `topology::apply_edits`, which rewrites the bead arrays,
//! resizes the workspace and forces a neighbour-list build in that step. The difference is the
//! cost of a division batch. Run: `cargo bench --bench topology` (`RAYON_NUM_THREADS=1` for one
//! thread).

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sim::Simulation;
use tissue_ecs::state::SavedState;
use tissue_ecs::tissue::{CellId, CellIds};
use tissue_ecs::topology::{TissueEdits, apply_edits};

fn tissue() -> Simulation {
    let text = "Scene(seed: 1, box: Periodic(side: 46.0), cells: Random(count: 256, beads: 50),
        params: (k_adh: 30.0), stages: [Active(steps: 1)])";
    let scene = LoadedScene::from_text("topology.ron".into(), text, &[]).expect("scene");
    let mut sim = Simulation::new(&scene, None, false).expect("setup");
    assert!(sim.advance(3000, false).is_none(), "relaxation failed");
    sim
}

fn topology(c: &mut Criterion) {
    let mut g = c.benchmark_group("topology");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5))
        .sample_size(20);
    let mut sim = tissue();
    // Every iteration starts from the same relaxed tissue, restored outside the timing.
    let saved = SavedState::capture(&mut sim.world);
    let mut timed = |iters: u64, edit: &mut dyn FnMut(&mut Simulation)| {
        let mut total = Duration::ZERO;
        for _ in 0..iters {
            saved.restore(&mut sim.world).expect("restore");
            let t = Instant::now();
            edit(&mut sim);
            black_box(sim.advance(1, true));
            total += t.elapsed();
        }
        total
    };
    g.bench_function("step", |b| b.iter_custom(|iters| timed(iters, &mut |_| {})));
    let mut k = 0usize;
    let mut divide_and_remove = |sim: &mut Simulation| {
        let ids = &sim.world.resource::<CellIds>().of_slot;
        let (divide, remove) = (ids[k % ids.len()], ids[(k + 128) % ids.len()]);
        k += 7;
        let mut edits = sim.world.resource_mut::<TissueEdits>();
        edits.divide(CellId(divide));
        edits.remove(CellId(remove));
        apply_edits(&mut sim.world);
    };
    g.bench_function("divide_remove_and_step", |b| {
        b.iter_custom(|iters| timed(iters, &mut divide_and_remove));
    });
    g.finish();
}

criterion_group!(benches, topology);
criterion_main!(benches);
