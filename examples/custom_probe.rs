//! A user-written analysis probe, registered without touching the crate: the elongation of
//! every cell, `sqrt(lambda_max / lambda_min)` of the gyration tensor of its beads (1 for a
//! circle), and the orientation of its long axis, every `period` steps, into a Parquet table
//! `elongation` of the run directory written through the same [`Tables`] writer as the
//! built-in tables.
//!
//! ```text
//! cargo run --release --example custom_probe -- scenes/quickstart.ron /tmp/elongation-run 1000
//! ```
//!
//! Three pieces: a marker component, a system reading [`Beads`] and writing a table, and two
//! lines that spawn the probe with its trigger and add the system to the `Observe` set.

use std::path::Path;

use bevy_ecs::prelude::*;
use tissue_ecs::output::{self, Tables};
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::schedule::StepSet;
use tissue_ecs::sim::Simulation;
use tissue_ecs::tissue::{Beads, Health, Now, Probe, probe_due};
use tissue_ecs::trigger::Trigger;

/// Marks the probe entity that carries the trigger.
#[derive(Component)]
struct ElongationProbe;

/// Elongation and long-axis angle of one ring from its gyration tensor.
fn elongation(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (cx, cy) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut gxx, mut gxy, mut gyy) = (0.0, 0.0, 0.0);
    for (px, py) in x.iter().zip(y) {
        let (dx, dy) = (px - cx, py - cy);
        gxx += dx * dx / n;
        gxy += dx * dy / n;
        gyy += dy * dy / n;
    }
    let mean = 0.5 * (gxx + gyy);
    let r = (0.25 * (gxx - gyy).powi(2) + gxy * gxy).sqrt();
    let e = ((mean + r) / (mean - r)).sqrt();
    (e, 0.5 * (2.0 * gxy).atan2(gxx - gyy))
}

/// The system: one row per cell each time the probe is due.
fn record_elongation(
    now: Now,
    beads: Res<Beads>,
    mut tables: ResMut<Tables>,
    mut health: ResMut<Health>,
) {
    let n = beads.cells();
    let (e, theta): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|a| {
            let (x, y) = beads.ring(a);
            elongation(x, y)
        })
        .unzip();
    let cols = now
        .columns(n)
        .i32("cell", 0..n as i32)
        .f64("elongation", e)
        .f64("orientation", theta);
    // A failed write stops the run, as a built-in table's does.
    if let Err(err) = tables.write("elongation", cols) {
        health.output_failed(now.step(), &err);
    }
}

/// Runs `scene` into `out` with the elongation probe every `period` steps.
fn run(scene: &LoadedScene, out: &Path, period: u64) -> anyhow::Result<()> {
    let mut sim = Simulation::new(scene, Some(out), true)?;
    sim.world.spawn((
        Probe::new("elongation", Trigger::every(period)),
        ElongationProbe,
    ));
    sim.add_systems(
        StepSet::Observe,
        record_elongation.run_if(probe_due::<ElongationProbe>),
    );
    let report = sim.run(&mut |_| {})?;
    anyhow::ensure!(report.fault.is_none(), "run failed: {:?}", report.fault);
    Ok(())
}

#[cfg_attr(test, allow(dead_code))]
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let scene_file = args.get(1).map_or("scenes/quickstart.ron", String::as_str);
    let out = args.get(2).map_or("elongation-run", String::as_str);
    let period = args.get(3).map_or(Ok(1000), |p| p.parse())?;
    let scene = LoadedScene::from_file(Path::new(scene_file), &[])?;
    run(&scene, Path::new(out), period)?;
    let rows: usize = output::read_table(&Path::new(out).join("elongation"))?
        .iter()
        .map(|b| b.num_rows())
        .sum();
    println!("{out}/elongation: {rows} rows");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column(out: &Path, name: &str) -> Vec<f64> {
        output::read_table(&out.join("elongation"))
            .unwrap()
            .iter()
            .flat_map(|b| {
                output::column::<arrow_array::Float64Array>(b, name)
                    .unwrap()
                    .values()
                    .to_vec()
            })
            .collect()
    }

    /// An isolated relaxed cell is a regular polygon: elongation 1. Cells squeezed into a tissue
    /// are elongated. The table has one row per cell per sample (steps 0, 500, ..., 3000).
    #[test]
    fn the_custom_probe_writes_its_table() {
        let dir = tempfile::tempdir().unwrap();
        let one = LoadedScene::from_text(
            "one.ron".into(),
            "(seed: 1, box: Periodic(side: 12.0), cells: Random(count: 1, beads: 40),
              stages: [Passive(steps: 3000)])",
            &[],
        )
        .unwrap();
        run(&one, &dir.path().join("one"), 500).unwrap();
        let e = column(&dir.path().join("one"), "elongation");
        assert_eq!(e.len(), 7);
        assert!((e[6] - 1.0).abs() < 1e-6, "{e:?}");
        let tissue = LoadedScene::from_text(
            "tissue.ron".into(),
            "(seed: 3, box: Periodic(side: 9.0), cells: Random(count: 25, beads: 16, radius: 0.6),
              params: (p_tilde: 0.3), stages: [Passive(steps: 1000), Active(steps: 2000)])",
            &[],
        )
        .unwrap();
        run(&tissue, &dir.path().join("tissue"), 500).unwrap();
        let e = column(&dir.path().join("tissue"), "elongation");
        assert_eq!(e.len(), 25 * 7);
        let last: f64 = e[25 * 6..].iter().sum::<f64>() / 25.0;
        assert!(
            last > 1.02 && e.iter().all(|&v| v >= 1.0),
            "mean elongation {last}"
        );
    }
}
