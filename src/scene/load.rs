//! Loading a scene: RON text parsed, `--set` edits applied, every field validated, and each
//! error placed at its line and column.

use std::fmt;
use std::path::{Path, PathBuf};

use super::validate::validate;
use super::{ParamSpec, Scene};
use crate::params::Params;
use crate::ronpath::{self, RonDoc, Segment};
use crate::shipped::{self, SceneSource, ShippedScene};

/// One problem found in a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldError {
    /// 1-based line of the value (or of its nearest spelled-out parent).
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// Field path, e.g. `cells.beads`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// No file of that name, and no shipped scene either.
    #[error(
        "{file}: no such scene file, and no shipped scene of that name (shipped: {shipped}; `tissue-ecs scenes` lists them)"
    )]
    NotFound {
        /// The name as given.
        file: PathBuf,
        /// The shipped scenes' names.
        shipped: String,
    },
    /// The file could not be read.
    #[error("{0}: cannot read scene: {1}")]
    Io(PathBuf, #[source] std::io::Error),
    /// A `--set` argument is malformed or does not apply.
    #[error("{file}: --set {arg}: {message}")]
    Set {
        /// The scene file.
        file: PathBuf,
        /// The argument as given.
        arg: String,
        /// What is wrong.
        message: String,
    },
    /// The text does not parse into a scene, or its values are invalid.
    #[error("{}", format_field_errors(file, errors))]
    Invalid {
        /// The scene file.
        file: PathBuf,
        /// Every problem found.
        errors: Vec<FieldError>,
    },
    /// The parameters make the explicit step unstable: the run would blow up.
    #[error(
        "{file}: {name} = {value:.4}: {note} (`tissue-ecs check`, or `Scene.check()` in Python, gives every derived quantity)"
    )]
    Unstable {
        /// The scene file.
        file: PathBuf,
        /// The stability ratio.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is refused.
        note: String,
    },
}

fn format_field_errors(file: &Path, errors: &[FieldError]) -> String {
    let mut s = String::new();
    for (k, e) in errors.iter().enumerate() {
        if k > 0 {
            s.push('\n');
        }
        s.push_str(&format!(
            "{}:{}:{}: field `{}`: {}",
            file.display(),
            e.line,
            e.column,
            e.field,
            e.message
        ));
    }
    s
}

/// A scene read from a file, with the text it was parsed from (after `--set`).
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// Where it came from.
    pub file: PathBuf,
    /// The RON text after applying `--set` edits.
    pub text: String,
    /// The `--set` arguments applied, in order.
    pub sets: Vec<String>,
    /// Directory that relative paths in the scene (`cells: FromRun(run: ...)`) are relative to:
    /// the scene file's directory, made absolute when possible (the current directory for a
    /// shipped scene).
    pub base_dir: PathBuf,
    /// The parsed scene.
    pub scene: Scene,
    /// Resolved tissue-wide parameters.
    pub params: Params,
}

fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}

impl LoadedScene {
    /// The refusal every front end applies before a run (a single scene, each run of a sweep or
    /// a boundary search, Python): an error when a stability ratio of the explicit step says
    /// the run would blow up, else the warnings, one line each.
    ///
    /// # Errors
    /// [`SceneError::Unstable`] naming the ratio.
    pub fn refuse_unstable(&self) -> Result<Vec<String>, SceneError> {
        use crate::params::{Severity, stability};
        let mut warnings = Vec::new();
        for r in stability(&self.params) {
            match r.severity {
                Severity::Ok => {}
                Severity::Warning => warnings.push(format!(
                    "{}: {} = {:.4}: {}",
                    self.file.display(),
                    r.name,
                    r.value,
                    r.note
                )),
                Severity::Error => {
                    return Err(SceneError::Unstable {
                        file: self.file.clone(),
                        name: r.name,
                        value: r.value,
                        note: r.note,
                    });
                }
            }
        }
        Ok(warnings)
    }

