//! Sweeps: a grid times repeats runs into hive-style directories with a summary table, re-runs
//! skip completed runs, `--list-points` and `--point` serve job arrays, and polars reads the
//! whole sweep with hive partitioning.

mod pyenv;
mod runner;

use std::path::Path;
use std::process::{Command, Output};

use runner::BIN;

/// Two pressures x two repeats of a small rigid-box passive tissue.
const SWEEP: &str =
    "Scene(seed: 5, box: Rigid(side: 10.0), cells: Random(count: 16, beads: 16, radius: 0.7),
    params: (k_adh: 0.0, f_mot: 0.0, d_r: 0.0), stages: [Passive(steps: 1500)],
    output: (frames: (trigger: Periodic(period: 500))),
    analysis: (from: 1000, probes: [shape, packing, contacts]),
    sweep: (grid: [(\"params.p_tilde\", [0.1, 0.4])], repeats: 2))";

fn scene(dir: &Path, out: &Path, args: &[&str]) -> Output {
    let file = dir.join("sweep.ron");
    std::fs::write(&file, SWEEP).unwrap();
    runner::scene_output(&file, out, args)
}

#[test]
fn a_sweep_runs_every_point_and_repeat_into_hive_directories() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let o = scene(dir.path(), &out, &["--threads", "2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("4 run(s) to do"), "{err}");
    for p in ["p_tilde=0.1", "p_tilde=0.4"] {
        for r in ["repeat=0", "repeat=1"] {
            let m = std::fs::read_to_string(out.join(p).join(r).join("manifest.json")).unwrap();
            assert!(m.contains("\"completed\""), "{p}/{r}");
        }
    }
    // Every run has its own seed (independent seeds, the default), the one the plan states.
    let seed = |p: &str, r: &str| {
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(p).join(r).join("manifest.json")).unwrap(),
        )
        .unwrap();
        m["scene"]["seed"].as_u64().unwrap()
    };
    assert_ne!(
        seed("p_tilde=0.1", "repeat=0"),
        seed("p_tilde=0.1", "repeat=1")
    );
    assert_ne!(
        seed("p_tilde=0.1", "repeat=1"),
        seed("p_tilde=0.4", "repeat=1")
    );
    assert_eq!(
        seed("p_tilde=0.4", "repeat=1"),
        tissue_ecs::sweep_plan::point_seed(5, &[0.4], 1)
    );
    let r = Command::new(pyenv::python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_sweep.py"))
        .arg(&out)
        .args(["4", "0.1", "0.4"])
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "{}{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    // Again: nothing to do, and it says so.
    let o = scene(dir.path(), &out, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("skipping 4 run(s) already completed"), "{err}");
    assert!(err.contains("0 run(s) to do"), "{err}");
    // The jamming plot script works on it.
    let png = dir.path().join("jamming.png");
    let r = Command::new(pyenv::python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/plot_jamming.py"))
        .arg(&out)
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    assert!(out.join("jamming.csv").exists());
}

#[test]
fn list_points_and_point_serve_a_job_array() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let o = scene(dir.path(), &out, &["--list-points"]);
    assert!(o.status.success());
    let list = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = list.lines().collect();
    assert_eq!(lines.len(), 4, "{list}");
    assert!(lines[3].starts_with("3\t") && lines[3].contains("p_tilde=0.4 repeat=1"));
    assert!(lines.iter().all(|l| l.ends_with("missing")));
    let o = scene(dir.path(), &out, &["--point", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("p_tilde=0.4/repeat=0/manifest.json").exists());
    assert!(!out.join("p_tilde=0.1/repeat=0").exists());
    assert!(
        !out.join("summary").exists(),
        "a single point writes no summary"
    );
    let o = scene(dir.path(), &out, &["--list-points"]);
    let list = String::from_utf8_lossy(&o.stdout);
    assert!(
        list.lines().nth(2).unwrap().ends_with("completed"),
        "{list}"
    );
    let o = scene(dir.path(), &out, &["--point", "4"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("the sweep has 4 runs"));
}

#[test]
fn a_sweep_over_a_missing_field_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let file = dir.path().join("bad.ron");
    std::fs::write(&file, SWEEP.replace("params.p_tilde", "params.no_such")).unwrap();
    let o = runner::scene_output(&file, &out, &[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no_such") && err.contains("sweep run 0"),
        "{err}"
    );
    assert!(!out.exists());
}

/// A point whose parameters make the explicit step unstable is refused as the same scene alone
/// is, before any run of the sweep starts.
#[test]
fn a_sweep_with_an_unstable_point_is_refused_as_a_single_run_is() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let file = dir.path().join("unstable.ron");
    // dt 0.005: 4 K_s dt / c = 4.8, past the ring's limit of 2.
    let text = SWEEP.replace(
        "grid: [(\"params.p_tilde\", [0.1, 0.4])]",
        "grid: [(\"params.dt\", [0.001, 0.005])]",
    );
    assert!(text.contains("params.dt"));
    std::fs::write(&file, &text).unwrap();
    let o = runner::scene_output(&file, &out, &[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("sweep run 2") && err.contains("dt=0.005") && err.contains("c/K_s over dt"),
        "{err}"
    );
    assert!(!out.exists(), "no run started");
    // The same scene alone, at the unstable point, gives the same refusal.
    let o = runner::scene_output(
        &file,
        &out,
        &["--set", "sweep=None", "--set", "params.dt=0.005"],
    );
    let alone = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && alone.contains("c/K_s over dt"),
        "{alone}"
    );
}

/// The one entry point every front-end opens a run through (`sim::launch`: the command line,
/// the sweep runner, Python) refuses the unstable scene and zero threads and opens a stable one;
/// `Simulation::open`, the mechanism beneath, applies no policy.
#[test]
fn the_launch_policy_refuses_an_unstable_scene_wherever_a_run_is_opened() {
    use tissue_ecs::scene::LoadedScene;
    use tissue_ecs::sim::{Existing, LaunchError, OpenOptions, Simulation, launch};
    let sets = |dt: &str| vec!["sweep=None".to_string(), format!("params.dt={dt}")];
    let scene = LoadedScene::from_text("unstable.ron".into(), SWEEP, &sets("0.005")).unwrap();
    let options = OpenOptions {
        existing: Existing::Refuse,
        break_lock: false,
    };
    match launch(&scene, None, &options, Some(1)) {
        Err(LaunchError::Scene(e)) => assert!(e.to_string().contains("c/K_s over dt"), "{e}"),
        Err(e) => panic!("refused for another reason: {e}"),
        Ok(_) => panic!("an unstable scene was launched"),
    }
    assert!(matches!(
        launch(&scene, None, &options, Some(0)),
        Err(LaunchError::Scene(_))
    ));
    let stable = LoadedScene::from_text("stable.ron".into(), SWEEP, &sets("0.001")).unwrap();
    assert!(matches!(
        launch(&stable, None, &options, Some(0)),
        Err(LaunchError::NoThreads)
    ));
    assert!(launch(&stable, None, &options, Some(1)).is_ok());
    assert!(
        Simulation::open(&scene, None, &options).is_ok(),
        "the mechanism has no policy"
    );
}

/// A sweep killed mid-run (SIGKILL) continues that run from its checkpoint on the next
/// invocation, and its tables equal those of a sweep that was never stopped.
#[test]
fn a_killed_sweep_resumes_its_unfinished_run_from_the_checkpoint() {
    let text = SWEEP
        .replace("[0.1, 0.4]", "[0.3]")
        .replace("repeats: 2", "repeats: 1")
        .replace("Passive(steps: 1500)", "Passive(steps: 1500), Active(steps: 30000)")
        .replace(
            "output: (frames: (trigger: Periodic(period: 500)))",
            "output: (frames: (trigger: Periodic(period: 500)), checkpoint: Periodic(period: 2000))",
        )
        .replace("from: 1000", "from: 20000");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("sweep.ron");
    std::fs::write(&file, &text).unwrap();
    let run = |out: &Path| {
        let mut c = Command::new(BIN);
        c.arg("scene")
            .arg(&file)
            .arg("--out")
            .arg(out)
            .arg("--threads")
            .arg("1");
        c
    };
    let clean = dir.path().join("clean");
    assert!(run(&clean).output().unwrap().status.success());
    let killed = dir.path().join("killed");
    let mut child = run(&killed)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let ckpts = killed.join("p_tilde=0.3/repeat=0/checkpoints");
    let t0 = std::time::Instant::now();
    while std::fs::read_dir(&ckpts).map_or(0, |d| d.count()) < 3 {
        assert!(t0.elapsed().as_secs() < 120, "no checkpoints appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let o = run(&killed).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    if !err.contains("resumed from step") {
        // The kill came after the run completed (a very fast machine): nothing to resume.
        assert!(err.contains("skipping 1 run(s)"), "{err}");
    }
    for table in ["frames", "cells", "observables"] {
        let run = |root: &Path| root.join("p_tilde=0.3/repeat=0");
        let (a, b) = (
            runner::rows(&run(&clean), table),
            runner::rows(&run(&killed), table),
        );
        assert!(!a.is_empty());
        assert_eq!(a, b, "{table} differs after the resume");
    }
}
