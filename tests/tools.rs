//! The pictures: every `tools/` plotting script and `tissue-ecs render` produce a PNG from a
//! tiny run analysed in-run.

mod pyenv;
mod runner;
mod skip;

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
    for (script, extra) in [
        ("plot_msd.py", &[][..]),
        ("plot_deff.py", &[]),
        ("plot_alpha2.py", &[]),
        ("plot_displacements.py", &[]),
        ("plot_shape.py", &[]),
        ("plot_cell_diffusivity.py", &[]),
        // The tiny runs are shorter than the default t0.
        ("plot_fluctuations.py", &["--t0", "0"]),
    ] {
        let out = dir.path().join(script.replace(".py", ".png"));
        let o = Command::new(&py)
            .arg(tools.join(script))
            .args(&runs)
            .args(extra)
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
        if script.starts_with("plot_fluctuations") || script.starts_with("plot_cell") {
            // Their tables: a row per run.
            let text = String::from_utf8_lossy(&o.stdout);
            assert_eq!(text.matches("| K_adh~=").count(), 2, "{script}: {text}");
        }
    }
    // `--analysis NAME` reads another analysis of the runs, here displacements at a lag of our
    // choosing: the displacement plot draws from it, and the alpha2 plot, whose `msd` table
    // that analysis lacks, says so.
    for run in &runs {
        let o = Command::new(BIN)
            .arg("analyze")
            .arg(run)
            .args([
                "--probe",
                "displacements",
                "--displacement-lag",
                "300",
                "--out",
            ])
            .arg(run.join("analysis_lag"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let out = dir.path().join("displacements_lag.png");
    let o = Command::new(&py)
        .arg(tools.join("plot_displacements.py"))
        .args(&runs)
        .args(["--analysis", "analysis_lag", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(is_png(&out));
    let o = Command::new(&py)
        .arg(tools.join("plot_alpha2.py"))
        .args(&runs)
        .args(["--analysis", "analysis_lag", "--out"])
        .arg(dir.path().join("alpha2_lag.png"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("analysis_lag/msd: no such table"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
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
                "--rosettes",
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

/// The ensemble helpers of the tools: the alpha2 of pooled repeats (copies of one run, a mixture
/// of two diffusivities) and beta over a lag window (exact power laws), with known answers in
/// `tests/python/check_ensemble.py`.
#[test]
fn ensemble_helpers_have_known_answers() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_ensemble.py");
    let o = Command::new(pyenv::python()).arg(script).output().unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A two-parameter sweep with repeats: its `points` table agrees with a recomputation in Python
/// from the runs' own tables (ensemble MSD, D_eff, standard errors, phase), and the sweep plots
/// (`plot_phase.py`, `plot_deff.py` on the sweep directory), `sweep_table.py`, `run_table.py`
/// (its per-run rows average to the points' D_eff) and, from its
/// table, `plot_structure.py` run on it.
#[test]
fn sweep_points_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let text = "Scene(seed: 8, box: Periodic(side: 9.0), cells: Random(count: 25, beads: 16, radius: 0.6),
        params: (p_tilde: 0.3), stages: [Passive(steps: 500), Active(steps: 2000)],
        output: (frames: (trigger: Periodic(period: 100))), analysis: (from: 500),
        sweep: (grid: [(\"params.k_adh_tilde\", [8.3e-5, 0.25]), (\"params.d_r_tilde\", [5.2e-4, 4.7e-3])],
                repeats: 2))";
    let (sweep, _) = runner::run_scene_text(dir.path(), "sweep", text, &["--threads", "2"]);
    let py = pyenv::python();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = Command::new(&py)
        .arg(root.join("tests/python/check_points.py"))
        .arg(&sweep)
        .arg("2")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    for (script, png) in [
        ("plot_phase.py", "phase.png"),
        ("plot_deff.py", "deff.png"),
        ("plot_msd.py", "msd.png"),
    ] {
        let o = Command::new(&py)
            .arg(root.join("tools").join(script))
            .arg(&sweep)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{script}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(is_png(&sweep.join("plots").join(png)), "{script}");
    }
    let o = Command::new(&py)
        .arg(root.join("tools/sweep_table.py"))
        .arg(&sweep)
        .args(["--beta-window", "0.2", "1.5"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    let header = table.lines().next().unwrap_or_default();
    for col in [
        "| s_se |",
        "| sigma_s_se |",
        "| alpha2_pooled |",
        "| dt_star_pooled |",
        "| alpha2_origins_se |",
        "| dt_star_origins_pooled |",
        "| shape_window |",
        "| beta_window |",
    ] {
        assert!(header.contains(col), "{col} missing: {header}");
    }
    assert_eq!(
        table
            .lines()
            .filter(|l| l.starts_with("| 8.3e-05") || l.starts_with("| 0.25"))
            .count(),
        4,
        "{table}"
    );
    // run_table.py: one row per run, whose means over repeats are the points' D_eff (the
    // ratio is linear in the MSD).
    let o = Command::new(&py)
        .arg(root.join("tools/run_table.py"))
        .arg(&sweep)
        .args(["--completed", "--msd-csv"])
        .arg(sweep.join("plots/runs_msd.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let check = "import sys, polars as pl
runs = pl.read_csv(sys.argv[1] + '/plots/runs.csv')
pts = pl.read_parquet(sys.argv[1] + '/points/*.parquet')
assert runs.height == 8 and (runs['status'] == 'completed').all()
m = runs.group_by('k_adh_tilde', 'd_r_tilde').agg(pl.col('d_eff_ratio').mean())
j = pts.join(m, on=['k_adh_tilde', 'd_r_tilde'])
assert j.height == 4 and ((j['d_eff'] - j['d_eff_ratio']).abs() <= 1e-12 * j['d_eff'].abs()).all(), j
msd = pl.read_csv(sys.argv[1] + '/plots/runs_msd.csv')
assert msd['lag_steps'].min() > 0 and msd.group_by('k_adh_tilde', 'd_r_tilde', 'repeat').len().height == 8
";
    let o = Command::new(&py)
        .args(["-c", check])
        .arg(&sweep)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(&py)
        .arg(root.join("tools/plot_deff.py"))
        .arg(&sweep)
        .args(["--beta-window", "0.2", "1.5", "--beta-cut", "0.2", "--out"])
        .arg(sweep.join("plots/deff_window.png"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(is_png(&sweep.join("plots/deff_window.png")));
    let o = Command::new(&py)
        .arg(root.join("tools/plot_structure.py"))
        .arg(&sweep)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(is_png(&sweep.join("plots/structure.png")));
    // A one-parameter sweep has no phase diagram: a clear refusal.
    let (one, _) = runner::run_scene_text(
        dir.path(),
        "one",
        &text
            .replace(", (\"params.d_r_tilde\", [5.2e-4, 4.7e-3])", "")
            .replace("repeats: 2", "repeats: 1"),
        &[],
    );
    let o = Command::new(&py)
        .arg(root.join("tools/plot_phase.py"))
        .arg(&one)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("needs a sweep over two"));
}

/// `render --movie`: an animated GIF with one image per selected frame (decoded back), every
/// colouring, `--from/--to/--every`, an MP4 through ffmpeg where it is installed, and a clear
/// refusal of an unknown extension that leaves no file behind.
#[test]
fn render_writes_movies_frame_by_frame() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_analysed_run(dir.path(), 1.0);
    let movie = |args: &[&str], out: &Path| {
        Command::new(BIN)
            .arg("render")
            .arg(&run)
            .arg("--movie")
            .arg(out)
            .args(["--size", "240"])
            .args(args)
            .output()
            .unwrap()
    };
    // Frames every 100 steps from 0 to 3000: 31 frames; 1000..2000 every 2nd: 6 frames.
    for (args, frames) in [
        (&["--color", "shape"][..], 31),
        (
            &[
                "--color", "tension", "--from", "1000", "--to", "2000", "--every", "2",
            ][..],
            6,
        ),
        (
            &["--color", "mobility", "--from", "1000", "--trajectories"][..],
            21,
        ),
        (&["--color", "z", "--fps", "25"][..], 31),
    ] {
        let out = dir.path().join(format!("{}.gif", args[1]));
        let o = movie(args, &out);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            String::from_utf8_lossy(&o.stdout).contains(&format!("{frames} frames")),
            "{}",
            String::from_utf8_lossy(&o.stdout)
        );
        let mut decoder = gif::DecodeOptions::new();
        decoder.set_color_output(gif::ColorOutput::RGBA);
        let mut d = decoder
            .read_info(std::fs::File::open(&out).unwrap())
            .unwrap();
        let mut n = 0;
        while let Some(f) = d.read_next_frame().unwrap() {
            assert_eq!(f.width, 240);
            n += 1;
        }
        assert_eq!(n, frames, "{args:?}");
    }
    let o = movie(&[], &dir.path().join("movie.png"));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(".gif (written here) or .mp4"));
    assert!(!dir.path().join("movie.png").exists());
    if Command::new("ffmpeg").arg("-version").output().is_ok() {
        let out = dir.path().join("movie.mp4");
        let o = movie(&["--every", "3"], &out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.len() > 1000 && &bytes[4..8] == b"ftyp", "not an MP4");
        let probe = Command::new("ffprobe")
            .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
            .args(["-show_entries", "stream=nb_read_frames", "-of", "csv=p=0"])
            .arg(&out)
            .output();
        if let Ok(p) = probe {
            assert_eq!(String::from_utf8_lossy(&p.stdout).trim(), "11");
        }
    } else {
        skip::skip("render --movie MP4", "ffmpeg is not installed");
    }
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

/// No crate of the workspace has a circle among its modules (Cargo orders the crates
/// themselves, `docs/architecture.md`), and the script that says so finds a circle in a crate that
/// has one and names only the modules in it.
#[test]
fn no_crate_has_a_circle_among_its_modules() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/import_graph.py");
    let py = pyenv::python();
    let o = Command::new(&py).arg(&script).output().unwrap();
    let graph = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}{graph}",
        String::from_utf8_lossy(&o.stderr)
    );
    for name in [
        "# tissue-ecs",
        "# kernels",
        "# model",
        "# analysis",
        "# step",
        "# render",
        "# python",
    ] {
        assert!(graph.contains(&format!("{name}\n")), "{name}: {graph}");
    }
    assert!(
        graph.contains("simd::avx2")
            && graph.contains("loops::portable")
            && graph.contains("cli::jobs"),
        "{graph}"
    );
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path();
    std::fs::write(src.join("lib.rs"), "mod a;\nmod b;\nmod c;\n").unwrap();
    std::fs::write(src.join("a.rs"), "use crate::b::B;\npub struct A;\n").unwrap();
    std::fs::write(src.join("b.rs"), "pub struct B(crate::a::A);\n").unwrap();
    std::fs::write(
        src.join("c.rs"),
        "use crate::a::A;\nuse other_crate::b::B;\n",
    )
    .unwrap();
    let o = Command::new(&py).arg(&script).arg(src).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains(": a <-> b"), "{err}");
    assert!(!err.contains("<-> c") && !err.contains("c <->"), "{err}");
}

/// The plots of the committed validation tables redraw from the tables alone (`--table`), and
/// the phase diagram's boundary lies between the points the table says: at the Fig. 2 D_r~
/// (1 / D_r~ = 1923), between K_adh~ 0.042 (solid) and 0.0083 (fluid).
#[test]
fn the_validation_plots_redraw_from_their_committed_tables() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let v = root.join("docs/validation");
    let py = pyenv::python();
    let out = tempfile::tempdir().unwrap();
    let run = |args: &[&std::ffi::OsStr]| {
        let o = Command::new(&py).args(args).output().unwrap();
        assert!(
            o.status.success(),
            "{:?}: {}",
            args,
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let png = |name: &str| out.path().join(name);
    let phase = run(&[
        root.join("tools/plot_phase.py").as_os_str(),
        "--table".as_ref(),
        v.join("fig3a_phase_dr_kadh.csv").as_os_str(),
        "--out".as_ref(),
        png("phase.png").as_os_str(),
    ]);
    assert!(
        phase.contains(
            "boundary at 1 / D_r~ = 1923: 1 / K_adh~ between 23.81 (solid) and 120.5 (fluid)"
        ),
        "{phase}"
    );
    assert_eq!(
        phase.matches("boundary at").count(),
        5,
        "one per row: {phase}"
    );
    let jamming = run(&[
        root.join("tools/plot_jamming.py").as_os_str(),
        "--table".as_ref(),
        v.join("figs8_jamming.csv").as_os_str(),
        "--out".as_ref(),
        png("jamming.png").as_os_str(),
    ]);
    assert!(jamming.contains("phi_max = 0.8940"), "{jamming}");
    run(&[
        root.join("tools/plot_deff.py").as_os_str(),
        "--table".as_ref(),
        v.join("figs10_confluent_limit.csv").as_os_str(),
        "64 cells".as_ref(),
        "--table".as_ref(),
        v.join("figs10_size256.csv").as_os_str(),
        "256 cells".as_ref(),
        "--k-s".as_ref(),
        "120".as_ref(),
        "--beta-window".as_ref(),
        "50".as_ref(),
        "500".as_ref(),
        "--out".as_ref(),
        png("deff.png").as_os_str(),
    ]);
    let table = run(&[
        root.join("tools/plot_table.py").as_os_str(),
        v.join("fig3a_phase_dr_kadh.csv").as_os_str(),
        "--x".as_ref(),
        "k_adh_tilde".as_ref(),
        "--y".as_ref(),
        "d_eff".as_ref(),
        "--group".as_ref(),
        "d_r_tilde".as_ref(),
        "--logx".as_ref(),
        "--logy".as_ref(),
        "--out".as_ref(),
        png("table.png").as_os_str(),
    ]);
    // One series per D_r~, its points in order of K_adh~, as the table has them.
    assert_eq!(table.matches("d_r_tilde = ").count(), 5, "{table}");
    assert!(
        table.contains("d_r_tilde = 0.00052: (8.3e-05, 0.005818), (0.00083, 0.004986)"),
        "{table}"
    );
    // The paper's sigma_S (over time) where the table has it, the spread over cells where not.
    // Two committed tables joined: region iii's point follows the six of Fig. 2D-E.
    let structure = run(&[
        root.join("tools/plot_structure.py").as_os_str(),
        "--table".as_ref(),
        v.join("fig2_paper.csv").as_os_str(),
        "--table".as_ref(),
        v.join("fig2_region3.csv").as_os_str(),
        "--out".as_ref(),
        png("structure.png").as_os_str(),
    ]);
    assert!(
        structure.contains("<S> (active times 5000-10000): (8.3e-05, 3.649)"),
        "{structure}"
    );
    assert!(
        structure.contains("(0.25, 3.675), (0.46, 3.73)"),
        "{structure}"
    );
    assert!(
        structure.contains("sigma_S over time (the paper's): (8.3e-05, 0.004"),
        "{structure}"
    );
    assert!(
        structure.contains("alpha2 peak (over origins, first half)"),
        "{structure}"
    );
    let structure64 = run(&[
        root.join("tools/plot_structure.py").as_os_str(),
        "--table".as_ref(),
        v.join("fig4_structure.csv").as_os_str(),
        "--out".as_ref(),
        png("structure64.png").as_os_str(),
    ]);
    assert!(
        structure64.contains("sigma_S over cells, mean over frames: (8.3e-05, 0.0525)"),
        "{structure64}"
    );
    for name in [
        "phase.png",
        "jamming.png",
        "deff.png",
        "table.png",
        "structure.png",
        "structure64.png",
    ] {
        let bytes = std::fs::read(png(name)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{name}");
    }
}

/// `tools/kernel_equivalence.py` on committed per-run tables: a set against itself agrees
/// everywhere, and against a copy with D_eff by the ratio doubled at one point the Welch interval
/// of that point's difference excludes zero (its five runs scatter by under a fifth).
#[test]
fn the_equivalence_table_compares_committed_runs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let runs = root.join("docs/validation/fig2_paper_runs.csv");
    let py = pyenv::python();
    let dir = tempfile::tempdir().unwrap();
    let compare = |b: &Path| {
        let o = Command::new(&py)
            .arg(root.join("tools/kernel_equivalence.py"))
            .args([runs.as_os_str(), b.as_os_str()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let same = compare(&runs);
    assert!(same.contains("\n0 of "), "{same}");
    assert!(same.contains("| 0.063 | d_eff_paper |"), "{same}");
    let doubled = dir.path().join("doubled_runs.csv");
    let script = format!(
        "import polars as pl; t = pl.read_csv({:?}, schema_overrides={{'seed': pl.Utf8}}); \
         t.with_columns(pl.when(pl.col('k_adh_tilde') == 0.063).then(2 * pl.col('d_eff_ratio')) \
         .otherwise(pl.col('d_eff_ratio')).alias('d_eff_ratio')).write_csv({:?})",
        runs.to_str().unwrap(),
        doubled.to_str().unwrap()
    );
    let o = Command::new(&py).args(["-c", &script]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let changed = compare(&doubled);
    let row = changed
        .lines()
        .find(|l| l.starts_with("| 0.063 | d_eff_ratio |"))
        .unwrap_or_else(|| panic!("{changed}"));
    assert!(row.ends_with("| NO |"), "{row}");
    assert!(changed.contains("\n1 of "), "{changed}");
}
