//! The command line end to end: `scene`, `check`, crash-safe output, loading a previous run,
//! and the Parquet output read by polars and pandas.

mod pyenv;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_tissue-ecs");

fn write_scene(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const SMALL: &str = "Scene(
    seed: 5,
    box: Periodic(side: 11.5),
    cells: Random(count: 16, beads: 20, radius: 0.6),
    stages: [Passive(steps: 600), Active(steps: 600)],
    output: (
        frames: (trigger: Periodic(period: 200)),
        observables: Periodic(period: 100),
        flush: Periodic(period: 400),
    ),
)";

/// Runs `tissue-ecs scene SCENE --out OUT EXTRA...` and returns its output.
fn run_scene(scene: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(BIN)
        .arg("scene")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn manifest(run: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("manifest.json")).unwrap()).unwrap()
}

#[test]
fn scene_runs_and_reports_throughput_and_output() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "small.ron", SMALL);
    let out = dir.path().join("run");
    let o = run_scene(
        &scene,
        &out,
        &["--threads", "2", "--set", "params.k_adh=30"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("completed: 1200 steps") && err.contains("bead-steps/s"),
        "{err}"
    );
    assert!(err.contains(&format!("output: {}", out.display())), "{err}");
    assert!(
        err.contains("Forces") && err.contains("share"),
        "timing table: {err}"
    );
    let m = manifest(&out);
    assert_eq!(m["status"], "completed");
    assert_eq!(m["params"]["k_adh"], 30.0);
    assert_eq!(m["seed"], 5);
    assert_eq!(m["steps_done"], 1200);
    assert_eq!(m["stages"][1]["first_step"], 601);
    assert!(m["scene_text"].as_str().unwrap().contains("k_adh: 30"));
    // A second run into the same directory is refused, nothing is lost...
    let again = run_scene(&scene, &out, &[]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--overwrite"));
    assert_eq!(manifest(&out)["params"]["k_adh"], 30.0);
    // ... unless asked for.
    let over = run_scene(&scene, &out, &["--overwrite"]);
    assert!(over.status.success());
    assert_eq!(manifest(&out)["params"]["k_adh"], 0.001);
}

#[test]
fn check_prints_derived_quantities_and_flags_the_paper_edge() {
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let o = Command::new(BIN)
        .args(["check"])
        .arg(scenes.join("fluid_solid.ron"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}");
    for needle in [
        "P~",
        "K_adh~",
        "v0~",
        "D_r~",
        "0.265568",
        "c/K_s over dt",
        "c/K_rep over dt",
        "c/P over dt",
        "v0 dt over l0",
        "v0 dt over rc_rep",
    ] {
        assert!(out.contains(needle), "missing {needle}: {out}");
    }
    assert!(
        out.lines().any(|l| l.contains("c/K_rep over dt")
            && l.contains("WARNING")
            && l.contains("rattle")),
        "{out}"
    );
    let o = Command::new(BIN)
        .args(["check"])
        .arg(scenes.join("fluid_solid.ron"))
        .args(["--set", "params.dt=0.01"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("ERROR"));
    let bad = Command::new(BIN)
        .args(["check", "no/such/scene.ron"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no/such/scene.ron"));
}

fn parts(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| r.filter_map(Result::ok).map(|e| e.path()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn a_killed_run_leaves_every_completed_part_readable() {
    let dir = tempfile::tempdir().unwrap();
    let long = SMALL
        .replace("Active(steps: 600)", "Active(steps: 100000000)")
        .replace(
            "flush: Periodic(period: 400)",
            "flush: Periodic(period: 300)",
        )
        .replace("Periodic(period: 200)", "Periodic(period: 100)");
    let scene = write_scene(dir.path(), "long.ron", &long);
    let out = dir.path().join("run");
    for round in 0..3 {
        let _ = std::fs::remove_dir_all(&out);
        let mut child = Command::new(BIN)
            .args([
                "scene",
                scene.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let want = 3 + 2 * round;
        let start = Instant::now();
        while parts(&out.join("frames"))
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == "parquet"))
            .count()
            < want
        {
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "no parts written"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(7 * round as u64));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        assert_eq!(manifest(&out)["status"], "running");
        for table in ["frames", "cells", "observables"] {
            let batches = tissue_ecs::output::read_table(&out.join(table))
                .unwrap_or_else(|e| panic!("round {round}: {table}: {e}"));
            assert!(batches.iter().map(|b| b.num_rows()).sum::<usize>() > 0);
        }
        // Only complete parts carry the public name; leftovers are hidden temporaries.
        for p in parts(&out.join("frames")) {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                name.starts_with("part-") && name.ends_with(".parquet") || name.starts_with('.'),
                "{name}"
            );
        }
    }
}

#[test]
fn a_new_scene_starts_from_the_final_frame_of_a_previous_run() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "first.ron", SMALL);
    let first = dir.path().join("first");
    let o = run_scene(&scene, &first, &[]);
    assert!(o.status.success());
    let next = SMALL
        .replace(
            "cells: Random(count: 16, beads: 20, radius: 0.6)",
            "cells: FromRun(run: \"first\")",
        )
        .replace(
            "stages: [Passive(steps: 600), Active(steps: 600)]",
            "stages: [Active(steps: 10)]",
        );
    let scene = write_scene(dir.path(), "second.ron", &next);
    let loaded = tissue_ecs::scene::LoadedScene::from_file(&scene, &[]).unwrap();
    let sim = tissue_ecs::sim::Simulation::new(&loaded, None, false).unwrap();
    let beads = sim.world.resource::<tissue_ecs::tissue::Beads>();
    assert_eq!(beads.cells(), 16);
    assert_eq!(beads.len(), 320);
    // The last frame of the first run (step 1200) is exactly the loaded state.
    let frames = tissue_ecs::output::read_table(&first.join("frames")).unwrap();
    let mut last = Vec::new();
    for b in &frames {
        use arrow_array::{Float64Array, Int64Array};
        let step = tissue_ecs::output::column::<Int64Array>(b, "step").unwrap();
        let x = tissue_ecs::output::column::<Float64Array>(b, "x").unwrap();
        for r in 0..b.num_rows() {
            if step.value(r) == 1200 {
                last.push(x.value(r));
            }
        }
        assert!(!step.is_empty());
    }
    assert_eq!(last, beads.x);
    let missing = next.replace(
        "FromRun(run: \"first\")",
        "FromRun(run: \"first\", step: 7)",
    );
    let scene = write_scene(dir.path(), "third.ron", &missing);
    let loaded = tissue_ecs::scene::LoadedScene::from_file(&scene, &[]).unwrap();
    let err = tissue_ecs::sim::Simulation::new(&loaded, None, false)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("no frame at step 7"), "{err}");
}

#[test]
fn output_reads_in_polars_and_pandas_with_the_documented_schema() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "small.ron", SMALL);
    let out = dir.path().join("run");
    let o = run_scene(&scene, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Frames at 0, 200, ..., 1200; observables every 100 from 0.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_output.py");
    let r = Command::new(pyenv::python())
        .arg(script)
        .arg(&out)
        .args(["7", "16", "320", "13"])
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
}

#[test]
fn a_blow_up_stops_the_run_with_step_cell_and_bead_and_keeps_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "small.ron", SMALL);
    // dt ten times the paper's: the ring's stiffest mode is unstable (check says ERROR; the
    // library runs it anyway, and the detector must stop it).
    let loaded =
        tissue_ecs::scene::LoadedScene::from_file(&scene, &["params.dt=0.01".into()]).unwrap();
    let out = dir.path().join("run");
    let mut sim = tissue_ecs::sim::Simulation::new(&loaded, Some(&out), false).unwrap();
    let report = sim.run(&mut |_| {}).unwrap();
    assert_eq!(report.status, tissue_ecs::sim::Status::Failed);
    let msg = report.fault.unwrap().to_string();
    assert!(
        msg.starts_with("step ") && msg.contains("bead ") && msg.contains("cell "),
        "{msg}"
    );
    assert!(report.steps < 1200);
    let m = manifest(&out);
    assert_eq!(m["status"], "failed");
    assert_eq!(m["message"], msg.as_str());
    let obs = tissue_ecs::output::read_table(&out.join("observables")).unwrap();
    assert!(
        obs.iter().map(|b| b.num_rows()).sum::<usize>() >= 1,
        "rows before the fault are kept"
    );
    // The command line refuses to start such a scene at all.
    let o = run_scene(
        &scene,
        &dir.path().join("cli"),
        &["--set", "params.dt=0.01"],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("c/K_s over dt"));
}

