//! Cells that grow, divide and are removed (`docs/model.md` 8): the law against its analytic
//! clock, divisions that leave no overlap, a user's edits through the same queue, the lineage
//! table, and a resume across divisions to the bit.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use bevy_ecs::prelude::*;
use tissue_ecs::growth::free_area;
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::schedule::StepSet;
use tissue_ecs::sim::{Simulation, Status};
use tissue_ecs::tissue::{Beads, CellId, Clock, Mechanics, Motility, Ring, TargetArea};
use tissue_ecs::topology::{NewCell, TissueEdits};

mod runner;

/// The `lineage` table's rows: (cell, parent, generation, birth_step, end_step, end).
type Lineage = Vec<(i32, Option<i32>, i32, i64, i64, String)>;

fn lineage(run: &Path) -> Lineage {
    use arrow_array::{Array, Int32Array, Int64Array, StringArray};
    let mut out = Vec::new();
    for b in tissue_ecs::output::read_table(&run.join("lineage")).unwrap() {
        let col = |name: &str| b.column_by_name(name).unwrap().clone();
        let (cell, parent, generation) = (col("cell"), col("parent"), col("generation"));
        let (birth, end_step, end) = (col("birth_step"), col("end_step"), col("end"));
        let i32s =
            |a: &arrow_array::ArrayRef| a.as_any().downcast_ref::<Int32Array>().unwrap().clone();
        let i64s =
            |a: &arrow_array::ArrayRef| a.as_any().downcast_ref::<Int64Array>().unwrap().clone();
        let (cell, parent, generation) = (i32s(&cell), i32s(&parent), i32s(&generation));
        let (birth, end_step) = (i64s(&birth), i64s(&end_step));
        let end = end.as_any().downcast_ref::<StringArray>().unwrap().clone();
        for r in 0..b.num_rows() {
            out.push((
                cell.value(r),
                parent.is_valid(r).then(|| parent.value(r)),
                generation.value(r),
                birth.value(r),
                end_step.value(r),
                end.value(r).to_string(),
            ));
        }
    }
    out.sort();
    out
}

/// Per observed step: (step, per cell (id, beads, area, target)).
type Samples = Arc<Mutex<Vec<(u64, Vec<(u32, usize, f64, f64)>)>>>;

type CellsQuery<'w, 's> = Query<'w, 's, (&'static CellId, &'static Ring, &'static TargetArea)>;

fn sampler(every: u64, into: Samples) -> impl FnMut(Res<Clock>, Res<Beads>, CellsQuery) {
    move |clock, beads, cells| {
        if !clock.step.is_multiple_of(every) {
            return;
        }
        let mut row: Vec<(u32, usize, f64, f64)> = cells
            .iter()
            .map(|(id, ring, target)| {
                let r = ring.range();
                let area = tissue_ecs::geometry::area(&beads.x[r.clone()], &beads.y[r]);
                (id.0, ring.len as usize, area, target.now)
            })
            .collect();
        row.sort_by_key(|c| c.0);
        into.lock().unwrap().push((clock.step, row));
    }
}

#[test]
fn a_free_cell_divides_when_its_target_area_has_doubled_and_keeps_its_free_area_meanwhile() {
    // g such that the target doubles after 500.5 checks of 100 steps: the division comes at the
    // first check past it, step 50100, and the daughters' at step 100200. (A cycle of 50 time
    // units is slow beside the ring's breathing relaxation, c M^2 / (4 pi^2 K_s) ~ 0.3, so the
    // area keeps up with the bead count to within g times that, 0.4 %.)
    let g = std::f64::consts::LN_2 / 50.05;
    let text = format!(
        "Scene(seed: 3, box: Periodic(side: 30.0), cells: Random(count: 1, beads: 50),
         params: (dt: 0.001, f_mot: 0.0),
         stages: [Active(steps: 105000)],
         growth: (rate: {g:e}, check_every: 100),
         output: (frames: (trigger: Periodic(period: 5000))))"
    );
    let scene = LoadedScene::from_text("one.ron".into(), &text, &[]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut sim = Simulation::new(&scene, Some(&run), false).unwrap();
    let samples: Samples = Arc::default();
    sim.add_systems(StepSet::Observe, sampler(500, Arc::clone(&samples)));
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Completed);
    let p = scene.params;
    let free = |n: usize| free_area(n, p.k_s, p.l0, p.pressure);
    let a0 = free(50);
    let expected: Lineage = vec![
        (0, None, 0, 0, 50100, "divided".into()),
        (1, Some(0), 1, 50100, 100200, "divided".into()),
        (2, Some(0), 1, 50100, 100200, "divided".into()),
        (3, Some(1), 2, 100200, 105000, "alive".into()),
        (4, Some(1), 2, 100200, 105000, "alive".into()),
        (5, Some(2), 2, 100200, 105000, "alive".into()),
        (6, Some(2), 2, 100200, 105000, "alive".into()),
    ];
    assert_eq!(lineage(&run), expected);
    let samples = samples.lock().unwrap();
    let mut checked = 0;
    // Per cell, its bead count one sample ago and two samples ago.
    let mut before: std::collections::HashMap<u32, (usize, usize)> = Default::default();
    for (step, cells) in samples.iter() {
        for &(id, n, area, target) in cells {
            // The target follows exp(g t) from the birth target (a0, then half the mother's).
            let since_birth = match id {
                0 => *step,
                1 | 2 => step - 50100,
                _ => step - 100200,
            };
            let birth = a0
                * [1.0, 0.5 * (g * 50.1).exp(), 0.25 * (g * 50.1).exp().powi(2)]
                    [(id as usize + 1).ilog2() as usize];
            let want = birth * (g * 0.001 * (since_birth / 100 * 100) as f64).exp();
            assert!(
                (target - want).abs() < 1e-9 * want,
                "cell {id} at {step}: {target} {want}"
            );
            // Once the daughters have shed the beads of the cut (one per check), the bead
            // count is within one of the target's (the free area of one bead more would exceed
            // it, that of one fewer fall short). Before it divides (its daughters press on each
            // other), once its count has not changed for 1000 steps (3 relaxation times), the
            // area of the first cell is that of its free ring.
            let (one_ago, two_ago) = before.get(&id).copied().unwrap_or((0, 0));
            // (The first cell starts as a circle of radius 1 and inflates over ~2000 steps.)
            if since_birth >= 20_000 || (id == 0 && *step >= 5000) {
                assert!(
                    free(n - 1) < target && target < free(n + 1),
                    "{id} at {step}: {n}"
                );
                if id == 0 && one_ago == n && two_ago == n {
                    assert!(
                        (area - free(n)).abs() < 0.01 * free(n),
                        "{id} at {step}: {area} {n}"
                    );
                    checked += 1;
                }
            }
            before.insert(id, (n, one_ago));
        }
    }
    assert!(checked > 40, "{checked}");
}

