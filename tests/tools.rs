//! The pictures: every `tools/` plotting script and `tissue-ecs render` produce a PNG from a
//! tiny run analysed in-run.

mod pyenv;
mod runner;

use std::path::{Path, PathBuf};
use std::process::Command;

use runner::BIN;

/// 25 cells, 1000 passive + 2000 active steps, frames and cells every 100, analysed in-run.
fn tiny_analysed_run(dir: &Path, k_adh: f64) -> PathBuf {
    let text = format!(
        "Scene(seed: 7, box: Periodic(side: 9.0), cells: Random(count: 25, beads: 16, radius: 0.6),
           params: (k_adh: {k_adh}, p_tilde: 0.3), stages: [Passive(steps: 1000), Active(steps: 2000)],
           output: (frames: (trigger: Periodic(period: 100))), analysis: (from: 0))"
    );
    runner::run_scene_text(dir, &format!("run-{k_adh}"), &text, &[]).0
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|b| b.len() > 1000 && b.starts_with(b"\x89PNG\r\n\x1a\n"))
}

#[test]
fn every_plot_script_writes_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let runs = [
        tiny_analysed_run(dir.path(), 0.01),
        tiny_analysed_run(dir.path(), 30.0),
    ];
    let tools = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools");
    let py = pyenv::python();
    for script in [
        "plot_msd.py",
        "plot_deff.py",
        "plot_alpha2.py",
        "plot_displacements.py",
        "plot_shape.py",
    ] {
        let out = dir.path().join(script.replace(".py", ".png"));
        let o = Command::new(&py)
            .arg(tools.join(script))
            .args(&runs)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{script}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(is_png(&out), "{script} wrote no PNG at {}", out.display());
    }
    // Without analysis tables, a script says what to do.
    let bare = dir.path().join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    std::fs::copy(runs[0].join("manifest.json"), bare.join("manifest.json")).unwrap();
    let o = Command::new(&py)
        .arg(tools.join("plot_msd.py"))
        .arg(&bare)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("tissue-ecs analyze"));
}

#[test]
fn render_draws_every_colouring() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_analysed_run(dir.path(), 30.0);
    for color in ["tension", "shape", "mobility", "z", "none"] {
        let out = dir.path().join(format!("{color}.png"));
        let o = Command::new(BIN)
            .arg("render")
            .arg(&run)
            .args([
                "--color",
                color,
                "--size",
                "300",
                "--arrows",
                "--trajectories",
            ])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(is_png(&out), "{color}");
    }
    // The default output path, a chosen step, and a missing one.
    let o = Command::new(BIN)
        .arg("render")
        .arg(&run)
        .args(["--step", "1500"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(is_png(&run.join("render/step-1500-shape.png")));
    let o = Command::new(BIN)
        .arg("render")
        .arg(&run)
        .args(["--step", "1550"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no frame at step 1550"));
}
