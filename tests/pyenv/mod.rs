//! The Python interpreter the tests that read our output from Python use.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The interpreter with polars, pyarrow, pandas and matplotlib: `TISSUE_ECS_PYTHON`, else a venv under
/// `target/pyenv`, created or completed (pip install -r tools/requirements.txt) when
/// something is missing.
pub fn python() -> PathBuf {
    if let Ok(p) = std::env::var("TISSUE_ECS_PYTHON") {
        return p.into();
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let venv = root.join("target").join("pyenv");
    let py = venv.join("bin").join("python");
    let ready = py.exists()
        && Command::new(&py)
            .args(["-c", "import polars, pyarrow, pandas, matplotlib"])
            .status()
            .is_ok_and(|s| s.success());
    if !ready && !py.exists() {
        let ok = Command::new("python3")
            .arg("-m")
            .arg("venv")
            .arg(&venv)
            .status()
            .unwrap()
            .success();
        assert!(ok, "cannot create a venv at {}", venv.display());
    }
    if !ready {
        let ok = Command::new(&py)
            .args(["-m", "pip", "install", "-q", "-r"])
            .arg(root.join("tools").join("requirements.txt"))
            .status()
            .unwrap()
            .success();
        assert!(ok, "pip install -r tools/requirements.txt failed");
    }
    py
}
