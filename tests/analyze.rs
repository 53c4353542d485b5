//! `tissue-ecs analyze` on a run: isolated active cells have D_eff = 1 in units of
//! D0 = v0^2 / (2 D_r) and are fluid; the MSD table has its documented columns.

use std::process::Command;

mod runner;

use tissue_ecs::output::column;

use runner::BIN;

/// 1600 practically non-interacting cells (K_rep tiny, no adhesion, no overlap check), lab frame,
/// D_r = 10 (persistence time 0.1): over lags of 5 to 10 time units (50 to 100 persistence
/// times) the MSD grows as 4 D0 t, so D_eff = 1. The slope over the last half of the lags has few
/// independent windows: its standard error is about 6% here (seed fixed); tolerance 20%.
const ISOLATED: &str = "Scene(
    seed: 3,
    box: Periodic(side: 80.0),
    cells: Random(count: 1600, beads: 6, radius: 0.15),
    params: (k_rep: 1e-9, k_adh: 0.0, d_r: 10.0),
    frame: Lab,
    safety: (overlap_check: Never),
    stages: [Passive(steps: 1000), Active(steps: 10000)],
    output: (frames: (trigger: Never), cells: Periodic(period: 100), observables: Periodic(period: 1000)),
)";

/// Runs the scene `text` into a temporary run directory, then `analyze --from FROM` on it;
/// returns the directory (kept alive), the run path and analyze's standard output.
fn run_and_analyze(text: &str, from: &str) -> (tempfile::TempDir, std::path::PathBuf, String) {
    let dir = tempfile::tempdir().unwrap();
    let (run, _) = runner::run_scene_text(dir.path(), "run", text, &[]);
    let o = Command::new(BIN)
        .arg("analyze")
        .arg(&run)
        .args(["--from", from])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    (dir, run, out)
}

/// Every value of a float64 column of a table directory, in row order.
fn f64_column(table: &std::path::Path, name: &str) -> Vec<f64> {
    tissue_ecs::output::read_table(table)
        .unwrap()
        .iter()
        .flat_map(|b| {
            column::<arrow_array::Float64Array>(b, name)
                .unwrap()
                .values()
                .to_vec()
        })
        .collect()
}

#[test]
fn isolated_active_cells_have_unit_effective_diffusivity_and_are_fluid() {
    let (_dir, run, out) = run_and_analyze(ISOLATED, "1000");
    assert!(out.contains("phase fluid"), "{out}");
    let d_eff = f64_column(&run.join("analysis/diffusivity"), "d_eff")[0];
    assert!((d_eff - 1.0).abs() < 0.20, "D_eff = {d_eff}");
    let msd = tissue_ecs::output::read_table(&run.join("analysis/msd")).unwrap();
    let names: Vec<String> = msd[0]
        .schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .collect();
    assert_eq!(
        names,
        [
            "lag_steps",
            "lag_time",
            "msd_t0",
            "alpha2_t0",
            "msd",
            "alpha2",
            "samples"
        ]
    );
    assert_eq!(
        msd.iter().map(|b| b.num_rows()).sum::<usize>(),
        100,
        "lags 100 .. 10000"
    );
}

/// Half the cells without motility (scene override): their per-cell D_a is about 0, the others'
/// about 1, and the tissue's D_eff about 1/2.
#[test]
fn per_cell_diffusivity_separates_motile_from_passive_cells() {
    let mixed = ISOLATED.replace(
        "frame: Lab,",
        "frame: Lab, overrides: [(first: 0, count: 800, f_mot: 0.0)],",
    );
    let (_dir, run, _) = run_and_analyze(&mixed, "1000");
    let d = f64_column(&run.join("analysis/cell_diffusivity"), "d_a");
    assert_eq!(d.len(), 1600);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (passive, motile) = d.split_at(800);
    assert!(
        mean(passive).abs() < 0.01,
        "passive cells: {}",
        mean(passive)
    );
    assert!(
        (mean(motile) - 1.0).abs() < 0.2,
        "motile cells: {}",
        mean(motile)
    );
    assert!(passive.iter().all(|v| v.abs() < 0.05));
}

#[test]
fn analyze_refuses_a_directory_without_a_run() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(BIN)
        .arg("analyze")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("manifest.json"));
}

