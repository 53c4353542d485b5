//! Reliability: SIGKILL at random moments and SIGTERM, then `tissue-ecs resume`, give tables
//! identical to an uninterrupted run; damaged checkpoints are refused and the previous one used.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use rand::{RngExt, SeedableRng};
use tissue_ecs::checkpoint;

mod runner;

use runner::BIN;

const SCENE: &str = "Scene(
    seed: 5,
    box: Periodic(side: 11.5),
    cells: Random(count: 16, beads: 20, radius: 0.6),
    params: (k_adh: 30.0),
    stages: [Passive(steps: 3000), Active(steps: 60000)],
    output: (
        frames: (trigger: Periodic(period: 100)),
        observables: Periodic(period: 50),
        flush: Periodic(period: 700),
        checkpoint: Periodic(period: 1500),
    ),
)";

fn tables(run: &Path) -> Vec<Vec<Vec<u64>>> {
    ["frames", "cells", "observables"]
        .iter()
        .map(|t| runner::rows(run, t))
        .collect()
}

fn status(run: &Path) -> String {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("manifest.json")).unwrap()).unwrap();
    m["status"].as_str().unwrap().to_string()
}

fn setup() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.ron");
    std::fs::write(&scene, SCENE).unwrap();
    let reference = dir.path().join("reference");
    let o = Command::new(BIN)
        .arg("scene")
        .arg(&scene)
        .arg("--out")
        .arg(&reference)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (dir, scene, reference)
}

/// Starts `tissue-ecs scene SCENE --out RUN` in the background.
fn spawn_scene(scene: &Path, run: &Path) -> std::process::Child {
    Command::new(BIN)
        .arg("scene")
        .arg(scene)
        .arg("--out")
        .arg(run)
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn resume(run: &Path) -> std::process::Output {
    Command::new(BIN).arg("resume").arg(run).output().unwrap()
}

#[test]
fn sigkill_at_random_moments_then_resume_gives_identical_tables() {
    let (dir, scene, reference) = setup();
    let expected = tables(&reference);
    assert_eq!(expected[0].len(), 631 * 320, "frames at 0, 100, ..., 63000");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let mut resumed = 0;
    for round in 0..4 {
        let run = dir.path().join(format!("killed{round}"));
        let mut child = spawn_scene(&scene, &run);
        // From the first checkpoint (step 0) on, a kill can be resumed; wait for it, then kill at
        // a random moment.
        while checkpoint::list(&run).is_empty() {
            std::thread::sleep(Duration::from_millis(1));
        }
        std::thread::sleep(Duration::from_millis(rng.random_range(100..900)));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        // Every file stays readable after the kill.
        for t in ["frames", "cells", "observables"] {
            tissue_ecs::output::read_table(&run.join(t)).unwrap();
        }
        // A second kill, during the resume, in half the rounds.
        if round % 2 == 1 {
            let mut again = Command::new(BIN)
                .arg("resume")
                .arg(&run)
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            std::thread::sleep(Duration::from_millis(rng.random_range(50..300)));
            again.kill().unwrap();
            again.wait().unwrap();
        }
        let o = resume(&run);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "round {round}: {err}");
        assert!(
            err.contains("resuming") || err.contains("nothing to resume"),
            "{err}"
        );
        resumed += usize::from(err.contains("resuming"));
        assert_eq!(status(&run), "completed");
        assert!(
            tables(&run) == expected,
            "round {round}: tables differ from the uninterrupted run"
        );
    }
    assert!(
        resumed >= 3,
        "only {resumed} of 4 kills hit a running simulation"
    );
}

#[test]
fn sigterm_checkpoints_marks_interrupted_and_resumes_cleanly() {
    let (dir, scene, reference) = setup();
    let run = dir.path().join("term");
    let child = Command::new(BIN)
        .arg("scene")
        .arg(&scene)
        .arg("--out")
        .arg(&run)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(400));
    let pid = child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted at step") && err.contains("tissue-ecs resume"),
        "{err}"
    );
    assert_eq!(status(&run), "interrupted");
    let newest = checkpoint::list(&run).pop().expect("a checkpoint");
    let step = checkpoint::read(&newest).unwrap().clock.step;
    assert!(
        err.contains(&format!("interrupted at step {step}")),
        "the checkpoint is at the stop: {err}"
    );
    let o = resume(&run);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tables(&run) == tables(&reference));
}

