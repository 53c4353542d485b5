//! Scene parsing, validation, `--set`, and the shipped scenes.

use tissue_ecs::scene::{LoadedScene, SceneError};

fn load(text: &str, sets: &[&str]) -> Result<LoadedScene, SceneError> {
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    LoadedScene::from_text("scenes/x.ron".into(), text, &sets)
}

const OK: &str = "Scene(
    seed: 1,
    box: Periodic(side: 20.0),
    cells: Random(count: 4, beads: 50),
    stages: [Passive(steps: 10), Active(steps: 20)],
)";

fn message(r: Result<LoadedScene, SceneError>) -> String {
    r.expect_err("the scene must be rejected").to_string()
}

#[test]
fn unknown_field_names_file_line_column_and_field() {
    let m = message(load(&OK.replace("beads: 50", "beads: 50, colour: 3"), &[]));
    assert!(m.starts_with("scenes/x.ron:4:"), "{m}");
    assert!(
        m.contains("cells.colour") && m.contains("Unexpected field named `colour`"),
        "{m}"
    );
}

#[test]
fn negative_bead_count_is_rejected_with_its_field() {
    let m = message(load(&OK.replace("beads: 50", "beads: -5"), &[]));
    assert!(
        m.contains("scenes/x.ron:4:") && m.contains("`cells.beads`"),
        "{m}"
    );
    let m = message(load(&OK.replace("beads: 50", "beads: 2"), &[]));
    assert!(
        m.contains("`cells.beads`") && m.contains("at least 3 beads"),
        "{m}"
    );
}

#[test]
fn box_too_small_for_the_cells_is_rejected() {
    let m = message(load(&OK.replace("count: 4", "count: 200"), &[]));
    assert!(
        m.contains("`cells.count`") && m.contains("random placement jams"),
        "{m}"
    );
    let m = message(load(&OK.replace("side: 20.0", "side: 0.5"), &[]));
    assert!(
        m.contains("`box.side`") && m.contains("twice the neighbour radius"),
        "{m}"
    );
}

#[test]
fn missing_required_field_and_wrong_type() {
    let m = message(load(&OK.replace("seed: 1,", ""), &[]));
    assert!(m.contains("`seed`") && m.contains("missing"), "{m}");
    let m = message(load(&OK.replace("side: 20.0", "side: \"big\""), &[]));
    assert!(
        m.contains("scenes/x.ron:3:") && m.contains("`box.side`"),
        "{m}"
    );
}

#[test]
fn dimensional_and_dimensionless_for_one_quantity_is_an_error() {
    let both = OK.replace(
        "seed: 1,",
        "seed: 1, params: (pressure: 25.0, p_tilde: 0.2),",
    );
    let m = message(load(&both, &[]));
    assert!(
        m.contains("params.p_tilde") && m.contains("give one of them"),
        "{m}"
    );
    let tilde = load(&OK.replace("seed: 1,", "seed: 1, params: (p_tilde: 0.25, k_adh_tilde: 0.25, v0_tilde: 0.01, d_r_tilde: 0.001),"), &[]).unwrap();
    let p = tilde.params;
    assert!((p.pressure - 30.0).abs() < 1e-12);
    assert!((p.k_adh - 30.0).abs() < 1e-12);
    assert!((p.f_mot - 0.12).abs() < 1e-12);
    assert!((p.d_r - 0.24).abs() < 1e-12);
}

/// A `--set` of either spelling of a parameter replaces the scene's other spelling: for each
/// pair, a scene that writes one form and a `--set` of the other loads, with the set value.
/// Both forms written in the file stay an error (above).
#[test]
fn a_set_of_one_spelling_replaces_the_other() {
    let k_s = 120.0;
    for (dim, tilde, dim_value, tilde_value, expect) in [
        ("pressure", "p_tilde", 25.0, 0.25, 30.0),
        ("k_adh", "k_adh_tilde", 6.0, 0.05, 6.0),
        ("f_mot", "v0_tilde", 0.2, 0.01, 0.12),
        ("d_r", "d_r_tilde", 0.125, 0.001, 0.24),
    ] {
        let written = OK.replace(
            "seed: 1,",
            &format!("seed: 1, params: ({dim}: {dim_value}),"),
        );
        let p = load(&written, &[&format!("params.{tilde}={tilde_value}")])
            .unwrap()
            .params;
        let got = match dim {
            "pressure" => p.pressure,
            "k_adh" => p.k_adh,
            "f_mot" => p.f_mot,
            _ => p.d_r,
        };
        assert!((got - expect).abs() < 1e-12, "{tilde}: {got} vs {expect}");
        // And back: the dimensionless form written, the dimensional one set.
        let written = OK.replace(
            "seed: 1,",
            &format!("seed: 1, params: ({tilde}: {tilde_value}, k_s: {k_s}),"),
        );
        let scene = load(&written, &[&format!("params.{dim}={dim_value}")]).unwrap();
        assert!(!scene.text.contains(tilde), "{dim}: {}", scene.text);
    }
}

