//! What drawing or exporting a run can fail on.

use std::path::{Path, PathBuf};

use tissue_ecs_analysis::run::AnalyzeError;

/// A picture, a movie or a VTK export that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The run's tables are missing, unreadable, or lack what is drawn.
    #[error(transparent)]
    Run(#[from] AnalyzeError),
    /// A cell of a growing run whose rest length is unknown (its bonds' tensions cannot be
    /// given).
    #[error(transparent)]
    RestLength(#[from] tissue_ecs_analysis::run::UnknownRestLength),
    /// The frame cannot be drawn as asked: the run's directory, and why.
    #[error("{}: {why}", dir.display())]
    Unfit {
        /// The run directory.
        dir: PathBuf,
        /// Why not.
        why: Unfit,
    },
    /// A file or directory could not be written, or moved into place.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// An encoder (PNG, GIF, VTK XML, the `.pvd`'s XML) failed on a file.
    #[error("{}: {source}", path.display())]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// The encoder's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// ffmpeg, which writes the video formats, could not be started.
    #[error(
        "{}: cannot start ffmpeg ({source}); install it, or write a .gif, which needs nothing",
        path.display()
    )]
    NoFfmpeg {
        /// The movie asked for.
        path: PathBuf,
        /// Why it could not be started.
        #[source]
        source: std::io::Error,
    },
    /// ffmpeg stopped reading frames or failed: what it said.
    #[error("ffmpeg failed: {0}")]
    Ffmpeg(String),
}

/// Why a frame or a movie cannot be drawn as asked.
#[derive(Debug, thiserror::Error)]
pub enum Unfit {
    /// Lineage or generation colours asked of a run that does not grow.
    #[error(
        "lineage and generation colour a growing tissue: the run has no lineage table (its scene \
         has no growth)"
    )]
    NoLineage,
    /// A frame of a tissue that never changed has other cells than the run.
    #[error("frame at step {step} has {cells} cells, the run {run}")]
    CellCount {
        /// The frame's step.
        step: i64,
        /// Its cells.
        cells: usize,
        /// The run's cells.
        run: usize,
    },
    /// Trajectories, arrows or mobility with fewer than two cell samples.
    #[error(
        "trajectories, arrows and mobility need at least two cell samples up to step {step} \
         (found {found})"
    )]
    TooFewSamples {
        /// The frame's step.
        step: i64,
        /// The samples up to it.
        found: usize,
    },
    /// An image of this size cannot be made.
    #[error("cannot make a {0} x {0} image")]
    Size(u32),
    /// A movie file whose extension names no format.
    #[error(
        "{}: the movie's format comes from its extension: .gif (written here) or .mp4, .mkv, \
         .mov, .webm, .avi (through ffmpeg)",
        .0.display()
    )]
    Format(PathBuf),
    /// A GIF larger than its format allows.
    #[error("a GIF is at most 65535 pixels wide and high (this one is {0} x {1})")]
    GifSize(u32, u32),
    /// No frame in the range asked for.
    #[error("no frames between steps {from} and {to}")]
    NoFrames {
        /// The first step asked for (or "the first").
        from: String,
        /// The last (or "the last").
        to: String,
    },
}

impl RenderError {
    /// The [`RenderError::Io`] of an operation on `path`, for `map_err`.
    pub(crate) fn io(path: &Path) -> impl Fn(std::io::Error) -> Self + Copy + '_ {
        move |source| Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// The [`RenderError::Encode`] of an encoder's error on the file `path`, for `map_err`.
    pub(crate) fn encode<E: Into<Box<dyn std::error::Error + Send + Sync>>>(
        path: &Path,
    ) -> impl Fn(E) -> Self + Copy + '_ {
        move |e| Self::Encode {
            path: path.to_path_buf(),
            source: e.into(),
        }
    }
}

impl From<tissue_ecs_model::output::OutputError> for RenderError {
    fn from(e: tissue_ecs_model::output::OutputError) -> Self {
        Self::Run(e.into())
    }
}