/// `analyze` on the frames computes the tissue observables through the same code as the in-run
/// observables probe: identical numbers at the common steps.
#[test]
fn analyze_reproduces_the_in_run_observables_exactly() {
    let (_dir, run, out) = run_and_analyze(
        "Scene(seed: 5, box: Periodic(side: 11.5), cells: Random(count: 16, beads: 20, radius: 0.6),
           params: (k_adh: 30.0, f_mot: 0.0), stages: [Passive(steps: 600), Active(steps: 600)],
           output: (frames: (trigger: Periodic(period: 200)), observables: Periodic(period: 100)))",
        "0",
    );
    assert!(
        out.contains("mean shape index") && out.contains("mean Z"),
        "{out}"
    );
    use arrow_array::{Array, Float64Array, Int64Array};
    let by_step = |table: &str, col: &str| -> Vec<(i64, u64)> {
        let mut v = Vec::new();
        for b in tissue_ecs::output::read_table(&run.join(table)).unwrap() {
            let s = column::<Int64Array>(&b, "step").unwrap();
            let c = column::<Float64Array>(&b, col).unwrap();
            for r in 0..b.num_rows() {
                v.push((s.value(r), c.value(r).to_bits()));
            }
            assert!(!s.is_empty());
        }
        v
    };
    // analysis/shape: the mean over all (cell, frame) rows of the cells table's shape index.
    let cells_s = f64_column(&run.join("cells"), "shape_index");
    let shape = tissue_ecs::output::read_table(&run.join("analysis/shape")).unwrap();
    let get = |name: &str| column::<Float64Array>(&shape[0], name).unwrap().value(0);
    let mean = cells_s.iter().sum::<f64>() / cells_s.len() as f64;
    assert!((get("mean_shape_index") - mean).abs() < 1e-12);
    // These 16 cells start apart and have no motility, so they never touch: every area is the
    // same and no k-gamma k exists: null.
    assert!(shape[0].column_by_name("k_gamma").unwrap().is_null(0));
    let hist = tissue_ecs::output::read_table(&run.join("analysis/histograms")).unwrap();
    let mut total = 0.0;
    for b in &hist {
        let lo = column::<Float64Array>(b, "low").unwrap();
        let hi = column::<Float64Array>(b, "high").unwrap();
        let d = column::<Float64Array>(b, "density").unwrap();
        let q = column::<arrow_array::StringArray>(b, "quantity").unwrap();
        for r in 0..b.num_rows() {
            if ["shape_index", "area_over_mean"].contains(&q.value(r)) {
                total += d.value(r) * (hi.value(r) - lo.value(r));
            }
        }
    }
    assert!(
        total > 1.9 && total <= 2.0 + 1e-9,
        "two densities, each integrating to at most 1: {total}"
    );
    for col in ["area_fraction", "mean_shape_index", "mean_tension"] {
        let analysed = by_step("analysis/tissue", col);
        let in_run = by_step("observables", col);
        assert_eq!(analysed.len(), 7, "frames 0, 200, ..., 1200");
        for (step, bits) in &analysed {
            let same = in_run
                .iter()
                .find(|(s, _)| s == step)
                .expect("observable at a frame step");
            assert_eq!(same.1, *bits, "{col} at step {step}");
        }
    }
}

/// Every table of a directory of tables, by name, as record batches.
fn tables_of(dir: &std::path::Path) -> Vec<(String, Vec<arrow_array::RecordBatch>)> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| {
            let t = tissue_ecs::output::read_table(&dir.join(&n)).unwrap();
            (n, t)
        })
        .collect()
}