#[test]
fn the_dimensionless_set_on_quickstart_from_the_command_line() {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tissue-ecs"))
        .args(["check", "quickstart", "--set", "params.k_adh_tilde=0.05"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{err}{out}");
    assert!(format!("{out}{err}").contains("K_adh 6 "), "{out}{err}");
}

#[test]
fn every_error_is_reported_not_just_the_first() {
    let bad = OK.replace("seed: 1,", "seed: 1, params: (k_s: -1.0, dt: 0.0),");
    let m = message(load(&bad, &[]));
    assert!(m.contains("params.k_s") && m.contains("params.dt"), "{m}");
    assert_eq!(m.lines().count(), 2, "{m}");
}

#[test]
fn set_edits_fields_present_and_absent() {
    let s = load(
        OK,
        &["params.k_adh=30", "stages[1].steps=1000", "box.side=25"],
    )
    .unwrap();
    assert_eq!(s.params.k_adh, 30.0);
    assert_eq!(s.scene.stages[1].steps(), 1000);
    assert_eq!(s.scene.domain.side(), 25.0);
    assert!(s.text.contains("k_adh: 30"));
    let m = message(load(OK, &["stages[4].steps=1"]));
    assert!(
        m.contains("--set stages[4].steps=1") && m.contains("out of range"),
        "{m}"
    );
    let m = message(load(OK, &["params.k_adh"]));
    assert!(m.contains("expected path=value"), "{m}");
    let m = message(load(OK, &["params.bogus=1"]));
    assert!(m.contains("bogus"), "{m}");
    let m = message(load(OK, &["cells.beads=-3"]));
    assert!(m.contains("`cells.beads`"), "{m}");
}

#[test]
fn shipped_scenes_are_valid() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "ron") {
            LoadedScene::from_file(&p, &[]).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 3);
    let fs = LoadedScene::from_file(dir.join("fluid_solid.ron"), &[]).unwrap();
    assert_eq!(fs.params.k_adh, 0.01);
    assert_eq!(
        fs.scene.stages.iter().map(|s| s.steps()).sum::<u64>(),
        10_050_000
    );
}

/// Every shipped scene passes `check` (no unstable step) at every point of its sweep, and the
/// Fig. 2 sweep holds the paper's six K_adh~ values.
#[test]
fn shipped_sweeps_are_valid_at_every_point() {
    use tissue_ecs::params::{Severity, stability};
    for s in tissue_ecs::shipped::SCENES {
        let base = LoadedScene::from_text(s.file_name().into(), s.text, &[])
            .unwrap_or_else(|e| panic!("{e}"));
        let mut scenes = vec![base.clone()];
        if let Some(spec) = &base.scene.sweep {
            for r in tissue_ecs::sweep::runs(spec, base.scene.seed).unwrap() {
                scenes.push(
                    tissue_ecs::sweep::run_scene(&base, &[], &r)
                        .unwrap_or_else(|e| panic!("{}: {}: {e}", s.name, r.label())),
                );
            }
        }
        for sc in &scenes {
            for c in stability(&sc.params) {
                assert_ne!(c.severity, Severity::Error, "{}: {}", s.name, c.name);
            }
        }
    }
    let fig2 = tissue_ecs::shipped::find("fig2_adhesion").unwrap();
    let base = LoadedScene::from_text("f.ron".into(), fig2.text, &[]).unwrap();
    let grid = &base.scene.sweep.as_ref().unwrap().grid[0].1;
    for k in [8.3e-5, 8.3e-3, 0.025, 0.042, 0.083, 0.25] {
        assert!(grid.contains(&k), "{k} missing from {grid:?}");
    }
}
