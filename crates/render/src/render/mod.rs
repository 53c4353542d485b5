//! `tissue-ecs render`: a PNG of one frame of a run, cells drawn as polygons coloured by a
//! per-cell or per-bond quantity, with a colour bar, and optionally the centre trajectories or
//! the displacement field as arrows.
//!
//! Cells are drawn wrapped into the box by their centre, with the periodic copies of any cell
//! that crosses an edge, so the picture is the box as the periodic tissue fills it. Text (the
//! colour bar's labels) uses the public-domain 8x8 bitmap font of [`font8x8`]: no system fonts.

mod colour;
mod draw;
mod movie;
mod values;

use std::path::{Path, PathBuf};

use tissue_ecs_analysis::run::{AnalyzeError, Lineage, for_each_frame_in, run_info};
use tissue_ecs_model::output;
use tissue_ecs_model::tissue::Beads;

pub use crate::error::{RenderError, Unfit};
use draw::draw;
use values::{Frame, read_track};

pub use colour::viridis;
pub use movie::{MovieOptions, MovieReport, movie};

/// What colours the cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ColorBy {
    /// Per bond: `|l - l0|`, the bonds drawn in colour over grey cells.
    Tension,
    /// Per cell: shape index `P / sqrt(A)`.
    Shape,
    /// Per cell: path length of the centre from `from` to the frame, over the sum over cells.
    Mobility,
    /// Per cell: coordination number.
    Z,
    /// Per cell, for a growing tissue: the first cell its lineage descends from, one colour
    /// each (from the `lineage` table).
    Lineage,
    /// Per cell, for a growing tissue: its generation, divisions since a first cell.
    Generation,
    /// Plain cells.
    None,
}

/// What to draw.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// The frame (`None`: the last).
    pub step: Option<i64>,
    /// The colouring.
    pub color: ColorBy,
    /// Image width in pixels (the height follows, with the colour bar).
    pub size: u32,
    /// Draw each centre's trajectory from `from` to the frame.
    pub trajectories: bool,
    /// Draw each centre's displacement from `from` to the frame as an arrow.
    pub arrows: bool,
    /// Start of the window of mobility, trajectories and arrows (`None`: the first sample).
    pub from: Option<i64>,
    /// Mark the rosettes (junctions of five or more cells, `analysis::rosettes`): their cells
    /// outlined and their points circled in red.
    pub rosettes: bool,
}

/// A frame as read: step, time, beads and the cell id of each ring.
type ReadFrame = (i64, f64, Beads, Vec<i32>);

/// Reads the frame at `step` (or the last) of a run.
fn read_frame(dir: &Path, step: Option<i64>) -> Result<ReadFrame, AnalyzeError> {
    let parts = output::table_parts(&dir.join("frames"))?;
    for part in parts.iter().rev() {
        let mut found: Option<ReadFrame> = None;
        for_each_frame_in::<AnalyzeError>(
            dir,
            std::slice::from_ref(part),
            step,
            step,
            |s, _, time, b, ids| {
                found = Some((s, time, b.clone(), ids.to_vec()));
                Ok(())
            },
        )?;
        if found.is_some() {
            return Ok(found.unwrap_or_default());
        }
    }
    Err(AnalyzeError::run_in(dir)(match step {
        Some(s) => format!("no frame at step {s} in frames/"),
        None => "no frames in frames/".into(),
    }))
}

/// Renders a frame of the run in `dir` into the PNG `out`; returns the step drawn.
///
/// # Errors
/// Missing run files, no such frame, or a failed write.
pub fn render(dir: &Path, opts: &RenderOptions, out: &Path) -> Result<i64, RenderError> {
    let (info, _) = run_info(dir)?;
    let (step, time, beads, ids) = read_frame(dir, opts.step)?;
    let track = read_track(dir, opts, Some(step))?;
    let lineage = Lineage::read(dir)?;
    let frame = Frame {
        step,
        time,
        beads: &beads,
        ids: &ids,
    };
    let pix = draw(&info, lineage.as_ref(), &frame, &track, opts, None, false).map_err(|why| {
        RenderError::Unfit {
            dir: dir.to_path_buf(),
            why,
        }
    })?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(RenderError::io(parent))?;
    }
    pix.save_png(out).map_err(RenderError::encode(out))?;
    Ok(step)
}

/// Default image path: `RUN_DIR/render/step-S-COLOR.png`.
#[must_use]
pub fn default_output(dir: &Path, step: Option<i64>, color: ColorBy) -> PathBuf {
    let name = format!("{color:?}").to_lowercase();
    dir.join("render").join(match step {
        Some(s) => format!("step-{s}-{name}.png"),
        None => format!("last-{name}.png"),
    })
}