#[test]
fn damaged_checkpoints_are_refused_and_the_previous_one_is_used() {
    let (dir, scene, reference) = setup();
    let run = dir.path().join("damaged");
    let mut child = spawn_scene(&scene, &run);
    // Wait for three checkpoints, then kill.
    while checkpoint::list(&run).len() < 3 {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let ckpts = checkpoint::list(&run);
    let (newest, second) = (&ckpts[ckpts.len() - 1], &ckpts[ckpts.len() - 2]);
    // Flip one byte in the middle of the newest, truncate the second newest.
    let mut bytes = std::fs::read(newest).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x10;
    std::fs::write(newest, &bytes).unwrap();
    let bytes = std::fs::read(second).unwrap();
    std::fs::write(second, &bytes[..bytes.len() - 100]).unwrap();
    let o = resume(&run);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("checkpoint refused") && err.contains("checksum mismatch"),
        "{err}"
    );
    assert_eq!(err.matches("checkpoint refused").count(), 2, "{err}");
    assert!(tables(&run) == tables(&reference));
}

#[test]
fn checkpoint_format_round_trips_and_detects_every_single_byte_flip() {
    use rand::SeedableRng;
    use tissue_ecs::state::{SavedCell, SavedClock, SavedState};
    use tissue_ecs::tissue::{
        Birth, CellState, Mechanics, Motility, Polarity, Ring, StepState, TargetArea,
    };
    let mut noise = rand_chacha::ChaCha8Rng::from_seed(std::array::from_fn(|k| k as u8));
    noise.set_stream(1);
    noise.set_word_pos(123_456_789_012_345_678_901_234_567);
    let cell = |id: u32, first: u32, pressure: f64| SavedCell {
        id,
        ring: Ring { first, len: 3 },
        state: CellState {
            polarity: Polarity {
                theta: 17.25 + f64::from(id),
            },
            mechanics: Mechanics {
                k_s: 1.0,
                l0: 0.1,
                pressure,
            },
            motility: Motility {
                f_mot: 0.04,
                d_r: 1e-3,
            },
            birth: Birth {
                parent: (id > 4).then_some(2),
                step: 40 + u64::from(id),
                generation: id,
            },
            target: TargetArea {
                now: 3.5 + f64::from(id),
                birth: 2.0,
            },
        },
    };
    let state = SavedState {
        clock: SavedClock {
            step: 77,
            stage: 1,
            stage_start: 50,
            active: true,
        },
        noise: noise.clone(),
        topology: {
            let mut t = noise;
            t.set_stream(2);
            t
        },
        next_id: 8,
        step: StepState {
            ref_x: vec![1.0, -2.4, 3.0, 0.5, 0.6, 0.7],
            ref_y: vec![0.0, 0.2, 0.3, 0.1, 0.1, 0.1],
            list_builds: 4,
            max_drift_squared: 0.0123,
            last_max_step: 0.004,
        },
        tables: vec![("frames".into(), 2, 60)],
        scene_crc: 99,
        // Slot order is not id order once cells have divided.
        cells: vec![cell(7, 0, 0.025), cell(1, 3, 0.1 + 0.2)],
        x: vec![1.0, -2.5, 1e300, 0.5, 0.6, 0.7],
        y: vec![0.1, 0.2, f64::MIN_POSITIVE, 0.1, -0.0, 0.1],
    };
    let bytes = checkpoint::to_bytes(&state);
    let p = Path::new("t.bin");
    let back = checkpoint::from_bytes(p, &bytes).unwrap();
    assert_eq!(back, state);
    // To the bit, signed zero included.
    assert_eq!(back.y[4].to_bits(), (-0.0f64).to_bits());
    for k in 0..bytes.len() {
        let mut b = bytes.clone();
        b[k] ^= 0x01;
        assert!(
            checkpoint::from_bytes(p, &b).is_err(),
            "flip at byte {k} not detected"
        );
    }
    for cut in [0, 7, 24, bytes.len() / 2, bytes.len() - 1] {
        assert!(
            checkpoint::from_bytes(p, &bytes[..cut]).is_err(),
            "cut at {cut}"
        );
    }
    // A state that does not hold together is refused even with a good checksum.
    let mut bad = state.clone();
    bad.cells[1].ring.first = 2;
    let err = checkpoint::from_bytes(p, &checkpoint::to_bytes(&bad)).unwrap_err();
    assert!(err.to_string().contains("inconsistent state"), "{err}");
    // So is one with an id given twice, or one not below the next id.
    let mut twice = state.clone();
    twice.cells[1].id = 7;
    let mut beyond = state.clone();
    beyond.next_id = 7;
    for bad in [twice, beyond] {
        let err = checkpoint::from_bytes(p, &checkpoint::to_bytes(&bad)).unwrap_err();
        assert!(err.to_string().contains("repeated or not below"), "{err}");
    }
}

