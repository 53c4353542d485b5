//! The boundary search on the engine: rounds of real runs, its tables, a search killed at any
//! moment and started again with the same command giving the same runs and the same answer, and
//! the refusals (a bracket's end that makes no runnable scene, a boundary beside a sweep).

mod pyenv;
mod runner;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use runner::BIN;

/// 25 cells of 16 beads, D_eff ~0.1 falling a little with K_adh; the threshold sits between the
/// bracket's ends so that the search runs its rounds to the budget.
const SCENE: &str = "Scene(seed: 7, box: Periodic(side: 9.0),
  cells: Random(count: 25, beads: 16, radius: 0.6),
  params: (k_adh: 1.0, p_tilde: 0.3), stages: [Passive(steps: 1000), Active(steps: ACTIVE)],
  output: (frames: (trigger: Periodic(period: 100)), checkpoint: Periodic(period: 2000)),
  analysis: (from: 0),
  boundary: (axis: \"params.k_adh\", bracket: (0.01, 100.0), max_runs: 6, batch: 2, threshold: 0.2))";

fn scene(dir: &Path, active: u64) -> std::path::PathBuf {
    let file = dir.join("search.ron");
    std::fs::write(&file, SCENE.replace("ACTIVE", &active.to_string())).unwrap();
    file
}

fn search(file: &Path, out: &Path) -> std::process::Child {
    Command::new(BIN)
        .args([
            "scene",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--threads",
            "2",
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// The state's runs (axis value, seed), every crossing, and each run's D_eff.
fn answer(out: &Path) -> (serde_json::Value, serde_json::Value, Vec<String>) {
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("boundary/state.json")).unwrap())
            .unwrap();
    let runs = state["runs"].clone();
    let deff = runs
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let dir = out.join(r["dir"].as_str().unwrap());
            let b = tissue_ecs::output::read_table(&dir.join("analysis/diffusivity")).unwrap();
            let c = b[0].column_by_name("d_eff").unwrap();
            let a = c
                .as_any()
                .downcast_ref::<arrow_array::Float64Array>()
                .unwrap();
            format!("{:?}", a.value(0).to_bits())
        })
        .collect();
    (runs, state["crossings"].clone(), deff)
}

#[test]
fn a_search_killed_any_number_of_times_ends_as_one_that_never_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let file = scene(dir.path(), 30000);
    let whole = dir.path().join("whole");
    let out = search(&file, &whole).wait_with_output().unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("round 0: 2 run(s)"), "{log}");
    assert!(log.contains("budget"), "{log}");
    let reference = answer(&whole);
    assert_eq!(reference.0.as_array().unwrap().len(), 6);
    // The tables: one row per run, per round, per crossing.
    for (table, rows) in [("runs", 6), ("rounds", 3), ("crossings", 1)] {
        let b = tissue_ecs::output::read_table(&whole.join("boundary").join(table)).unwrap();
        assert_eq!(
            b.iter().map(|b| b.num_rows()).sum::<usize>(),
            rows,
            "{table}"
        );
    }
    // Seeds differ between every two runs.
    let mut seeds: Vec<u64> = reference
        .0
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["seed"].as_u64().unwrap())
        .collect();
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(seeds.len(), 6);

    // Killed with SIGTERM and SIGKILL in turn, at times inside runs and between them.
    let broken = dir.path().join("broken");
    let mut kills = 0;
    for attempt in 0..60 {
        let mut child = search(&file, &broken);
        std::thread::sleep(Duration::from_millis(150 + 97 * (attempt % 5)));
        if child.try_wait().unwrap().is_some_and(|s| s.success()) {
            break;
        }
        let signal = if attempt % 2 == 0 { "-TERM" } else { "-KILL" };
        let _ = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status();
        let status = child.wait().unwrap();
        if status.success() {
            break;
        }
        kills += 1;
    }
    // Whatever was left, one last uninterrupted call finishes it.
    let last = search(&file, &broken).wait_with_output().unwrap();
    assert!(
        last.status.success(),
        "{}",
        String::from_utf8_lossy(&last.stderr)
    );
    assert!(kills >= 3, "only {kills} kills landed");
    assert_eq!(answer(&broken), reference, "after {kills} kills");

    // A search stopped by its budget goes on under a larger one, keeping its runs; any other
    // change of the section is refused.
    let again = |sets: &[&str]| {
        let mut c = Command::new(BIN);
        c.args([
            "scene",
            file.to_str().unwrap(),
            "--out",
            whole.to_str().unwrap(),
        ]);
        c.args(["--threads", "2"]);
        for s in sets {
            c.args(["--set", s]);
        }
        c.output().unwrap()
    };
    let refused = again(&["boundary.threshold=0.3"]);
    let log = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "{log}");
    assert!(
        log.contains("only `max_runs` and `max_cpu_hours` may change"),
        "{log}"
    );
    let more = again(&["boundary.max_runs=8"]);
    let log = String::from_utf8_lossy(&more.stderr);
    assert!(more.status.success(), "{log}");
    assert!(log.contains("round 3: 2 run(s)"), "{log}");
    let (runs, crossings, deff) = answer(&whole);
    assert_eq!(runs.as_array().unwrap().len(), 8, "{log}");
    assert_eq!(
        runs.as_array().unwrap()[..6],
        reference.0.as_array().unwrap()[..]
    );
    assert_eq!(deff[..6], reference.2[..]);
    assert_eq!(crossings[0]["status"], "budget", "{log}");
    assert!(
        crossings[0]["reason"].as_str().unwrap().contains("8 runs"),
        "{crossings}"
    );
}

