//! `tissue-ecs export RUN --vtk DIR`, read back by VTK's own XML reader (`vtkXMLPolyDataReader`,
//! from the `vtk` Python package) and checked against the run's tables
//! (`tests/python/check_vtk.py`): a growing tissue (cells appear and vanish between frames), its
//! periodic images, a rigid box, and the bad inputs, each one clear line with nothing left behind.

mod pyenv;
mod runner;
mod skip;

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use runner::BIN;

/// Six cells of 20 beads doubling every 1000 steps (about 40 cells after 2800 steps), a frame
/// every 100 steps: cells divide between frames.
const GROWING: &str = "Scene(seed: 11, box: BOX,
    cells: Random(count: 6, beads: 20, radius: 0.5), params: (k_adh: 5.0),
    stages: [Passive(steps: 200), Active(steps: STEPS)],
    growth: (rate: 0.6931, check_every: 20),
    output: (frames: (trigger: Periodic(period: 100)), observables: Periodic(period: 50),
             checkpoint: Periodic(period: 100000)))";

fn tissue(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Runs `scene` into `run` and analyses it from step 0 (`analysis/cell_structure` for every
/// frame, which the check compares the coordination and tension with).
fn run_scene(dir: &Path, name: &str, scene: &str) -> std::path::PathBuf {
    let file = dir.join(format!("{name}.ron"));
    std::fs::write(&file, scene).unwrap();
    let run = dir.join(name);
    let o = tissue(&[
        "scene",
        file.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--threads",
        "1",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = tissue(&["analyze", run.to_str().unwrap(), "--from", "0"]);
    assert!(o.status.success(), "{}", text(&o));
    run
}

/// Python with polars and VTK's own reader.
fn vtk_python() -> Option<std::path::PathBuf> {
    let py = pyenv::python();
    let has = |py: &Path| {
        Command::new(py)
            .args(["-c", "import vtkmodules.vtkIOXML"])
            .status()
            .is_ok_and(|s| s.success())
    };
    if !has(&py) {
        let _ = Command::new(&py)
            .args(["-m", "pip", "install", "-q", "vtk"])
            .status();
    }
    if has(&py) {
        Some(py)
    } else {
        skip::skip(
            "export read-back",
            "VTK's Python package is missing and `pip install vtk` failed",
        );
        None
    }
}

fn check(py: &Path, run: &Path, out: &Path, extra: &[&str]) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_vtk.py");
    let o = Command::new(py)
        .arg(script)
        .arg(run)
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "check_vtk.py {extra:?}: {}", text(&o));
    assert!(text(&o).contains("ok "), "{}", text(&o));
}

fn export(run: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "export",
        run.to_str().unwrap(),
        "--vtk",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    tissue(&args)
}

#[test]
fn a_growing_tissue_exports_and_reads_back_as_its_tables() {
    let Some(py) = vtk_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let scene = GROWING
        .replace("BOX", "Periodic(side: 12.0)")
        .replace("STEPS", "2600");
    let run = run_scene(dir.path(), "grow", &scene);
    let lineage = tissue_ecs::output::read_table(&run.join("lineage")).unwrap();
    let born: usize = lineage.iter().map(arrow_array::RecordBatch::num_rows).sum();
    assert!(born > 20, "the tissue grew ({born} cells ever)");

    let all = dir.path().join("vtk");
    let o = export(&run, &all, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("29 frames (steps 0 - 2800)"),
        "{}",
        text(&o)
    );
    check(&py, &run, &all, &[]);

    let some = dir.path().join("vtk_images");
    let o = export(&run, &some, &["--images", "--every", "3"]);
    assert!(o.status.success(), "{}", text(&o));
    check(&py, &run, &some, &["--images", "--every", "3"]);

    // With walls: positions as they are, no wrapping.
    let rigid = GROWING
        .replace("BOX", "Rigid(side: 12.0)")
        .replace("STEPS", "1000");
    let run = run_scene(dir.path(), "rigid", &rigid);
    let out = dir.path().join("vtk_rigid");
    let o = export(&run, &out, &[]);
    assert!(o.status.success(), "{}", text(&o));
    check(&py, &run, &out, &[]);
}

#[test]
fn bad_input_gets_one_clear_line_and_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let scene = GROWING
        .replace("BOX", "Periodic(side: 12.0)")
        .replace("STEPS", "600");
    let run = run_scene(dir.path(), "grow", &scene);
    let out = dir.path().join("vtk");
    let leftovers = || {
        std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(Result::ok)
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains("vtk"))
            .collect::<Vec<_>>()
    };
    for (args, says) in [
        (
            vec!["--from", "5000"],
            "no frames between steps 5000 and the last; its 9 frames span steps 0 - 800",
        ),
        (
            vec!["--from", "300", "--to", "200"],
            "--from 300 is after --to 200",
        ),
        (vec!["--every", "0"], "--every must be at least 1"),
    ] {
        let o = export(&run, &out, &args);
        assert!(!o.status.success());
        assert!(text(&o).contains(says), "{args:?}: {}", text(&o));
        assert!(leftovers().is_empty(), "{args:?}: {:?}", leftovers());
    }
    // Not a run; a run without frames; a directory already there.
    let o = export(dir.path(), &out, &[]);
    assert!(
        !o.status.success() && text(&o).contains("no readable manifest.json"),
        "{}",
        text(&o)
    );
    let no_frames = scene.replace(
        "frames: (trigger: Periodic(period: 100))",
        "frames: (trigger: Never), cells: Periodic(period: 100)",
    );
    let bare = dir.path().join("bare.ron");
    std::fs::write(&bare, no_frames).unwrap();
    let bare_run = dir.path().join("bare");
    let o = tissue(&[
        "scene",
        bare.to_str().unwrap(),
        "--out",
        bare_run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = export(&bare_run, &out, &[]);
    assert!(
        !o.status.success() && text(&o).contains("has no frames table"),
        "{}",
        text(&o)
    );
    assert!(leftovers().is_empty(), "{:?}", leftovers());
    std::fs::create_dir(&out).unwrap();
    let o = export(&run, &out, &[]);
    assert!(
        !o.status.success() && text(&o).contains("already exists"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read_dir(&out).unwrap().count(),
        0,
        "left as it was"
    );
}

#[test]
fn a_killed_run_exports_the_frames_it_wrote() {
    let Some(py) = vtk_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let scene = GROWING
        .replace("BOX", "Periodic(side: 12.0)")
        .replace("STEPS", "2000000")
        .replace(
            "checkpoint: Periodic(period: 100000)",
            "flush: Periodic(period: 200)",
        );
    let file = dir.path().join("long.ron");
    std::fs::write(&file, scene).unwrap();
    let run = dir.path().join("long");
    let mut child = Command::new(BIN)
        .args([
            "scene",
            file.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
            "--threads",
            "1",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while tissue_ecs::output::table_parts(&run.join("frames")).map_or(0, |p| p.len()) < 4 {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no frames written"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let o = tissue(&["analyze", run.to_str().unwrap(), "--from", "0"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.path().join("vtk");
    let o = export(&run, &out, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("is not completed (status running)"),
        "{}",
        text(&o)
    );
    check(&py, &run, &out, &[]);
}
