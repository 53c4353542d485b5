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

/// `tools/published_code.sh` refuses what is not the published main program (it replaces that
/// program's step counts), and with gfortran it compiles and times a stand-in that has them:
/// the rate of the steps between its two runs, printed for each flag set.
#[test]
fn published_code_script_checks_its_input_and_times_the_difference() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/published_code.sh");
    let run = |file: &Path, steps: &str, flags: &str| {
        Command::new("bash")
            .arg(&script)
            .arg(file)
            .arg(steps)
            .env("FFLAGS_LIST", flags)
            .output()
            .unwrap()
    };
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.f95");
    let o = run(&missing, "10", "-O0");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read"));
    let readme = Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md");
    let o = run(&readme, "10", "-O0");
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("has no 'jf=10050000': not the published main program")
    );
    if Command::new("gfortran").arg("--version").output().is_err() {
        eprintln!("gfortran not found: the timing part of this test did not run");
        return;
    }
    // The published program's loop, step counts and stage switch, with work that takes time.
    let stand_in = dir.path().join("stand_in.f95");
    std::fs::write(
        &stand_in,
        "program stand_in
  integer :: j1, jf, i
  double precision :: s
  jf=10050000
  s = 0.0d0
  do j1=1,jf
    do i=1,20000
      s = s + sqrt(dble(i + j1))
    end do
    if(j1.gt.50000) then
      s = s + 1.0d0
    else if(j1.eq.50000) then
      write(*,*) j1-50000
    end if
  end do
  write(*,*) s
end program stand_in
",
    )
    .unwrap();
    let o = run(&stand_in, "3000", "-O0,-O1");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 2, "{out}");
    for (line, flags) in lines.iter().zip(["-O0", "-O1"]) {
        let prefix = format!("published code (gfortran {flags}): ");
        assert!(line.starts_with(&prefix), "{line}");
        let steps_per_s: f64 = line[prefix.len()..]
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(steps_per_s > 0.0 && steps_per_s.is_finite(), "{line}");
        assert!(line.contains("(steps 2000 to 5000;"), "{line}");
    }
}
