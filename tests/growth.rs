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

/// A table's rows as record batches, every table of an analysis directory by name.
fn analysis_tables(dir: &Path) -> Vec<(String, Vec<arrow_array::RecordBatch>)> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let read = |n: &String| tissue_ecs::output::read_table(&dir.join(n)).unwrap();
    names.iter().map(|n| (n.clone(), read(n))).collect()
}

/// Every value of an integer or float column of a table, as f64, in row order.
fn numbers(table: &Path, name: &str) -> Vec<f64> {
    use arrow_array::{Float64Array, Int32Array, Int64Array};
    let mut out = Vec::new();
    for b in tissue_ecs::output::read_table(table).unwrap() {
        let c = b.column_by_name(name).unwrap().as_any();
        if let Some(a) = c.downcast_ref::<Float64Array>() {
            out.extend(a.iter().map(|v| v.unwrap_or(f64::NAN)));
        } else if let Some(a) = c.downcast_ref::<Int64Array>() {
            out.extend(a.values().iter().map(|&v| v as f64));
        } else {
            let a = c.downcast_ref::<Int32Array>().unwrap();
            out.extend(a.values().iter().map(|&v| f64::from(v)));
        }
    }
    out
}

/// The analysis of a tissue that grows, divides and loses cells:
/// - the in-run probe and `analyze` on the written tables give the same tables, bit for bit;
/// - the MSD (from t0 and time-averaged) is the mean over exactly the cells present at both
///   ends of each lag, against the pair-by-pair sums of the `cells` table (1e-12);
/// - per-frame rows name the cells of their frame, Z is twice the contacts over the cells
///   present, phi is their area over the box's, and T1 events involve only cells present;
/// - `mobility` has one row per cell seen, over the part of the window it lived.
#[test]
fn a_changing_tissue_is_analysed_over_the_cells_present() {
    use std::collections::{BTreeMap, BTreeSet};
    let text = "Scene(seed: 5, box: Periodic(side: 12.0),
        cells: Random(count: 6, beads: 20, radius: 0.5), params: (k_adh: 5.0),
        stages: [Passive(steps: 200), Active(steps: 3800)],
        growth: (rate: 0.35, check_every: 20, death_rate: 0.15, random_start: true),
        output: (frames: (trigger: Periodic(period: 100)), checkpoint: Periodic(period: 100000)),
        analysis: (from: 200, t1_persist: 2))";
    let dir = tempfile::tempdir().unwrap();
    let (run, err) = runner::run_scene_text(dir.path(), "grow", text, &[]);
    assert!(err.contains("analysis:"), "{err}");
    let again = dir.path().join("again");
    let o = std::process::Command::new(runner::BIN)
        .arg("analyze")
        .arg(&run)
        .args(["--from", "200", "--t1-persist", "2", "--out"])
        .arg(&again)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (
        analysis_tables(&run.join("analysis")),
        analysis_tables(&again),
    );
    assert_eq!(a.len(), b.len());
    for ((na, ta), (nb, tb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert_eq!(
            ta, tb,
            "table {na} differs between the in-run analysis and analyze"
        );
    }
    // The cells table: per step, id -> (x, y, area).
    let cells = run.join("cells");
    let (step, id) = (numbers(&cells, "step"), numbers(&cells, "cell"));
    let (x, y, area) = (
        numbers(&cells, "x"),
        numbers(&cells, "y"),
        numbers(&cells, "area"),
    );
    let mut by_step: BTreeMap<i64, BTreeMap<i64, (f64, f64, f64)>> = BTreeMap::new();
    for r in 0..step.len() {
        by_step
            .entry(step[r] as i64)
            .or_default()
            .insert(id[r] as i64, (x[r], y[r], area[r]));
    }
    by_step.retain(|&s, _| s >= 200);
    let samples: Vec<&BTreeMap<i64, (f64, f64, f64)>> = by_step.values().collect();
    let counts: Vec<usize> = samples.iter().map(|s| s.len()).collect();
    let lineage = lineage(&run);
    let ended = lineage.iter().filter(|r| r.5 != "alive").count();
    assert!(
        counts.last() > counts.first() && ended >= 6,
        "the tissue must change: {counts:?}, {ended} ended"
    );
    assert!(lineage.iter().any(|r| r.5 == "died"), "{lineage:?}");
    // MSD over the cells present at both ends, pair by pair.
    let msd_of = |origins: &mut dyn Iterator<Item = usize>, lag: usize| {
        let (mut sum, mut n) = (0.0, 0usize);
        for o in origins.filter(|o| o + lag < samples.len()) {
            for (c, p) in samples[o] {
                if let Some(q) = samples[o + lag].get(c) {
                    sum += (q.0 - p.0).powi(2) + (q.1 - p.1).powi(2);
                    n += 1;
                }
            }
        }
        (sum / n as f64, n)
    };
    let msd = run.join("analysis/msd");
    let (lags, m, m_t0, n) = (
        numbers(&msd, "lag_steps"),
        numbers(&msd, "msd"),
        numbers(&msd, "msd_t0"),
        numbers(&msd, "samples"),
    );
    assert_eq!(lags.len(), samples.len() - 1);
    for k in 0..lags.len() {
        let lag = k + 1;
        assert_eq!(lags[k], 100.0 * lag as f64);
        let (want, count) = msd_of(&mut (0..samples.len()), lag);
        assert_eq!(n[k] as usize, count, "lag {lag}");
        if count == 0 {
            // No cell lives across the lag: no estimate.
            assert!(m[k].is_nan(), "lag {lag}");
            continue;
        }
        assert!(
            (m[k] - want).abs() <= 1e-12 * want,
            "lag {lag}: {} {want}",
            m[k]
        );
        let (want_t0, count_t0) = msd_of(&mut std::iter::once(0), lag);
        if count_t0 == 0 {
            assert!(m_t0[k].is_nan());
        } else {
            assert!((m_t0[k] - want_t0).abs() <= 1e-12 * want_t0, "lag {lag}");
        }
    }
    // Per-frame rows name the cells of their frame.
    let present = |s: i64| -> BTreeSet<i64> { by_step[&s].keys().copied().collect() };
    let structure = run.join("analysis/cell_structure");
    let (s_step, s_cell) = (numbers(&structure, "step"), numbers(&structure, "cell"));
    let mut named: BTreeMap<i64, BTreeSet<i64>> = BTreeMap::new();
    for (s, c) in s_step.iter().zip(&s_cell) {
        named.entry(*s as i64).or_default().insert(*c as i64);
    }
    for (s, ids) in &named {
        assert_eq!(ids, &present(*s), "cell_structure at step {s}");
    }
    let contacts = run.join("analysis/contacts");
    let (c_step, ca, cb) = (
        numbers(&contacts, "step"),
        numbers(&contacts, "cell_a"),
        numbers(&contacts, "cell_b"),
    );
    let mut pairs: BTreeMap<i64, usize> = BTreeMap::new();
    for r in 0..c_step.len() {
        let s = c_step[r] as i64;
        assert!(present(s).contains(&(ca[r] as i64)) && present(s).contains(&(cb[r] as i64)));
        assert!(ca[r] < cb[r]);
        *pairs.entry(s).or_default() += 1;
    }
    let tissue = run.join("analysis/tissue");
    let (t_step, z, phi) = (
        numbers(&tissue, "step"),
        numbers(&tissue, "mean_z"),
        numbers(&tissue, "area_fraction"),
    );
    assert_eq!(t_step.len(), samples.len());
    for r in 0..t_step.len() {
        let s = t_step[r] as i64;
        let n = by_step[&s].len() as f64;
        let contacts = pairs.get(&s).copied().unwrap_or(0) as f64;
        assert!((z[r] - 2.0 * contacts / n).abs() < 1e-12, "step {s}");
        let a: f64 = by_step[&s].values().map(|c| c.2.abs()).sum();
        assert!(
            (phi[r] - a / 144.0).abs() < 1e-12,
            "step {s}: {} {}",
            phi[r],
            a / 144.0
        );
    }
    let t1 = run.join("analysis/t1_events");
    let t1_step = numbers(&t1, "step");
    for name in ["lost_a", "lost_b", "gained_a", "gained_b"] {
        for (s, c) in t1_step.iter().zip(numbers(&t1, name)) {
            assert!(
                present(*s as i64).contains(&(c as i64)),
                "{name} {c} at {s}"
            );
        }
    }
    // Mobility: every cell seen, over its own part of the window.
    let mobility = run.join("analysis/mobility");
    let (m_cell, from, to) = (
        numbers(&mobility, "cell"),
        numbers(&mobility, "from_step"),
        numbers(&mobility, "to_step"),
    );
    let seen: BTreeSet<i64> = by_step.values().flat_map(|s| s.keys().copied()).collect();
    assert_eq!(
        m_cell.iter().map(|&c| c as i64).collect::<BTreeSet<_>>(),
        seen
    );
    for r in 0..m_cell.len() {
        let c = m_cell[r] as i64;
        let life: Vec<i64> = by_step
            .iter()
            .filter(|(_, s)| s.contains_key(&c))
            .map(|(&s, _)| s)
            .collect();
        assert_eq!(
            (from[r] as i64, to[r] as i64),
            (life[0], life[life.len() - 1])
        );
    }
    assert_eq!(
        numbers(&run.join("analysis/cell_diffusivity"), "cell"),
        m_cell
    );
    // `render` follows each cell's own track too: trajectories, arrows and mobility colours.
    let png = dir.path().join("grow.png");
    let o = std::process::Command::new(runner::BIN)
        .arg("render")
        .arg(&run)
        .args([
            "--trajectories",
            "--arrows",
            "--color",
            "mobility",
            "--size",
            "200",
        ])
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
}