#[test]
fn a_search_refuses_what_it_cannot_run() {
    let dir = tempfile::tempdir().unwrap();
    // A bracket end whose scene is invalid (a negative adhesion) is refused before any run.
    let file = dir.path().join("bad.ron");
    std::fs::write(
        &file,
        SCENE
            .replace("ACTIVE", "100")
            .replace("(0.01, 100.0)", "(-1.0, 100.0), scale: Linear"),
    )
    .unwrap();
    let out = search(&file, &dir.path().join("o"))
        .wait_with_output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(log.contains("bracket's end -1"), "{log}");
    assert!(!dir.path().join("o/runs").exists(), "no run started");
    // A boundary beside a sweep, and a Log axis through zero, are scene errors naming the field.
    let both = dir.path().join("both.ron");
    std::fs::write(
        &both,
        SCENE
            .replace("ACTIVE", "100")
            .replace("(0.01, 100.0)", "(0.0, 100.0)")
            .replace(
                "boundary:",
                "sweep: (grid: [(\"params.k_adh\", [1.0])]), boundary:",
            ),
    )
    .unwrap();
    let out = Command::new(BIN)
        .args(["check", both.to_str().unwrap()])
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        log.contains("both.ron") && log.contains("boundary"),
        "{log}"
    );
    assert!(log.contains("not both"), "{log}");
    assert!(
        log.contains("boundary.bracket") && log.contains("above zero"),
        "{log}"
    );
}

/// A line (one crossing per value of a second path): both crossings run, the tables carry the
/// line's column, polars reads them, and `tools/plot_boundary.py` draws them.
#[test]
fn a_line_of_crossings_is_tabled_and_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("line.ron");
    std::fs::write(
        &file,
        SCENE.replace("ACTIVE", "6000").replace(
            "max_runs: 6,",
            "max_runs: 4, line: (\"params.p_tilde\", [0.3, 0.4]),",
        ),
    )
    .unwrap();
    let out = dir.path().join("o");
    let o = search(&file, &out).wait_with_output().unwrap();
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(
        log.contains("p_tilde=0.3: ") && log.contains("p_tilde=0.4: "),
        "{log}"
    );
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("boundary/state.json")).unwrap())
            .unwrap();
    let crossings = state["crossings"].as_array().unwrap();
    assert_eq!(crossings.len(), 2);
    assert!(
        crossings.iter().all(|c| c["status"].is_string()),
        "{crossings:?}"
    );
    let script = "import polars as pl, sys
r = pl.read_parquet(sys.argv[1] + '/boundary/runs/*.parquet')
c = pl.read_parquet(sys.argv[1] + '/boundary/crossings/*.parquet')
assert set(r['crossing'].to_list()) == {0, 1}, r
assert 'p_tilde' in r.columns and 'k_adh' in r.columns, r.columns
assert r['p_tilde'].unique().sort().to_list() == [0.3, 0.4]
assert len(c) == 2 and c['p_tilde'].to_list() == [0.3, 0.4], c
print('ok')";
    let py = pyenv::python();
    let o = Command::new(&py)
        .args(["-c", script, out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let png = dir.path().join("b.png");
    let o = Command::new(&py)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/plot_boundary.py"))
        .arg(&out)
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&png).is_ok_and(|b| b.starts_with(b"\x89PNG")));
}

/// `tissue-ecs scene FILE --out OUT --threads 2`, with `flag VALUE` for each of `values`.
fn scene_with(file: &Path, out: &Path, flag: &str, values: &[&str]) -> std::process::Output {
    let mut args = vec![
        "scene",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--threads",
        "2",
    ];
    for v in values {
        args.extend([flag, v]);
    }
    Command::new(BIN).args(&args).output().unwrap()
}