    /// Loads the scene a command-line argument names: the file if it exists, otherwise the
    /// shipped scene of that name (`passive_jamming`, `scenes/passive_jamming.ron`; see
    /// [`crate::shipped`]), whose relative paths resolve against the current directory. Returns
    /// the shipped scene used, if any.
    ///
    /// # Errors
    /// [`SceneError`]: neither a file nor a shipped scene, or an invalid scene.
    pub fn load(
        arg: &Path,
        sets: &[String],
    ) -> Result<(Self, Option<&'static ShippedScene>), SceneError> {
        match shipped::resolve(arg) {
            SceneSource::File(f) => Ok((Self::from_file(f, sets)?, None)),
            SceneSource::Shipped(s) => {
                let scene = Self::from_text(PathBuf::from(s.file_name()), s.text, sets)?;
                Ok((scene, Some(s)))
            }
            SceneSource::Missing(file) => Err(SceneError::NotFound {
                file,
                shipped: shipped::names(),
            }),
        }
    }

    /// Reads, edits (`--set path=value`), parses and validates a scene file.
    ///
    /// # Errors
    /// [`SceneError`] naming the file, the line and column, and the field.
    pub fn from_file(file: impl AsRef<Path>, sets: &[String]) -> Result<Self, SceneError> {
        let file = file.as_ref().to_path_buf();
        let text = std::fs::read_to_string(&file).map_err(|e| SceneError::Io(file.clone(), e))?;
        Self::from_text(file, &text, sets)
    }

    /// As [`Self::from_file`], for scene text already in memory (`file` names it in messages).
    ///
    /// # Errors
    /// [`SceneError`] naming the file, the line and column, and the field.
    pub fn from_text(file: PathBuf, text: &str, sets: &[String]) -> Result<Self, SceneError> {
        let mut text = text.to_string();
        for arg in sets {
            let set_err = |message: String| SceneError::Set {
                file: file.clone(),
                arg: arg.clone(),
                message,
            };
            let (path, value) = arg
                .split_once('=')
                .ok_or_else(|| set_err("expected path=value, e.g. params.k_adh=30".into()))?;
            let path = ronpath::parse_path(path).map_err(|e| set_err(e.to_string()))?;
            if value.trim().is_empty() {
                return Err(set_err("the value is empty".into()));
            }
            // A parameter set in one spelling replaces the scene's other spelling of it.
            if let Some(other) = other_spelling(&path) {
                text = ronpath::remove_field(&text, &other).map_err(|e| set_err(e.to_string()))?;
            }
            text = ronpath::set_path(&text, &path, value.trim())
                .map_err(|e| set_err(e.to_string()))?;
        }
        let invalid = |errors: Vec<FieldError>| SceneError::Invalid {
            file: file.clone(),
            errors,
        };
        let doc = RonDoc::parse(&text).map_err(|(at, message)| {
            let (line, column) = ronpath::line_col(&text, at);
            invalid(vec![FieldError {
                line,
                column,
                field: "(scene)".into(),
                message,
            }])
        })?;
        let scene: Scene = ron_options().from_str(&text).map_err(|e| {
            let (line, column) = (e.span.start.line, e.span.start.col);
            let offset = offset_of(&text, line, column);
            let mut path = doc.path_at(offset);
            let message = match &e.code {
                ron::Error::MissingStructField { field, .. } => {
                    path.push(Segment::Field((*field).to_string()));
                    format!("the required field `{field}` is missing")
                }
                ron::Error::IntegerOutOfBounds => {
                    "integer out of range (this field takes a non-negative integer)".to_string()
                }
                other => other.to_string(),
            };
            let path = ronpath::format_path(&path);
            invalid(vec![FieldError {
                line,
                column,
                field: if path.is_empty() {
                    "(scene)".into()
                } else {
                    path
                },
                message,
            }])
        })?;
        let (params, mut problems) = resolve_params(&scene.params);
        problems.extend(validate(&scene, &params));
        if !problems.is_empty() {
            let errors = problems
                .into_iter()
                .map(|(path, message)| {
                    let segs = ronpath::parse_path(&path).unwrap_or_default();
                    let (line, column) = doc.locate(&segs);
                    FieldError {
                        line,
                        column,
                        field: path,
                        message,
                    }
                })
                .collect();
            return Err(invalid(errors));
        }
        let parent = file.parent().unwrap_or(Path::new("."));
        let parent = if parent.as_os_str().is_empty() {
            Path::new(".")
        } else {
            parent
        };
        let base_dir = parent
            .canonicalize()
            .unwrap_or_else(|_| parent.to_path_buf());
        Ok(Self {
            base_dir,
            file,
            text,
            sets: sets.to_vec(),
            scene,
            params,
        })
    }
}