#[test]
fn a_growing_tissue_divides_without_overlap_and_resumes_to_the_bit_across_divisions() {
    // Cells of 20 beads doubling every 1000 steps: 6 cells become about 40 in 2800 steps,
    // checked for interpenetration every 10 steps.
    let text = "Scene(seed: 11, box: Periodic(side: 12.0),
        cells: Random(count: 6, beads: 20, radius: 0.5), params: (k_adh: 5.0),
        stages: [Passive(steps: 200), Active(steps: 2600)],
        growth: (rate: 0.6931, check_every: 20),
        safety: (overlap_check: Periodic(period: 10)),
        output: (frames: (trigger: Periodic(period: 100)), observables: Periodic(period: 50),
                 checkpoint: Periodic(period: 100000)))";
    let scene = LoadedScene::from_text("grow.ron".into(), text, &[]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (reference, run) = (dir.path().join("reference"), dir.path().join("run"));
    let mut sim = Simulation::new(&scene, Some(&reference), false).unwrap();
    let report = sim.run(&mut |_| {}).unwrap();
    assert_eq!(report.status, Status::Completed, "{:?}", report.fault);
    let cells_at_end = sim.world.resource::<Beads>().cells();
    assert!((24..=60).contains(&cells_at_end), "{cells_at_end}");
    drop(sim);
    let tree = lineage(&reference);
    let divided = tree.iter().filter(|r| r.5 == "divided").count();
    assert_eq!(tree.len(), 6 + 2 * divided);
    assert_eq!(tree.len() - divided, cells_at_end);
    // Ids are never reused, and every daughter's parent divided at the daughter's birth.
    let ids: std::collections::BTreeSet<i32> = tree.iter().map(|r| r.0).collect();
    assert_eq!(ids.len(), tree.len());
    for r in &tree {
        if let Some(parent) = r.1 {
            let p = tree.iter().find(|q| q.0 == parent).unwrap();
            assert_eq!((p.5.as_str(), p.4, p.2 + 1), ("divided", r.3, r.2));
        }
    }
    // Stopped at a step between divisions, resumed from there.
    let mut sim = Simulation::new(&scene, Some(&run), false).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    sim.set_stop_flag(Arc::clone(&stop));
    sim.add_systems(StepSet::Observe, move |clock: Res<Clock>| {
        if clock.step == 1730 {
            stop.store(true, Ordering::Relaxed);
        }
    });
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Interrupted);
    drop(sim);
    let (mut sim, refused) = Simulation::resume(&run, false).unwrap();
    assert!(refused.is_empty(), "{refused:?}");
    assert_eq!(sim.world.resource::<Clock>().step, 1730);
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Completed);
    for table in ["frames", "cells", "observables"] {
        assert!(
            runner::rows(&run, table) == runner::rows(&reference, table),
            "{table}"
        );
    }
    assert_eq!(lineage(&run), tree);
}