/// `--seed-from`: a grid's completed runs of the same scene are taken into a search before its
/// first round, one per seed (a `seeds: Common` grid shares a seed across points), none outside
/// the bracket or of another scene; the search goes on from them with seeds of its own, and the
/// same command again changes nothing.
#[test]
fn a_search_takes_a_grids_runs_one_per_seed() {
    let dir = tempfile::tempdir().unwrap();
    let grid_scene = |name: &str| {
        let file = dir.path().join(name);
        let text = SCENE.replace("ACTIVE", "30000");
        let at = text.find("boundary:").unwrap();
        let text = format!(
            "{}sweep: (grid: [(\"params.k_adh\", [0.001, 1.0, 10.0])], repeats: 2, seeds: Common))",
            &text[..at]
        );
        std::fs::write(&file, text).unwrap();
        file
    };
    let sweep = |file: &Path, out: &Path, sets: &[&str]| {
        let o = scene_with(file, out, "--set", sets);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let grid = dir.path().join("grid");
    sweep(&grid_scene("grid.ron"), &grid, &[]);
    // The same grid at another pressure: another scene, none of its runs may be taken.
    let other = dir.path().join("other");
    sweep(&grid_scene("grid.ron"), &other, &["params.p_tilde=0.35"]);

    let file = scene(dir.path(), 30000);
    let file_text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("max_runs: 6", "max_runs: 4");
    std::fs::write(&file, file_text).unwrap();
    let out = dir.path().join("search");
    let with_seeds = |from: &[&Path]| {
        let dirs: Vec<&str> = from.iter().map(|d| d.to_str().unwrap()).collect();
        scene_with(&file, &out, "--seed-from", &dirs)
    };
    let o = with_seeds(&[&grid, &other]);
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{log}");
    assert!(log.contains("2 run(s) taken"), "{log}");
    // Of the four runs inside the bracket (1 and 10, two seeds) the two at 1, nearest the
    // bracket's centre (1 on a log scale), are taken; 10's share their seeds.
    for r in 0..2 {
        let left = |k: &str| {
            format!(
                "left out {}",
                grid.join(format!("k_adh={k}/repeat={r}")).display()
            )
        };
        assert!(
            log.contains(&format!("{}: shares its seed", left("10"))),
            "{log}"
        );
        assert!(
            log.contains(&format!(
                "{}: params.k_adh = 0.001 lies outside",
                left("0.001")
            )),
            "{log}"
        );
    }
    assert_eq!(
        log.matches("differs from the search's at").count(),
        4,
        "{log}"
    );
    assert!(log.contains("in: params"), "{log}");

    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("boundary/state.json")).unwrap())
            .unwrap();
    let runs = state["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4, "2 taken and one round of 2 to the budget");
    let grid_seeds: Vec<u64> = (0..2)
        .map(|r| {
            let m: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(grid.join(format!("k_adh=1/repeat={r}/manifest.json")))
                    .unwrap(),
            )
            .unwrap();
            m["seed"].as_u64().unwrap()
        })
        .collect();
    for (r, seed) in runs[..2].iter().zip(&grid_seeds) {
        assert_eq!(r["seed"].as_u64().unwrap(), *seed);
        assert_eq!(r["round"].as_u64().unwrap(), 0);
        assert!(r["x"].as_f64().unwrap() == 1.0);
    }
    let mut seeds: Vec<u64> = runs.iter().map(|r| r["seed"].as_u64().unwrap()).collect();
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(
        seeds.len(),
        4,
        "the search's own runs have seeds of their own"
    );
    assert!(
        !grid.join("k_adh=1/repeat=0/boundary").exists() && !out.join("runs/run=0000").exists(),
        "taken runs stay where they are and are not run again"
    );
    let rounds = state["crossings"][0]["rounds"].as_array().unwrap();
    assert_eq!(rounds[0]["runs"], serde_json::json!([0, 1]));
    assert_eq!(rounds[1]["runs_before"].as_u64().unwrap(), 2);
    // The taken runs' D_eff in the search's table is theirs.
    let table = tissue_ecs::output::read_table(&out.join("boundary/runs")).unwrap();
    let deff = |b: &arrow_array::RecordBatch, i: usize| {
        b.column_by_name("d_eff")
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::Float64Array>()
            .unwrap()
            .value(i)
    };
    let own = tissue_ecs::output::read_table(&grid.join("k_adh=1/repeat=0/analysis/diffusivity"))
        .unwrap();
    assert_eq!(deff(&table[0], 0).to_bits(), deff(&own[0], 0).to_bits());

    // The same command again: nothing changes; another --seed-from, or one into a search that
    // started without, is refused.
    let before = std::fs::read_to_string(out.join("boundary/state.json")).unwrap();
    let o = with_seeds(&[&grid, &other]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(out.join("boundary/state.json")).unwrap(),
        before
    );
    let o = with_seeds(&[&grid]);
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(log.contains("give the same --seed-from"), "{log}");
}
