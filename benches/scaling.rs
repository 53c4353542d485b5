//! Throughput against system size at the paper's density: one active step of tissues of 64 to
//! 16,384 cells (50 beads each), relaxed passively first. Criterion's elements/s are
//! bead-steps/s. Run: `cargo bench --bench scaling` (`RAYON_NUM_THREADS=1` for one thread).
//! The same figures, one size at a time: `tissue-ecs bench --cells N --threads T`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sim::Simulation;
use tissue_ecs::tissue::Beads;

fn tissue(cells: u32) -> Simulation {
    let side = 46.0 * (f64::from(cells) / 256.0).sqrt();
    let text = format!(
        "Scene(seed: 1, box: Periodic(side: {side}), cells: Random(count: {cells}, beads: 50),
           params: (k_adh: 30.0), stages: [Active(steps: 1)])"
    );
    let scene = LoadedScene::from_text("scaling.ron".into(), &text, &[]).expect("scene");
    let mut sim = Simulation::new(&scene, None, false).expect("setup");
    assert!(sim.advance(3000, false).is_none(), "relaxation failed");
    sim
}

fn scaling(c: &mut Criterion) {
    let mut g = c.benchmark_group("scaling_active_step");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(10);
    for cells in [64u32, 256, 1024, 4096, 16384] {
        let mut sim = tissue(cells);
        let beads = sim.world.resource::<Beads>().len() as u64;
        g.throughput(Throughput::Elements(beads));
        g.bench_with_input(BenchmarkId::from_parameter(cells), &cells, |b, _| {
            b.iter(|| black_box(sim.advance(1, true)));
        });
    }
    g.finish();
}

criterion_group!(benches, scaling);
criterion_main!(benches);