#[test]
fn checkpoints_of_the_older_formats_are_refused_with_what_to_do() {
    for version in [1u32, 2] {
        // The older formats' framing: magic, version, then anything, then the CRC of it all.
        let mut bytes = checkpoint::MAGIC.to_vec();
        bytes.extend_from_slice(&version.to_le_bytes());
        bytes.extend_from_slice(&[0u8; 40]);
        let crc = crc32fast::hash(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        let err = checkpoint::from_bytes(Path::new("old.bin"), &bytes)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("old.bin")
                && err.contains(&format!("format version {version}"))
                && err.contains("resume the run with the build that"),
            "{err}"
        );
    }
}

#[test]
fn an_unwritable_output_directory_fails_early_and_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.ron");
    std::fs::write(&scene, SCENE).unwrap();
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "not a directory").unwrap();
    let out = blocker.join("run");
    let o = runner::scene_output(&scene, &out, &[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("a-file/run") && err.lines().count() < 6,
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(&blocker).unwrap(),
        "not a directory"
    );
}

/// A user's system that changes a saved component: every cell's pressure grows by a factor each
/// step, so where it stands depends on the whole history.
fn inflate(mut cells: bevy_ecs::prelude::Query<&mut tissue_ecs::tissue::Mechanics>) {
    for mut m in &mut cells {
        m.pressure *= 1.0 + 2e-5;
    }
}

#[test]
fn what_a_users_system_changes_in_a_cell_survives_a_resume_to_the_bit() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use tissue_ecs::scene::LoadedScene;
    use tissue_ecs::schedule::StepSet;
    use tissue_ecs::sim::{Simulation, Status};
    use tissue_ecs::tissue::Mechanics;
    let text = "Scene(seed: 8, box: Periodic(side: 7.0),
        cells: Random(count: 9, beads: 16, radius: 0.6), params: (p_tilde: 0.3),
        stages: [Passive(steps: 400), Active(steps: 1600)], analysis: (),
        output: (frames: (trigger: Periodic(period: 50)), checkpoint: Periodic(period: 100000)))";
    let scene = LoadedScene::from_text("grow.ron".into(), text, &[]).unwrap();
    let pressures = |sim: &mut Simulation| -> Vec<u64> {
        let mut q = sim.world.query::<&Mechanics>();
        q.iter(&sim.world).map(|m| m.pressure.to_bits()).collect()
    };
    let dir = tempfile::tempdir().unwrap();
    let (reference, run) = (dir.path().join("reference"), dir.path().join("run"));
    let mut sim = Simulation::new(&scene, Some(&reference), false).unwrap();
    sim.add_systems(StepSet::Constrain, inflate);
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Completed);
    let at_end = pressures(&mut sim);
    drop(sim);
    // The same run, stopped a third of the way (a checkpoint at the stop), then resumed.
    let mut sim = Simulation::new(&scene, Some(&run), false).unwrap();
    sim.add_systems(StepSet::Constrain, inflate);
    let stop = Arc::new(AtomicBool::new(false));
    sim.set_stop_flag(Arc::clone(&stop));
    sim.add_systems(
        StepSet::Observe,
        move |clock: bevy_ecs::prelude::Res<tissue_ecs::tissue::Clock>| {
            if clock.step == 700 {
                stop.store(true, Ordering::Relaxed);
            }
        },
    );
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Interrupted);
    let at_stop = pressures(&mut sim);
    drop(sim);
    let (mut sim, refused) = Simulation::resume(&run, false).unwrap();
    assert!(refused.is_empty(), "{refused:?}");
    let step = sim.world.resource::<tissue_ecs::tissue::Clock>().step;
    assert_eq!(step, 700);
    // The grown pressures come back from the checkpoint, not the scene's.
    assert_eq!(pressures(&mut sim), at_stop);
    assert_ne!(at_stop, at_end);
    sim.add_systems(StepSet::Constrain, inflate);
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Completed);
    assert_eq!(pressures(&mut sim), at_end);
    assert!(runner::rows(&run, "frames") == runner::rows(&reference, "frames"));
}

