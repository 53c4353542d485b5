//! Runs scene text through the `tissue-ecs` binary, for the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_tissue-ecs");

/// `tissue-ecs scene FILE --out OUT ARGS...`, whatever its outcome.
pub fn scene_output(file: &Path, out: &Path, args: &[&str]) -> std::process::Output {
    Command::new(BIN)
        .arg("scene")
        .arg(file)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

/// Writes `text` to `dir/<name>.ron`, runs `tissue-ecs scene` on it into `dir/<name>` (with
/// `args`), asserts it succeeded and returns the run directory and the standard error.
pub fn run_scene_text(dir: &Path, name: &str, text: &str, args: &[&str]) -> (PathBuf, String) {
    let scene = dir.join(format!("{name}.ron"));
    std::fs::write(&scene, text).unwrap();
    let run = dir.join(name);
    let o = scene_output(&scene, &run, args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    (run, err)
}

/// Every value of every row of a table, as bits, in row order (part boundaries do not matter).
pub fn rows(run: &Path, table: &str) -> Vec<Vec<u64>> {
    let mut out = Vec::new();
    for b in tissue_ecs::output::read_table(&run.join(table)).unwrap() {
        for r in 0..b.num_rows() {
            let row = b
                .columns()
                .iter()
                .map(|c| {
                    let any = c.as_any();
                    if let Some(a) = any.downcast_ref::<arrow_array::Float64Array>() {
                        a.value(r).to_bits()
                    } else if let Some(a) = any.downcast_ref::<arrow_array::Int64Array>() {
                        a.value(r) as u64
                    } else if let Some(a) = any.downcast_ref::<arrow_array::Int32Array>() {
                        a.value(r) as u64
                    } else if let Some(a) = any.downcast_ref::<arrow_array::Float32Array>() {
                        u64::from(a.value(r).to_bits())
                    } else {
                        panic!("unexpected column type {:?}", c.data_type())
                    }
                })
                .collect();
            out.push(row);
        }
    }
    out
}
