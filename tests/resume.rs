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
    let step = checkpoint::read(&newest).unwrap().header.step;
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
    let ckpt = checkpoint::Checkpoint {
        header: checkpoint::Header {
            step: 77,
            stage: 1,
            stage_start: 50,
            active: true,
            beads: 3,
            cells: 1,
            rng_seed: (0..32).collect(),
            rng_stream: 1,
            rng_word_pos: "123456789012345678901234567".into(),
            list_builds: 4,
            max_drift_squared_bits: 0.0123f64.to_bits(),
            last_max_step_bits: 0.004f64.to_bits(),
            tables: vec![("frames".into(), 2, 60)],
            scene_crc: 99,
            ring_start: vec![0, 3],
        },
        x: vec![1.0, -2.5, 1e300],
        y: vec![0.1, 0.2, f64::MIN_POSITIVE],
        ref_x: vec![1.0, -2.4, 3.0],
        ref_y: vec![0.0, 0.2, 0.3],
        theta: vec![17.25],
    };
    let bytes = ckpt.to_bytes();
    let p = Path::new("t.bin");
    assert_eq!(checkpoint::Checkpoint::from_bytes(p, &bytes).unwrap(), ckpt);
    for k in 0..bytes.len() {
        let mut b = bytes.clone();
        b[k] ^= 0x01;
        assert!(
            checkpoint::Checkpoint::from_bytes(p, &b).is_err(),
            "flip at byte {k} not detected"
        );
    }
    for cut in [0, 7, 24, bytes.len() / 2, bytes.len() - 1] {
        assert!(
            checkpoint::Checkpoint::from_bytes(p, &bytes[..cut]).is_err(),
            "cut at {cut}"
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
