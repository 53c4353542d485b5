//! One step of the paper workload (256 cells x 50 beads, box 46, K_adh = 30) and its kernels.
//!
//! The tissue is relaxed for 10^4 passive steps first (a few seconds), then each kernel is timed
//! on that fixed configuration. Run: `cargo bench --bench step`. Throughput is reported per
//! bead, so criterion's "elements/s" are bead-steps/s (for `list_build`, beads listed per second).

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use tissue_ecs::kernels;
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sim::Simulation;
use tissue_ecs::tissue::{Beads, SimBox, StepParams, Workspace};

fn relaxed_paper_tissue() -> Simulation {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/fluid_solid.ron");
    let sets = vec!["params.k_adh=30".to_string()];
    let scene = LoadedScene::from_file(path, &sets).expect("scene");
    let mut sim = Simulation::new(&scene, None, false).expect("setup");
    assert!(sim.advance(10_000, false).is_none());
    sim
}

fn bench(c: &mut Criterion) {
    let mut sim = relaxed_paper_tissue();
    let n = sim.world.resource::<Beads>().len() as u64;
    let mut g = c.benchmark_group("paper_256x50");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .throughput(Throughput::Elements(n));
    g.bench_function("active_step", |b| {
        b.iter(|| black_box(sim.advance(1, true)))
    });
    let beads = sim.world.resource::<Beads>().clone();
    let StepParams { law, skin, .. } = *sim.world.resource::<StepParams>();
    let sbox = *sim.world.resource::<SimBox>();
    let ws = sim.world.resource_mut::<Workspace>().into_inner();
    let (mut fx, mut fy) = (vec![0.0; beads.len()], vec![0.0; beads.len()]);
    let within = (0..beads.len())
        .flat_map(|i| ws.list.entries(i).map(move |e| (i, e)))
        .filter(|&(i, e)| {
            let (j, sh) = ws.list.partner(e);
            let dx = beads.x[j] - beads.x[i] + sh[0];
            let dy = beads.y[j] - beads.y[i] + sh[1];
            dx * dx + dy * dy < law.rc_adh * law.rc_adh
        })
        .count();
    eprintln!(
        "neighbour list: {:.2} entries per bead, {:.2} within rc_adh",
        ws.list.len() as f64 / beads.len() as f64,
        within as f64 / beads.len() as f64
    );
    g.bench_function("ring_forces", |b| {
        b.iter(|| {
            kernels::ring_forces(
                &beads.x,
                &beads.y,
                beads.layout(),
                &ws.constants,
                &ws.groups,
                &mut fx,
                &mut fy,
            );
            black_box(&fx);
        });
    });
    // The step's pair kernel (blocks of four ring beads against their partners, per cell group)
    // at the processor's vector level, then in portable code (the same bits).
    let mut pos = Vec::new();
    ws.list.pack_positions(&beads.x, &beads.y, &mut pos);
    let layout = beads.layout();
    for (name, vector) in [("pair_forces", true), ("pair_forces_scalar", false)] {
        g.bench_function(name, |b| {
            tissue_ecs::simd::set_enabled(vector);
            b.iter(|| {
                fx.fill(0.0);
                fy.fill(0.0);
                for (k, cells) in ws.groups.iter().enumerate() {
                    let a = layout.starts[cells.start] as usize;
                    let e = layout.starts[cells.end] as usize;
                    let forces = (&mut fx[a..e], &mut fy[a..e]);
                    kernels::pair_forces_blocks(&pos, &ws.blocks, k, &law, a, forces);
                }
                black_box(&fx);
            });
            tissue_ecs::simd::set_enabled(true);
        });
    }
    let radius = law.rc_adh + skin;
    let side = sbox.search_side(radius);
    for (name, vector) in [("list_build", true), ("list_build_scalar", false)] {
        g.bench_function(name, |b| {
            tissue_ecs::simd::set_enabled(vector);
            b.iter(|| {
                tissue_ecs::neighbour::build_verlet_list(
                    &mut ws.list,
                    &mut ws.bins,
                    &beads.x,
                    &beads.y,
                    &beads.cell,
                    side,
                    radius,
                );
                black_box(ws.list.len());
            });
            tissue_ecs::simd::set_enabled(true);
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