/// A user's system: at step 300 removes cell 2 and adds a small cell of 12 beads at (3, 3).
fn cull_and_seed(clock: Res<Clock>, mut edits: ResMut<TissueEdits>) {
    if clock.step != 300 {
        return;
    }
    edits.remove(CellId(2));
    let (x, y) = (0..12)
        .map(|k| {
            let phi = std::f64::consts::TAU * f64::from(k) / 12.0;
            (3.0 + 0.3 * phi.cos(), 3.0 + 0.3 * phi.sin())
        })
        .unzip();
    edits.add(NewCell {
        x,
        y,
        theta: Some(0.5),
        mechanics: Mechanics {
            k_s: 120.0,
            l0: 0.1,
            pressure: 25.0,
        },
        motility: Motility {
            f_mot: 0.0,
            d_r: 0.0,
        },
        target: TargetArea::default(),
        parent: None,
    });
}

#[test]
fn a_users_system_removes_and_adds_cells_with_ids_never_reused() {
    let text = "Scene(seed: 2, box: Periodic(side: 10.0),
        cells: Random(count: 4, beads: 16, radius: 0.5),
        stages: [Passive(steps: 600)],
        output: (frames: (trigger: Periodic(period: 100))))";
    let scene = LoadedScene::from_text("edit.ron".into(), text, &[]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut sim = Simulation::new(&scene, Some(&run), false).unwrap();
    sim.add_systems(StepSet::Observe, cull_and_seed);
    let report = sim.run(&mut |_| {}).unwrap();
    assert_eq!(report.status, Status::Completed, "{:?}", report.fault);
    assert_eq!(
        lineage(&run),
        vec![
            (0, None, 0, 0, 600, "alive".into()),
            (1, None, 0, 0, 600, "alive".into()),
            (2, None, 0, 0, 301, "removed".into()),
            (3, None, 0, 0, 600, "alive".into()),
            // Added in Observe at step 300, applied in the next step's Topology set.
            (4, None, 0, 301, 600, "alive".into()),
        ]
    );
    // The frames carry the ids: cell 2 stops at step 300, cell 4 (12 beads) starts at 400.
    let frames = runner::rows(&run, "frames");
    let beads_of = |step: u64, cell: u64| {
        frames
            .iter()
            .filter(|r| r[0] == step && r[3] == cell)
            .count()
    };
    assert_eq!((beads_of(300, 2), beads_of(400, 2)), (16, 0));
    assert_eq!((beads_of(300, 4), beads_of(400, 4)), (0, 12));
    assert_eq!(beads_of(600, 3), 16);
}

#[test]
fn an_edit_of_a_cell_that_does_not_live_stops_the_run_with_what_was_wrong() {
    let text = "Scene(seed: 2, box: Periodic(side: 10.0),
        cells: Random(count: 2, beads: 16, radius: 0.5), stages: [Passive(steps: 50)])";
    let scene = LoadedScene::from_text("bad.ron".into(), text, &[]).unwrap();
    let mut sim = Simulation::new(&scene, None, false).unwrap();
    sim.add_systems(
        StepSet::Observe,
        |clock: Res<Clock>, mut edits: ResMut<TissueEdits>| {
            if clock.step == 10 {
                edits.divide(CellId(9));
            }
        },
    );
    let report = sim.run(&mut |_| {}).unwrap();
    assert_eq!(report.status, Status::Failed);
    let message = report.fault.unwrap().to_string();
    assert!(
        message.contains("step 11") && message.contains("cell 9 to divide does not live"),
        "{message}"
    );
}

#[test]
fn growth_settings_out_of_range_are_named_with_their_field() {
    let text = "Scene(seed: 2, box: Periodic(side: 10.0),
        cells: Random(count: 2, beads: 16, radius: 0.5), stages: [Passive(steps: 50)],
        growth: (rate: -1.0, divide_ratio: 0.5, inhibit_below: Some(1.5)))";
    let err = LoadedScene::from_text("bad.ron".into(), text, &[])
        .unwrap_err()
        .to_string();
    for field in ["growth.rate", "growth.divide_ratio", "growth.inhibit_below"] {
        assert!(err.contains(field), "{field}: {err}");
    }
}

