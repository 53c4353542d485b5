//! The scenes shipped in `scenes/`, built into the binary (by `build.rs`), so that
//! `tissue-ecs scene passive_jamming` works from any directory and after `cargo install`.
//!
//! A file on disk always wins over a shipped scene of the same name: [`resolve`] says which one
//! a name stands for.

use std::path::{Path, PathBuf};

/// One scene of `scenes/`, as text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShippedScene {
    /// File name without `.ron`, e.g. `passive_jamming`.
    pub name: &'static str,
    /// The RON text, comments included.
    pub text: &'static str,
}

impl ShippedScene {
    /// The scene's one-line description: its first comment line.
    #[must_use]
    pub fn description(&self) -> &'static str {
        self.text
            .lines()
            .next()
            .and_then(|l| l.trim().strip_prefix("//"))
            .map_or("", str::trim)
    }

    /// The file name it was shipped as, e.g. `passive_jamming.ron`.
    #[must_use]
    pub fn file_name(&self) -> String {
        format!("{}.ron", self.name)
    }
}

/// Every shipped scene, sorted by name.
pub const SCENES: &[ShippedScene] = include!(concat!(env!("OUT_DIR"), "/shipped_scenes.rs"));

/// The shipped scene a name stands for: the name with or without `.ron`, with any directory in
/// front (`scenes/quickstart.ron`, `quickstart`).
#[must_use]
pub fn find(name: &str) -> Option<&'static ShippedScene> {
    let stem = Path::new(name).file_name()?.to_str()?;
    let stem = stem.strip_suffix(".ron").unwrap_or(stem);
    SCENES.iter().find(|s| s.name == stem)
}

/// What a scene argument names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SceneSource {
    /// A file that exists.
    File(PathBuf),
    /// No such file, but a shipped scene of that name.
    Shipped(&'static ShippedScene),
    /// Neither.
    Missing(PathBuf),
}

/// Resolves a scene argument: an existing file first, then a shipped scene of that name.
#[must_use]
pub fn resolve(arg: &Path) -> SceneSource {
    if arg.is_file() {
        return SceneSource::File(arg.to_path_buf());
    }
    match arg.to_str().and_then(find) {
        Some(s) => SceneSource::Shipped(s),
        None => SceneSource::Missing(arg.to_path_buf()),
    }
}

/// The names of the shipped scenes, comma-separated (for error messages).
#[must_use]
pub fn names() -> String {
    SCENES.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scene_file_is_shipped_with_a_description() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
        let mut files: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.unwrap().file_name().into_string().ok())
            .filter(|n| n.ends_with(".ron"))
            .collect();
        files.sort();
        let shipped: Vec<String> = SCENES.iter().map(ShippedScene::file_name).collect();
        assert_eq!(files, shipped);
        for s in SCENES {
            let d = s.description();
            assert!(
                !d.is_empty() && d.len() <= 100,
                "{}: the first line should be a one-line comment: {d:?}",
                s.name
            );
        }
    }

    #[test]
    fn names_resolve_with_or_without_extension_and_directory() {
        for arg in [
            "quickstart",
            "quickstart.ron",
            "scenes/quickstart.ron",
            "/x/y/quickstart",
        ] {
            assert_eq!(find(arg).map(|s| s.name), Some("quickstart"), "{arg}");
        }
        assert!(find("no_such_scene").is_none());
        assert!(matches!(
            resolve(Path::new("/nonexistent/quickstart.ron")),
            SceneSource::Shipped(_)
        ));
        assert!(matches!(
            resolve(Path::new("/nonexistent/nothing.ron")),
            SceneSource::Missing(_)
        ));
    }

    /// A shipped scene's relative paths (`FromRun`) resolve against the current directory.
    #[test]
    fn a_shipped_scene_resolves_paths_against_the_current_directory() {
        let (scene, shipped) =
            crate::scene::LoadedScene::load(Path::new("no/such/dir/quickstart.ron"), &[]).unwrap();
        assert_eq!(shipped.map(|s| s.name), Some("quickstart"));
        let cwd = std::env::current_dir().unwrap().canonicalize().unwrap();
        assert_eq!(scene.base_dir, cwd);
        assert_eq!(scene.file, Path::new("quickstart.ron"));
    }
}
