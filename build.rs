//! Builds the shipped scenes into the binary: every `scenes/*.ron` becomes an entry of
//! `tissue_ecs::shipped::SCENES` (src/shipped.rs), so a new scene file needs no code change.

use std::fmt::Write as _;

fn main() {
    println!("cargo::rerun-if-changed=scenes");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .expect("the scenes/ directory")
        .filter_map(Result::ok)
        .filter_map(|e| e.file_name().into_string().ok())
        .filter_map(|n| n.strip_suffix(".ron").map(str::to_string))
        .collect();
    names.sort();
    let mut code = String::from("&[\n");
    for n in &names {
        let path = dir.join(format!("{n}.ron"));
        println!("cargo::rerun-if-changed={}", path.display());
        let _ = writeln!(
            code,
            "    ShippedScene {{ name: {n:?}, text: include_str!({:?}) }},",
            path.display().to_string()
        );
    }
    code.push_str("]\n");
    let out =
        std::path::Path::new(&std::env::var("OUT_DIR").expect("OUT_DIR")).join("shipped_scenes.rs");
    std::fs::write(out, code).expect("write shipped_scenes.rs");
}