#[test]
fn check_reports_the_cell_cycle_and_the_lag_of_a_growing_scene() {
    let (scene, _) = LoadedScene::load(Path::new("proliferation"), &[]).unwrap();
    let text = tissue_ecs::check::report(&scene).text;
    // Target areas double every 20 time units (rate ln 2 / 20) at dt 0.001.
    assert!(text.contains("= 20.0000 (20000 steps)"), "{text}");
    // c M^2 / (4 pi^2 K_s) = 0.5 * 2500 / (4 pi^2 120) = 0.2639; lag 0.03466 * 0.2639 = 0.91 %.
    assert!(
        text.contains("= 0.2639") && text.contains("0.91 %"),
        "{text}"
    );
}

/// Every value of every row of the `lineage` table, as text, sorted: a row lost or doubled
/// shows.
fn lineage_rows(run: &Path) -> Vec<String> {
    let mut rows: Vec<String> = lineage(run).iter().map(|r| format!("{r:?}")).collect();
    rows.sort();
    rows
}

#[test]
fn a_growing_run_killed_at_random_moments_and_resumed_each_time_ends_as_one_that_never_stopped() {
    use rand::{RngExt, SeedableRng};
    use std::process::{Command, Stdio};
    use std::time::Duration;
    // The longer version (a run ten times as long, 200 stops):
    // TISSUE_ECS_SOAK_KILLS=200 cargo test --release --test growth killed_at_random
    let kills: usize = std::env::var("TISSUE_ECS_SOAK_KILLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    // 10,000 active steps per stop: on any machine most stops land while it runs.
    let active = 10_000 * kills;
    let text = format!(
        "Scene(seed: 21, box: Periodic(side: 14.0),
        cells: Random(count: 8, beads: 20, radius: 0.5), params: (k_adh: 5.0),
        stages: [Passive(steps: 500), Active(steps: {active})],
        growth: (rate: 0.07, check_every: 50, inhibit_below: 0.8, death_rate: 0.005,
                 random_start: true),
        output: (frames: (trigger: Periodic(period: 500)), observables: Periodic(period: 100),
                 flush: Periodic(period: 1300), checkpoint: Periodic(period: 700)))"
    );
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("soak.ron");
    std::fs::write(&scene, &text).unwrap();
    let run_cli =
        |args: &[&std::ffi::OsStr]| Command::new(runner::BIN).args(args).output().unwrap();
    let reference = dir.path().join("reference");
    let o = run_cli(&[
        "scene".as_ref(),
        scene.as_os_str(),
        "--out".as_ref(),
        reference.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let tables = |run: &Path| -> Vec<Vec<Vec<u64>>> {
        ["frames", "cells", "observables"]
            .iter()
            .map(|t| runner::rows(run, t))
            .collect()
    };
    let (expected, expected_lineage) = (tables(&reference), lineage_rows(&reference));
    assert!(expected_lineage.iter().any(|r| r.contains("divided")));
    assert!(expected_lineage.iter().any(|r| r.contains("died")));
    let run = dir.path().join("killed");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(32);
    let (mut hit, mut started) = (0, false);
    for k in 0..kills {
        let mut cmd = Command::new(runner::BIN);
        if started {
            cmd.arg("resume").arg(&run);
        } else {
            // No checkpoint yet: start over (the directory may hold the killed start).
            cmd.arg("scene")
                .arg(&scene)
                .arg("--out")
                .arg(&run)
                .arg("--overwrite");
        }
        let mut child = cmd.stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(Duration::from_millis(rng.random_range(100..500)));
        // Every fourth stop is a SIGTERM (a scheduler's time limit), the others SIGKILL.
        let signal = if k % 4 == 3 { "-TERM" } else { "-KILL" };
        let sent = Command::new("kill")
            .arg(signal)
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(sent.success());
        let status = child.wait().unwrap();
        hit += usize::from(!status.success());
        started = started || !checkpoint_free(&run);
        for t in ["frames", "cells", "observables", "lineage"] {
            if run.join(t).is_dir() {
                tissue_ecs::output::read_table(&run.join(t)).unwrap();
            }
        }
    }
    let o = run_cli(&["resume".as_ref(), run.as_os_str()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        hit * 4 >= kills * 3,
        "only {hit} of {kills} stops hit a running simulation"
    );
    assert!(
        tables(&run) == expected,
        "tables differ from the uninterrupted run"
    );
    assert_eq!(lineage_rows(&run), expected_lineage);
}

/// Whether a run directory has no checkpoint yet (a kill before the first one means starting
/// over).
fn checkpoint_free(run: &Path) -> bool {
    tissue_ecs::checkpoint::list(run).is_empty()
}