/// The number that follows `after` in `out` (up to a space, a comma, a semicolon or a percent
/// sign).
fn number_after(out: &str, after: &str) -> f64 {
    let at = out
        .find(after)
        .unwrap_or_else(|| panic!("{after} in {out}"));
    out[at + after.len()..]
        .split(|c: char| c.is_whitespace() || [',', ';', '%'].contains(&c))
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|e| panic!("number after {after} in {out}: {e}"))
}

/// `tissue-ecs bench` (the README's throughput command): a small tissue, its summary line with
/// the bead count, rates that agree with each other, and no run directory left behind.
#[test]
fn bench_prints_a_consistent_throughput_line() {
    let child = Command::new(BIN)
        .args(["bench", "--cells", "16", "--beads", "20", "--relax", "200"])
        .args(["--steps", "600", "--segments", "3", "--threads", "2"])
        .args(["--published", "2.5e5"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let scratch = std::env::temp_dir().join(format!("tissue-ecs-bench-{}", child.id()));
    let o = child.wait_with_output().unwrap();
    assert!(!scratch.exists(), "bench left {}", scratch.display());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.starts_with("cells 16 beads 320 threads 2: "), "{out}");
    let number = |after: &str| number_after(&out, after);
    let steps_per_s = number("threads 2: ");
    let bead_rate = number("steps/s, ");
    assert!(
        ((bead_rate / steps_per_s) - 320.0).abs() < 0.01 * 320.0,
        "{out}"
    );
    // The multiple of the published code's rate given (printed to one decimal).
    let multiple: f64 = out
        .split_once("bead-steps/s (")
        .and_then(|(_, rest)| rest.split_once("x the published"))
        .and_then(|(m, _)| m.parse().ok())
        .unwrap_or_else(|| panic!("no multiple of the published rate in {out}"));
    assert!(
        (multiple - bead_rate / 2.5e5).abs() <= 0.051 + 1e-3 * multiple,
        "{out}"
    );
    assert!(out.contains("x the published code's 2.5e5)"), "{out}");
    let (median, best) = (number("median "), number("best "));
    assert!(median > 0.0 && median <= best, "{out}");
    assert!(out.contains("segments of 200 steps"), "{out}");
    // The peak per bead, and per bead above what the process held before the tissue: less, and
    // at most the peak less that start.
    if out.contains("B per bead above the ") {
        let (peak, above) = (number("MiB ("), number("B per bead; "));
        let (peak_mib, start_mib) = (number("peak memory "), number("above the "));
        assert!(above > 0.0 && above < peak, "{out}");
        let expected = (peak_mib - start_mib) * 1024.0 * 1024.0 / 320.0;
        // Both MiB figures are rounded to 0.1.
        assert!(
            (above - expected).abs() <= 0.1 * 1024.0 * 1024.0 / 320.0 + 1.0,
            "{out}"
        );
    } else {
        assert!(out.contains("B per bead)"), "{out}");
    }
    // 600 active steps rebuild the list at least once and at most every step.
    let builds = number_after(&out, "bead-steps/s; ");
    assert!((1.0..=600.0).contains(&builds), "{out}");
    assert!(out.contains(" list builds ("), "{out}");
    // The hypervisor's share of the CPU time during the timed steps, where Linux tells it (and
    // the timed steps spanned a clock tick: these take a few milliseconds).
    if out
        .trim_end()
        .ends_with("host steal unmeasured (no clock tick)")
    {
        assert!(std::path::Path::new("/proc/stat").exists(), "{out}");
    } else if std::path::Path::new("/proc/stat").exists() {
        let steal = number("host steal ");
        assert!((0.0..=100.0).contains(&steal), "{out}");
        assert!(out.trim_end().ends_with("% of CPU time"), "{out}");
    } else {
        assert!(out.trim_end().ends_with("host steal unknown"), "{out}");
    }
}

/// `bench --published` takes a rate above zero, and says so otherwise.
#[test]
fn bench_refuses_a_published_rate_that_is_not_one() {
    for bad in ["0", "-3", "inf", "NaN"] {
        let o = Command::new(BIN)
            .args(["bench", "--cells", "4", "--steps", "1", "--relax", "0"])
            .arg(format!("--published={bad}"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "--published {bad} ran: {err}");
        assert!(
            err.contains(&format!(
                "--published {bad}: a rate in bead-steps/s, above zero"
            )),
            "{bad}: {err}"
        );
    }
}

/// `bench --phases`: every step section, and for each worker the phases of the fused pass, one
/// pass per timed step; a worker's phases lie inside its pass, which lies inside the `Forces`
/// section, so they cannot add up to more than that section's time.
#[test]
fn bench_prints_the_phases_of_the_step() {
    let o = Command::new(BIN)
        .args(["bench", "--cells", "16", "--beads", "20", "--relax", "200"])
        .args([
            "--steps",
            "400",
            "--segments",
            "2",
            "--threads",
            "2",
            "--phases",
        ])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sections = out
        .lines()
        .find(|l| l.starts_with("step sections, us per step: "))
        .unwrap_or_else(|| panic!("no sections in {out}"));
    for set in [
        "Bin",
        "Forces",
        "Integrate",
        "Constrain",
        "Observe",
        "Write",
    ] {
        assert!(
            number_after(sections, &format!("{set} ")) >= 0.0,
            "{sections}"
        );
    }
    let forces_section = number_after(sections, "Forces ");
    // A worker may take no group at all in a pass (the other took both first), even in every
    // pass on a loaded machine: only the workers' sum must show work.
    let (mut all_forces, mut all_moving) = (0.0, 0.0);
    for w in 0..2 {
        let head = format!("fused pass, worker {w}, us per pass (400 passes): ");
        let line = out
            .lines()
            .find(|l| l.starts_with(&head))
            .unwrap_or_else(|| panic!("no worker {w} in {out}"));
        let number = |after: &str| number_after(line, after);
        let (forces, waiting, moving) = (number("forces "), number("waiting "), number("moving "));
        assert!(forces >= 0.0 && waiting >= 0.0 && moving >= 0.0, "{line}");
        assert!(
            forces + waiting + moving <= 1.01 * forces_section + 0.5,
            "{line} against {sections}"
        );
        (all_forces, all_moving) = (all_forces + forces, all_moving + moving);
    }
    assert!(all_forces > 0.0 && all_moving > 0.0, "{out}");
    assert!(out.contains("cells 16 beads 320 threads 2: "), "{out}");
}

/// `bench --against`: two tissue sizes alternated in one process, both rates and a ratio
/// consistent with them; a reference of no cells is refused.
#[test]
fn bench_compares_two_tissue_sizes() {
    let o = Command::new(BIN)
        .args(["bench", "--cells", "32", "--beads", "20", "--relax", "100"])
        .args(["--steps", "400", "--threads", "2", "--against", "16"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.starts_with("2 blocks alternated, threads 2: "), "{out}");
    let large = number_after(&out, "cells 32 (640 beads) ");
    let small = number_after(&out, "cells 16 (320 beads) ");
    let ratio = number_after(&out, "ratio ");
    assert!(large > 0.0 && small > 0.0, "{out}");
    assert!(
        (ratio - large / small).abs() < 0.002 * ratio + 0.001,
        "{out}"
    );
    assert!(out.contains("; host steal "), "{out}");
    let o = Command::new(BIN)
        .args(["bench", "--cells", "16", "--against", "0", "--steps", "10"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--against"));
}

/// `bench --against-threads`: one tissue on two pools alternated in one process, both rates, a
/// ratio consistent with them, and the same bits from both; zero threads are refused.
#[test]
fn bench_compares_two_thread_counts() {
    let o = Command::new(BIN)
        .args(["bench", "--cells", "32", "--beads", "20", "--relax", "100"])
        .args(["--steps", "400", "--threads", "2", "--against-threads", "1"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.starts_with("2 blocks alternated, cells 32 (640 beads): "),
        "{out}"
    );
    let two = number_after(&out, "2 threads ");
    let one = number_after(&out, "1 threads ");
    let ratio = number_after(&out, "ratio ");
    assert!(two > 0.0 && one > 0.0, "{out}");
    assert!((ratio - two / one).abs() < 0.002 * ratio + 0.001, "{out}");
    assert!(out.contains("; same bits: yes; host steal "), "{out}");
    let o = Command::new(BIN)
        .args([
            "bench",
            "--cells",
            "16",
            "--against-threads",
            "0",
            "--steps",
            "10",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--against-threads"));
}

/// `bench --compare-unfused`: both rates and a ratio consistent with them.
#[test]
fn bench_compares_the_fused_and_separate_passes() {
    let run = |flag: &str| {
        Command::new(BIN)
            .args(["bench", "--cells", "16", "--beads", "20", "--relax", "200"])
            .args(["--steps", "800", "--threads", "2", flag])
            .output()
            .unwrap()
    };
    for (flag, a, b) in [
        ("--compare-unfused", "fused", "separate"),
        ("--compare-scalar", "vector", "scalar"),
    ] {
        let o = run(flag);
        let out = String::from_utf8_lossy(&o.stdout);
        let err = String::from_utf8_lossy(&o.stderr);
        if flag == "--compare-scalar" && !tissue_ecs::simd::active() {
            assert!(!o.status.success() && err.contains("no AVX-512"), "{err}");
            continue;
        }
        assert!(o.status.success(), "{err}");
        assert!(
            out.starts_with(&format!("2 x 200 steps each: {a} ")),
            "{out}"
        );
        let number = |after: &str| number_after(&out, after);
        let (first, second) = (number(&format!("{a} ")), number(&format!("{b} ")));
        let ratio = number(&format!("{a}/{b} "));
        assert!(first > 0.0 && second > 0.0, "{out}");
        assert!(
            (ratio - first / second).abs() < 0.002 * ratio + 0.001,
            "{out}"
        );
    }
}