/// Every per-cell component moves a little each step (a user's system), in a tissue that grows
/// and divides, so that every field of `CellState` differs from cell to cell and from the scene.
fn perturb_every_cell(
    mut cells: bevy_ecs::prelude::Query<(
        &tissue_ecs::tissue::CellId,
        tissue_ecs::tissue::CellStateMut,
    )>,
) {
    for (id, mut c) in &mut cells {
        let k = 1.0 + 1e-6 * f64::from(id.0 + 1);
        c.polarity.theta += 1e-4 * f64::from(id.0 % 7);
        c.mechanics.pressure *= k;
        c.motility.d_r *= k;
        c.target.now *= 1.0 + 1e-7;
    }
}

/// The one definition of a cell's state (`CellState`): whatever a system does to any of its
/// fields is saved by a checkpoint, restored by a resume (through the same install as a tissue
/// edit), and carried through the divisions after it, field for field, to the bit.
#[test]
fn every_field_of_a_cells_state_is_saved_restored_and_carried_through_edits() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use tissue_ecs::scene::LoadedScene;
    use tissue_ecs::schedule::StepSet;
    use tissue_ecs::sim::{Simulation, Status};
    use tissue_ecs::tissue::{CellId, CellState, CellStateQuery};
    let text = "Scene(seed: 12, box: Periodic(side: 12.0),
        cells: Random(count: 6, beads: 20, radius: 0.5), params: (k_adh: 5.0),
        stages: [Passive(steps: 200), Active(steps: 2600)],
        growth: (rate: 0.6931, check_every: 20),
        output: (frames: (trigger: Periodic(period: 100)), checkpoint: Periodic(period: 100000)))";
    let scene = LoadedScene::from_text("state.ron".into(), text, &[]).unwrap();
    let states = |sim: &mut Simulation| -> Vec<(u32, CellState)> {
        let mut q = sim.world.query::<(&CellId, CellStateQuery)>();
        let mut v: Vec<(u32, CellState)> = q
            .iter(&sim.world)
            .map(|(id, s)| (id.0, s.state()))
            .collect();
        v.sort_by_key(|c| c.0);
        v
    };
    let dir = tempfile::tempdir().unwrap();
    let (reference, run) = (dir.path().join("reference"), dir.path().join("run"));
    let mut sim = Simulation::new(&scene, Some(&reference), false).unwrap();
    sim.add_systems(StepSet::Constrain, perturb_every_cell);
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Completed);
    let at_end = states(&mut sim);
    drop(sim);
    // Divisions happened after the stop below: births, targets and the other fields of daughters.
    assert!(at_end.len() > 12, "{} cells", at_end.len());
    assert!(at_end.iter().any(|c| c.1.birth.generation >= 2));
    let mut sim = Simulation::new(&scene, Some(&run), false).unwrap();
    sim.add_systems(StepSet::Constrain, perturb_every_cell);
    let stop = Arc::new(AtomicBool::new(false));
    sim.set_stop_flag(Arc::clone(&stop));
    sim.add_systems(
        StepSet::Observe,
        move |clock: bevy_ecs::prelude::Res<tissue_ecs::tissue::Clock>| {
            if clock.step == 1300 {
                stop.store(true, Ordering::Relaxed);
            }
        },
    );
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Interrupted);
    let at_stop = states(&mut sim);
    drop(sim);
    let (mut sim, refused) = Simulation::resume(&run, false).unwrap();
    assert!(refused.is_empty(), "{refused:?}");
    // Every field, of every cell, as it was: not as the scene or the spawn would make it.
    let restored = states(&mut sim);
    assert_eq!(restored, at_stop);
    let fresh = {
        let mut s = Simulation::new(&scene, None, false).unwrap();
        states(&mut s)
    };
    for (a, b) in at_stop.iter().zip(&fresh) {
        assert_ne!(a.1.mechanics, b.1.mechanics);
        assert_ne!(a.1.motility, b.1.motility);
        assert_ne!(a.1.target, b.1.target);
    }
    sim.add_systems(StepSet::Constrain, perturb_every_cell);
    assert_eq!(sim.run(&mut |_| {}).unwrap().status, Status::Completed);
    assert_eq!(states(&mut sim), at_end);
    drop(sim);
    // The run's CPU time counts both invocations, not only the last.
    let m = tissue_ecs::manifest::Manifest::read(&run).unwrap();
    let (total, last) = (m.cpu_seconds.unwrap(), m.wall_seconds.unwrap());
    assert!(total > last && last > 0.0, "{total} {last}");
}