/// The in-run analysis probe and `analyze` on the written tables feed the same samples to the
/// same pipeline: every analysis table is identical, bit for bit. `analyze` takes the scene's
/// own settings (t0 = 0 and a T1 persistence of 2 here, neither the default) without being told,
/// and a flag overrides them.
#[test]
fn in_run_analysis_and_analyze_write_identical_tables() {
    let (_dir, run, _) = run_and_analyze(
        "Scene(seed: 7, box: Periodic(side: 9.0), cells: Random(count: 25, beads: 16, radius: 0.6),
           params: (k_adh: 0.01, p_tilde: 0.3), stages: [Passive(steps: 1000), Active(steps: 2000)],
           output: (frames: (trigger: Periodic(period: 100))),
           analysis: (from: 0, t1_persist: 2))",
        "0",
    );
    // run_and_analyze replaced RUN_DIR/analysis with analyze's; redo the in-run one elsewhere.
    let analyze_into = |name: &str, flags: &[&str]| {
        let o = Command::new(BIN)
            .arg("analyze")
            .arg(&run)
            .args(flags)
            .arg("--out")
            .arg(run.join(name))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let analyze_again = || analyze_into("analyze_again", &[]);
    analyze_again();
    let scene = run.parent().unwrap().join("run.ron");
    let in_run = run.parent().unwrap().join("in_run");
    let o = Command::new(BIN)
        .arg("scene")
        .arg(&scene)
        .arg("--out")
        .arg(&in_run)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("analysis:") && err.contains("T1 events"),
        "{err}"
    );
    let a = tables_of(&in_run.join("analysis"));
    let b = tables_of(&run.join("analyze_again"));
    let names: Vec<&str> = a.iter().map(|t| t.0.as_str()).collect();
    for expected in [
        "bonds",
        "cell_diffusivity",
        "cell_structure",
        "contacts",
        "diffusivity",
        "displacement_fit",
        "displacements",
        "histograms",
        "mobility",
        "msd",
        "shape",
        "shape_histograms",
        "t1_events",
        "tissue",
    ] {
        assert!(
            names.contains(&expected),
            "{expected} missing from {names:?}"
        );
    }
    // Every table the analysis writes is one it clears before writing (so that a user's table
    // in analysis/ survives an analysis, and stale ones of the analysis do not).
    for n in &names {
        assert!(
            tissue_ecs::analysis::pipeline::TABLES.contains(n),
            "{n} is written but not in pipeline::TABLES"
        );
    }
    let user = run.join("analyze_again/mine");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("part-00000.parquet"), b"kept").unwrap();
    analyze_again();
    assert_eq!(
        std::fs::read(user.join("part-00000.parquet")).unwrap(),
        b"kept"
    );
    std::fs::remove_dir_all(&user).unwrap();
    assert_eq!(a.len(), b.len());
    for ((na, ta), (nb, tb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert_eq!(ta, tb, "table {na} differs");
    }
    // Flags win over the scene: a later t0 gives other lags, a persistence of 3 other T1s.
    analyze_into("later", &["--from", "1500", "--t1-persist", "3"]);
    let later = tables_of(&run.join("later"));
    let table = |t: &[(String, Vec<arrow_array::RecordBatch>)], n: &str| {
        t.iter().find(|x| x.0 == n).map(|x| x.1.clone()).unwrap()
    };
    assert_ne!(table(&later, "msd"), table(&a, "msd"));
    let t0 = |dir: &str| -> Vec<i64> {
        tissue_ecs::output::read_table(&run.join(dir).join("diffusivity"))
            .unwrap()
            .iter()
            .flat_map(|b| {
                column::<arrow_array::Int64Array>(b, "t0_step")
                    .unwrap()
                    .values()
                    .to_vec()
            })
            .collect()
    };
    assert_eq!(t0("later"), vec![1500], "the flag's t0");
    assert_eq!(t0("analyze_again"), vec![0], "the scene's t0");
}

/// The in-run analysis samples at the cells trigger when it names none: frames every 1000 steps
/// and cells every 100 give MSD lags of 100 steps and the same number of samples `analyze` reads,
/// not a tenth of them. Its beta over the last half of the lags rests on 2 independent time
/// origins and says so; the well-sampled exponent is there beside it.
#[test]
fn the_in_run_analysis_samples_the_cells_and_beta_says_how_few_origins_it_has() {
    let text =
        "Scene(seed: 7, box: Periodic(side: 9.0), cells: Random(count: 25, beads: 16, radius: 0.6),
        params: (k_adh: 1.0, p_tilde: 0.3), stages: [Passive(steps: 500), Active(steps: 4000)],
        output: (frames: (trigger: Periodic(period: 1000)), cells: Periodic(period: 100)),
        analysis: (from: 0))";
    let dir = tempfile::tempdir().unwrap();
    let (run, _) = runner::run_scene_text(dir.path(), "run", text, &[]);
    let msd = tissue_ecs::output::read_table(&run.join("analysis/msd")).unwrap();
    let lags = column::<arrow_array::Int64Array>(&msd[0], "lag_steps").unwrap();
    assert_eq!(lags.value(0), 100, "in-run lags follow the cells trigger");
    let samples: usize = msd.iter().map(arrow_array::RecordBatch::num_rows).sum();
    assert_eq!(
        samples,
        4500 / 100,
        "one lag per cell sample after the first"
    );
    let d = tissue_ecs::output::read_table(&run.join("analysis/diffusivity")).unwrap();
    let origins = column::<arrow_array::Float64Array>(&d[0], "beta_origins")
        .unwrap()
        .value(0);
    assert!((origins - 2.0).abs() < 0.1, "{origins}");
    let note = d[0].column_by_name("beta_note").unwrap();
    let note = note
        .as_any()
        .downcast_ref::<arrow_array::StringArray>()
        .unwrap();
    assert!(
        note.value(0).contains("independent time origins"),
        "{}",
        note.value(0)
    );
    assert!(
        column::<arrow_array::Float64Array>(&d[0], "beta_sampled")
            .unwrap()
            .value(0)
            .is_finite()
    );
}
