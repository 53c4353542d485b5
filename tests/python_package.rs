//! The Python package (`python/`, `pyproject.toml`): builds and installs it into the test venv
//! with `pip install .` as a user would, then runs its pytest suite (`python/tests`: scenes,
//! runs against this binary, stepping in pieces, readers, errors, Ctrl-C).

mod pyenv;

use std::path::Path;
use std::process::Command;

#[test]
fn the_python_package_installs_and_passes_its_tests() {
    let py = pyenv::python();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let install = Command::new(&py)
        .args(["-m", "pip", "install", "-q", ".[test]"])
        .current_dir(root)
        .output()
        .unwrap();
    assert!(
        install.status.success(),
        "pip install . failed:\n{}{}",
        String::from_utf8_lossy(&install.stdout),
        String::from_utf8_lossy(&install.stderr)
    );
    let o = Command::new(&py)
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "python/tests",
        ])
        .current_dir(root)
        .env("TISSUE_ECS_BIN", env!("CARGO_BIN_EXE_tissue-ecs"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "pytest failed:\n{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The summary line, e.g. "14 passed in 7.1s", for the test log.
    eprintln!("python: {}", out.lines().last().unwrap_or_default());
}
