//! `tissue-ecs analyze` on a run: isolated active cells have D_eff = 1 in units of
//! D0 = v0^2 / (2 D_r) and are fluid; the MSD table has its documented columns.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_tissue-ecs");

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

#[test]
fn isolated_active_cells_have_unit_effective_diffusivity_and_are_fluid() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("isolated.ron");
    std::fs::write(&scene, ISOLATED).unwrap();
    let run = dir.path().join("run");
    let o = Command::new(BIN)
        .arg("scene")
        .arg(&scene)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(BIN)
        .arg("analyze")
        .arg(&run)
        .args(["--from", "1000"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("phase fluid"), "{out}");
    let diff = tissue_ecs::output::read_table(&run.join("analysis/diffusivity")).unwrap();
    let d_eff = diff[0]
        .column_by_name("d_eff")
        .unwrap()
        .as_any()
        .downcast_ref::<arrow_array::Float64Array>()
        .unwrap()
        .value(0);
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