/// The neighbour list is always what a build from the saved reference positions gives, entry
/// for entry: after an edit batch it is patched (only the beads near fresh rings searched again)
/// rather than rebuilt, and a resume, which rebuilds it from those positions, continues it.
/// Checked at every step of a tissue that divides, reshapes and loses cells, in a periodic box
/// and between rigid walls.
#[test]
fn after_an_edit_the_patched_list_is_the_list_a_build_would_give() {
    for domain in ["Periodic(side: 12.0)", "Rigid(side: 12.0)"] {
        patched_list_matches_a_build(domain);
    }
}

fn patched_list_matches_a_build(domain: &str) {
    use tissue_ecs::neighbour::{CellList, NeighbourList, build_verlet_list};
    use tissue_ecs::tissue::{SimBox, StepParams, StepState, Workspace};
    let text = format!(
        "Scene(seed: 5, box: {domain},
        cells: Random(count: 8, beads: 20, radius: 0.5), params: (k_adh: 5.0),
        stages: [Passive(steps: 200), Active(steps: 2400)],
        growth: (rate: 0.5, check_every: 20, death_rate: 0.2, random_start: true))"
    );
    let scene = LoadedScene::from_text("patch.ron".into(), &text, &[]).unwrap();
    let mut sim = Simulation::new(&scene, None, false).unwrap();
    // (steps checked, patches seen, last (full builds, list versions)).
    let seen = Arc::new(Mutex::new((0usize, 0usize, (0u64, 0u64))));
    let log = Arc::clone(&seen);
    sim.add_systems(
        StepSet::Observe,
        move |beads: Res<Beads>,
              state: Res<StepState>,
              ws: Res<Workspace>,
              sbox: Res<SimBox>,
              params: Res<StepParams>| {
            if state.ref_x.is_empty() {
                return;
            }
            let radius = params.law.rc_adh + params.skin;
            let (mut built, mut bins) = (NeighbourList::default(), CellList::default());
            let side = sbox.search_side(radius);
            build_verlet_list(
                &mut built,
                &mut bins,
                &state.ref_x,
                &state.ref_y,
                &beads.cell,
                side,
                radius,
            );
            let l = &ws.list;
            assert_eq!(l.offsets, built.offsets);
            assert_eq!(l.pairs, built.pairs);
            assert_eq!(l.ghost_source, built.ghost_source);
            assert_eq!(l.ghost_shift, built.ghost_shift);
            assert_eq!((&l.ref32_x, &l.ref32_y), (&built.ref32_x, &built.ref32_y));
            assert_eq!(l.ref_error.to_bits(), built.ref_error.to_bits());
            let mut s = log.lock().unwrap();
            let versions = (state.list_builds, l.builds);
            s.0 += 1;
            // A new list version without a full build is a patch.
            s.1 += usize::from(versions.1 > s.2.1 && versions.0 == s.2.0);
            s.2 = versions;
        },
    );
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Completed);
    let cells = sim.world.resource::<Beads>().cells();
    let (checked, patches, _) = *seen.lock().unwrap();
    println!("{domain}: checked {checked} steps, {patches} patches, {cells} cells at the end");
    assert!(checked >= 2600, "{checked}");
    assert!(patches >= 20, "{patches} patches");
    assert!(cells != 8, "the tissue must change: {cells} cells");
}