fn offset_of(text: &str, line: usize, column: usize) -> usize {
    let mut off = 0;
    for (k, l) in text.split_inclusive('\n').enumerate() {
        if k + 1 == line {
            return off
                + l.char_indices()
                    .nth(column.saturating_sub(1))
                    .map_or(l.len(), |(b, _)| b);
        }
        off += l.len();
    }
    text.len()
}

/// The parameters a scene may give dimensional or dimensionless, as (dimensional, dimensionless).
pub const SPELLINGS: [(&str, &str); 4] = [
    ("pressure", "p_tilde"),
    ("k_adh", "k_adh_tilde"),
    ("f_mot", "v0_tilde"),
    ("d_r", "d_r_tilde"),
];

/// For `params.X` where X has two spellings, the path of the other one.
fn other_spelling(path: &[Segment]) -> Option<Vec<Segment>> {
    let [Segment::Field(p), Segment::Field(x)] = path else {
        return None;
    };
    if p != "params" {
        return None;
    }
    let other = SPELLINGS.iter().find_map(|(d, t)| {
        if x == d {
            Some(*t)
        } else if x == t {
            Some(*d)
        } else {
            None
        }
    })?;
    Some(vec![
        Segment::Field("params".into()),
        Segment::Field(other.into()),
    ])
}

/// Resolves dimensional and dimensionless parameters; returns the problems as (path, message).
fn resolve_params(s: &ParamSpec) -> (Params, Vec<(String, String)>) {
    let d = Params::default();
    let mut problems = Vec::new();
    let k_s = s.k_s.unwrap_or(d.k_s);
    let l0 = s.l0.unwrap_or(d.l0);
    let drag = s.drag.unwrap_or(d.drag);
    // A dimensional value or its dimensionless form (converted by `from_tilde`), not both.
    let mut pick = |(dim, dim_name): (Option<f64>, &str),
                    (tilde, tilde_name): (Option<f64>, &str),
                    from_tilde: &dyn Fn(f64) -> f64,
                    default: f64| match (dim, tilde) {
        (Some(_), Some(_)) => {
            let message = format!("both params.{dim_name} and params.{tilde_name} are given");
            problems.push((
                format!("params.{tilde_name}"),
                message + "; give one of them",
            ));
            default
        }
        (Some(v), None) => v,
        (None, Some(t)) => from_tilde(t),
        (None, None) => default,
    };
    let pressure = pick(
        (s.pressure, "pressure"),
        (s.p_tilde, "p_tilde"),
        &|t| t * k_s,
        d.pressure,
    );
    let k_adh = pick(
        (s.k_adh, "k_adh"),
        (s.k_adh_tilde, "k_adh_tilde"),
        &|t| t * k_s,
        d.k_adh,
    );
    let f_mot = pick(
        (s.f_mot, "f_mot"),
        (s.v0_tilde, "v0_tilde"),
        &|t| t * k_s * l0,
        d.f_mot,
    );
    let d_r = pick(
        (s.d_r, "d_r"),
        (s.d_r_tilde, "d_r_tilde"),
        &|t| t * k_s / drag,
        d.d_r,
    );
    let p = Params {
        k_s,
        l0,
        pressure,
        k_adh,
        k_rep: s.k_rep.unwrap_or(d.k_rep),
        rc_adh: s.rc_adh.unwrap_or(d.rc_adh),
        rc_rep: s.rc_rep.unwrap_or(d.rc_rep),
        drag,
        f_mot,
        d_r,
        dt: s.dt.unwrap_or(d.dt),
    };
    (p, problems)
}

impl fmt::Display for LoadedScene {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())
    }
}
