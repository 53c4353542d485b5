//! What a cluster user relies on: shipped scenes by name, one writer per run directory (locks),
//! empty tables that still read as tables, and starting configurations written by polars and
//! pandas with their default compressions.

mod pyenv;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_tissue-ecs");

fn tissue(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn manifest(run: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("manifest.json")).unwrap()).unwrap()
}

/// A scene long enough (a few seconds) to be caught running.
const LONG: &str = "Scene(
    seed: 3,
    box: Periodic(side: 11.5),
    cells: Random(count: 16, beads: 20, radius: 0.6),
    stages: [Passive(steps: 500), Active(steps: 400000)],
    output: (
        frames: (trigger: Periodic(period: 20000)),
        observables: Periodic(period: 1000),
        checkpoint: Periodic(period: 2000),
    ),
)";

fn spawn(dir: &Path, args: &[&str]) -> Child {
    Command::new(BIN)
        .current_dir(dir)
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Starts [`LONG`] into `dir/run` on one thread and waits until it runs.
fn start_long_run(dir: &Path) -> (Child, PathBuf) {
    std::fs::write(dir.join("long.ron"), LONG).unwrap();
    let child = spawn(
        dir,
        &["scene", "long.ron", "--out", "run", "--threads", "1"],
    );
    let run = dir.join("run");
    wait_running(&run);
    (child, run)
}

/// Waits until `run` holds a lock file and a checkpoint after step 0.
fn wait_running(run: &Path) {
    let t = Instant::now();
    loop {
        let ckpts = std::fs::read_dir(run.join("checkpoints"))
            .map(|d| d.filter_map(Result::ok).count())
            .unwrap_or(0);
        if run.join("run.lock").exists() && ckpts >= 2 {
            return;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn shipped_scenes_run_by_name_from_any_directory_and_a_file_wins() {
    let dir = tempfile::tempdir().unwrap();
    let list = tissue(dir.path(), &["scenes"]);
    assert!(list.status.success());
    let listing = String::from_utf8_lossy(&list.stdout);
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    for e in std::fs::read_dir(&scenes).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        let stem = name.strip_suffix(".ron").unwrap();
        assert!(listing.contains(stem), "{stem} missing from:\n{listing}");
        let show = tissue(dir.path(), &["scenes", "show", &name]);
        assert_eq!(
            String::from_utf8_lossy(&show.stdout),
            std::fs::read_to_string(scenes.join(&name)).unwrap(),
            "scenes show {name}"
        );
    }
    // By name, with or without `.ron` or a directory, from a directory without the file.
    for arg in ["single_cell", "scenes/single_cell.ron"] {
        let o = tissue(
            dir.path(),
            &["scene", arg, "--set", "stages[0].steps=300", "--overwrite"],
        );
        let err = stderr(&o);
        assert!(o.status.success(), "{err}");
        assert!(
            err.contains("using the shipped scene `single_cell`"),
            "{err}"
        );
        assert_eq!(
            manifest(&dir.path().join("runs/single_cell"))["status"],
            "completed"
        );
    }
    // A file of that name wins, and nothing says "shipped".
    let own = "Scene(seed: 9, box: Periodic(side: 12.0), cells: Random(count: 1, beads: 30), stages: [Passive(steps: 50)])";
    std::fs::write(dir.path().join("single_cell.ron"), own).unwrap();
    let o = tissue(dir.path(), &["scene", "single_cell.ron", "--out", "mine"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("shipped"), "{}", stderr(&o));
    assert_eq!(manifest(&dir.path().join("mine"))["seed"], 9);
    // Neither a file nor a shipped scene: one clear message, the cause not repeated.
    let o = tissue(dir.path(), &["scene", "nothing.ron"]);
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(err.contains("no shipped scene of that name"), "{err}");
    assert!(err.contains("passive_jamming"), "{err}");
    assert_eq!(err.matches("nothing.ron").count(), 1, "{err}");
    // `check` takes names too, and a passive scene has no D0.
    let o = tissue(dir.path(), &["check", "passive_jamming"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("D0 = v0^2 / (2 D_r) = n/a (no noise)"),
        "{out}"
    );
    assert!(!out.contains("NaN"), "{out}");
}

#[test]
fn a_second_process_on_a_running_directory_is_refused_and_names_the_holder() {
    let dir = tempfile::tempdir().unwrap();
    let (mut first, run) = start_long_run(dir.path());
    let pid = first.id().to_string();
    for args in [
        &["scene", "long.ron", "--out", "run", "--overwrite"][..],
        &["resume", "run"][..],
    ] {
        let o = tissue(dir.path(), args);
        let err = stderr(&o);
        assert!(!o.status.success(), "{args:?}: {err}");
        assert!(
            err.contains("another process is writing this run") && err.contains(&pid),
            "{args:?}: {err}"
        );
    }
    // The refused processes changed nothing: the first run goes on and ends cleanly.
    assert_eq!(manifest(&run)["status"], "running");
    Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    let status = first.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert!(
        !run.join("run.lock").exists(),
        "an interrupted run releases its lock"
    );
    let o = tissue(dir.path(), &["resume", "run", "--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("took over"), "{}", stderr(&o));
    assert_eq!(manifest(&run)["status"], "completed");
}

#[test]
fn a_lock_left_by_sigkill_is_taken_over_by_resume_with_a_note() {
    let dir = tempfile::tempdir().unwrap();
    let (mut first, run) = start_long_run(dir.path());
    let pid = first.id();
    first.kill().unwrap(); // SIGKILL: no chance to remove the lock
    first.wait().unwrap();
    assert!(run.join("run.lock").exists());
    let o = tissue(dir.path(), &["resume", "run"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!("took over the lock of pid {pid}")) && err.contains("no longer runs"),
        "{err}"
    );
    assert_eq!(manifest(&run)["status"], "completed");
    assert!(!run.join("run.lock").exists());
}

#[test]
fn a_lock_from_another_host_is_only_broken_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let short = LONG.replace("400000", "3000");
    std::fs::write(dir.path().join("short.ron"), short).unwrap();
    let o = tissue(dir.path(), &["scene", "short.ron", "--out", "run"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let run = dir.path().join("run");
    // As a node that died while running this directory would leave it.
    let lock = serde_json::json!({
        "host": "node-that-died", "pid": 4242, "started": "2026-01-01T00:00:00Z"
    });
    std::fs::write(run.join("run.lock"), lock.to_string()).unwrap();
    let o = tissue(
        dir.path(),
        &["scene", "short.ron", "--out", "run", "--overwrite"],
    );
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(
        err.contains("node-that-died") && err.contains("--break-lock"),
        "{err}"
    );
    assert_eq!(manifest(&run)["status"], "completed", "nothing was touched");
    let o = tissue(
        dir.path(),
        &[
            "scene",
            "short.ron",
            "--out",
            "run",
            "--overwrite",
            "--break-lock",
        ],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("broke the lock of pid 4242 on host node-that-died"),
        "{err}"
    );
}

#[test]
fn the_same_sweep_point_started_twice_runs_once() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = LONG.replace(
        "    output: (",
        "    sweep: (grid: [(\"params.k_adh\", [0.01, 1.0])]),\n    output: (",
    );
    std::fs::write(dir.path().join("sweep.ron"), sweep).unwrap();
    let args = [
        "scene",
        "sweep.ron",
        "--out",
        "out",
        "--point",
        "1",
        "--threads",
        "1",
    ];
    let mut first = spawn(dir.path(), &args);
    let run = dir.path().join("out/k_adh=1/repeat=0");
    wait_running(&run);
    let o = tissue(dir.path(), &args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("LOCKED") && err.contains(&first.id().to_string()),
        "{err}"
    );
    first.kill().unwrap();
    first.wait().unwrap();
}

/// Every table a run and `analyze` announce has a part, read by polars and pandas, with zero rows
/// where nothing happened (no T1 events in a short passive-only run).
#[test]
fn empty_tables_read_as_tables_with_zero_rows() {
    let dir = tempfile::tempdir().unwrap();
    let scene = "Scene(
        seed: 4,
        box: Periodic(side: 11.5),
        cells: Random(count: 16, beads: 20, radius: 0.6),
        stages: [Passive(steps: 300), Active(steps: 1200)],
        analysis: (from: 300),
        output: (frames: (trigger: Periodic(period: 100)), observables: Periodic(period: 100)),
    )";
    std::fs::write(dir.path().join("s.ron"), scene).unwrap();
    let o = tissue(dir.path(), &["scene", "s.ron", "--out", "run"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let run = dir.path().join("run");
    let o = tissue(dir.path(), &["analyze", "run", "--out", "run/analyzed"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_empty_tables.py");
    let r = Command::new(pyenv::python())
        .arg(script)
        .arg(&run)
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(
        String::from_utf8_lossy(&r.stdout).contains("t1_events: 0 rows"),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
}

/// A configuration written by polars and pandas with each of their compressions (zstd, snappy,
/// gzip, lz4, none) and their integer widths starts a run whose first frame is that configuration.
#[test]
fn configurations_written_by_polars_and_pandas_start_runs() {
    let dir = tempfile::tempdir().unwrap();
    let src = "Scene(seed: 6, box: Periodic(side: 11.5),
        cells: Random(count: 16, beads: 20, radius: 0.6), stages: [Passive(steps: 400)],
        output: (frames: (trigger: Periodic(period: 400))))";
    std::fs::write(dir.path().join("src.ron"), src).unwrap();
    let o = tissue(dir.path(), &["scene", "src.ron", "--out", "src"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/write_configs.py");
    let r = Command::new(pyenv::python())
        .arg(script)
        .arg(dir.path().join("src"))
        .arg(dir.path().join("configs"))
        .output()
        .unwrap();
    let listing = String::from_utf8_lossy(&r.stdout).into_owned();
    assert!(
        r.status.success(),
        "{listing}\n{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let files: Vec<PathBuf> = listing
        .lines()
        .map(|l| dir.path().join("configs").join(l.trim()))
        .collect();
    assert!(files.len() >= 9, "{listing}");
    let first_frame = |run: &Path| {
        let b = tissue_ecs::output::read_table(&run.join("frames")).unwrap();
        tissue_ecs::output::column::<arrow_array::Float64Array>(&b[0], "x")
            .unwrap()
            .values()
            .to_vec()
    };
    let expected = {
        let b = tissue_ecs::output::read_table(&dir.path().join("src/frames")).unwrap();
        let last = b.last().unwrap();
        let x = tissue_ecs::output::column::<arrow_array::Float64Array>(last, "x").unwrap();
        x.values()[x.len() - 320..].to_vec()
    };
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let scene = format!(
            "Scene(seed: 1, box: Periodic(side: 11.5), cells: FromRun(run: {:?}),
             stages: [Passive(steps: 10)], output: (frames: (trigger: Periodic(period: 10))))",
            f.display().to_string()
        );
        std::fs::write(dir.path().join("from.ron"), scene).unwrap();
        let out = format!("from-{name}");
        let o = tissue(dir.path(), &["scene", "from.ron", "--out", &out]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert_eq!(
            first_frame(&dir.path().join(&out))[..320],
            expected[..],
            "{name}: the first frame is not the configuration"
        );
    }
}
