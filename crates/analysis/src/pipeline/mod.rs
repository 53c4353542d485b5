//! The analysis pipeline shared by in-run probes and `tissue-ecs analyze`.
//!
//! An [`Analyzer`] is fed samples in step order — cell centres, areas and shape indices
//! ([`Analyzer::push_cells`]) and whole bead configurations ([`Analyzer::push_frame`]) — and
//! writes its tables under one directory (by default `RUN_DIR/analysis/`) through the same
//! [`Tables`] writer the simulation uses. `tissue-ecs analyze` feeds it from a run's `cells` and
//! `frames` tables; the in-run `analysis` probe of a scene feeds it from the live world on its
//! trigger. Same samples, same numbers.
//!
//! Per-frame results (tissue rows, per-cell structure, contact graphs, P(S) per frame) are
//! written as the frames arrive; results over the whole window (MSD, D_eff, displacement
//! distributions, mobility, distributions over the window, the bonds of the last frame) at
//! [`Analyzer::finish`].

use std::path::PathBuf;

pub use super::config::{
    AnalysisConfig, PhaseRule, ProbeKind, RunInfo, Summary, TABLES, clear_tables, default_from,
    phase_of,
};
use super::contacts::T1Detector;
use super::distributions::Histogram;
use tissue_ecs_model::observe::cell_geometry;
use tissue_ecs_model::output::{OutputError, Tables};
use tissue_ecs_model::tissue::Beads;

mod frame;
pub mod track;
mod window;

/// Per-frame tissue row.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct FrameRow {
    step: i64,
    stage: i32,
    time: f64,
    phi: f64,
    phi_prime: f64,
    mean_s: f64,
    sigma_s: f64,
    mean_tension: f64,
    mean_z: Option<f64>,
    voronoi_s: Option<f64>,
    psi6: Option<f64>,
    psi6_global: Option<f64>,
    bulk_cells: i64,
    bulk_phi: Option<f64>,
    bulk_s: Option<f64>,
    bulk_z: Option<f64>,
}

/// Why analysis failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Writing a table failed.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The samples do not allow the analysis.
    #[error("{0}")]
    Samples(String),
}

/// Who the rings of a bead frame are: ring `a` is the cell `ids[a]`, with rest length `l0[a]`.
/// Ids ascend (the order of the `frames` and `cells` tables); in a fixed tissue ring `a` is
/// cell `a`.
#[derive(Clone, Copy, Debug)]
pub struct Roster<'a> {
    /// Cell id of each ring, ascending.
    pub ids: &'a [u32],
    /// Rest length of each ring's bonds.
    pub l0: &'a [f64],
}

impl Roster<'_> {
    /// Whether it names every ring of a frame of `rings` rings once, in ascending id order.
    fn check(&self, step: i64, rings: usize) -> Result<(), PipelineError> {
        if self.ids.len() != rings || self.l0.len() != rings {
            return Err(PipelineError::Samples(format!(
                "frame at step {step} has {rings} rings but {} ids and {} rest lengths",
                self.ids.len(),
                self.l0.len()
            )));
        }
        if let Some(w) = self.ids.windows(2).find(|w| w[1] <= w[0]) {
            return Err(PipelineError::Samples(format!(
                "frame at step {step}: cell ids out of order ({} before {})",
                w[0], w[1]
            )));
        }
        Ok(())
    }
}

/// The bead frame kept for the `bonds` table (the window's last).
#[derive(Debug)]
struct LastFrame {
    step: i64,
    beads: Beads,
    ids: Vec<u32>,
    l0: Vec<f64>,
}

/// The streaming analysis (see the module docs).
///
/// In a changing tissue the cells present differ from sample to sample: every per-cell row
/// carries the cell's id, the per-frame results are over the cells of that frame, and the MSD
/// and every statistic over lags run over the cells present at both ends of each lag
/// ([`msd`](super::msd)).
#[derive(Debug)]
pub struct Analyzer {
    config: AnalysisConfig,
    info: RunInfo,
    from: i64,
    tables: Tables,
    track: track::Track,
    areas: Vec<Vec<f64>>,
    shapes: Vec<Vec<f64>>,
    rows: Vec<FrameRow>,
    t1: T1Detector,
    t1_events_written: usize,
    stretch: Histogram,
    voronoi_s: Histogram,
    sides: Histogram,
    last: Option<LastFrame>,
}

const S_RANGE: (f64, f64, usize) = (3.4, 5.0, 80);

impl Analyzer {
    /// An analyzer writing into `dir` (its old tables, [`TABLES`], are removed; other tables
    /// there are kept) or nowhere (`None`).
    ///
    /// # Errors
    /// The directory cannot be cleared.
    pub fn new(
        config: AnalysisConfig,
        info: RunInfo,
        default_t0: i64,
        dir: Option<PathBuf>,
    ) -> Result<Self, PipelineError> {
        if let Some(d) = &dir {
            clear_tables(d)?;
        }
        let from = config.from.unwrap_or(default_t0);
        let persist = config.t1_persist;
        let l0 = info.l0.first().copied().unwrap_or(0.1);
        Ok(Self {
            config,
            info,
            from,
            tables: Tables::new(dir),
            track: track::Track::default(),
            areas: Vec::new(),
            shapes: Vec::new(),
            rows: Vec::new(),
            t1: T1Detector::new(persist),
            t1_events_written: 0,
            stretch: Histogram::new(-l0, 3.0 * l0, 100),
            voronoi_s: Histogram::new(S_RANGE.0, S_RANGE.1, S_RANGE.2),
            sides: Histogram::new(2.5, 12.5, 10),
            last: None,
        })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &AnalysisConfig {
        &self.config
    }

    /// The reference step t0 in use.
    #[must_use]
    pub fn from(&self) -> i64 {
        self.from
    }

    /// Whether a sample at `step` is inside the analysis window.
    #[must_use]
    pub fn in_window(&self, step: i64) -> bool {
        step >= self.from && self.config.to.is_none_or(|t| step <= t)
    }

    /// Feeds the cells of one sample: the ids (ascending) of the cells present, and their
    /// unwrapped centres, areas and shape indices in that order. Samples outside the window
    /// are ignored.
    ///
    /// # Errors
    /// A sample out of step order, ids out of order, or columns of different lengths.
    pub fn push_cells(
        &mut self,
        step: i64,
        ids: &[u32],
        centres: Vec<(f64, f64)>,
        areas: Vec<f64>,
        shapes: Vec<f64>,
    ) -> Result<(), PipelineError> {
        if !self.in_window(step) {
            return Ok(());
        }
        if let Some(&last) = self.track.steps.last()
            && step <= last
        {
            return Err(PipelineError::Samples(format!(
                "cell sample at step {step} after step {last}"
            )));
        }
        if centres.len() != ids.len() || areas.len() != ids.len() || shapes.len() != ids.len() {
            return Err(PipelineError::Samples(format!(
                "cell sample at step {step}: {} ids, {} centres, {} areas, {} shape indices",
                ids.len(),
                centres.len(),
                areas.len(),
                shapes.len()
            )));
        }
        if let Some(w) = ids.windows(2).find(|w| w[1] <= w[0]) {
            return Err(PipelineError::Samples(format!(
                "cell sample at step {step}: cell ids out of order ({} before {})",
                w[0], w[1]
            )));
        }
        self.track.push(step, ids, &centres);
        self.areas.push(areas);
        self.shapes.push(shapes);
        Ok(())
    }

    /// Feeds one bead configuration (unwrapped rings, named by `roster`). Frames outside the
    /// window are ignored.
    ///
    /// # Errors
    /// A roster that does not match the frame, a failed Voronoi tessellation, or a failed
    /// table write.
    pub fn push_frame(
        &mut self,
        step: i64,
        stage: i32,
        time: f64,
        beads: &Beads,
        roster: Roster<'_>,
    ) -> Result<(), PipelineError> {
        self.push(step, stage, time, beads, roster, false)
    }

    /// Feeds the live configuration as one sample of both kinds: its cells (as
    /// [`Self::push_cells`], from the same geometry the `cells` table is written from) and its
    /// bead frame (as [`Self::push_frame`]), computing the cell geometry once.
    ///
    /// # Errors
    /// As [`Self::push_cells`] and [`Self::push_frame`].
    pub fn push_sample(
        &mut self,
        step: i64,
        stage: i32,
        time: f64,
        beads: &Beads,
        roster: Roster<'_>,
    ) -> Result<(), PipelineError> {
        self.push(step, stage, time, beads, roster, true)
    }

    /// A bead frame in the window, with its cells as a cell sample too when `cells`.
    fn push(
        &mut self,
        step: i64,
        stage: i32,
        time: f64,
        beads: &Beads,
        roster: Roster<'_>,
        cells: bool,
    ) -> Result<(), PipelineError> {
        if !self.in_window(step) {
            return Ok(());
        }
        roster.check(step, beads.cells())?;
        let geo = cell_geometry(beads, roster.l0);
        if cells {
            self.push_cells(
                step,
                roster.ids,
                geo.iter().map(|g| g.centre).collect(),
                geo.iter().map(|g| g.area).collect(),
                geo.iter()
                    .map(|g| g.perimeter / g.area.abs().sqrt())
                    .collect(),
            )?;
        }
        self.push_frame_geometry(step, stage, time, beads, roster, &geo)
    }

    /// Computes the window results, writes every table and returns the summary.
    ///
    /// # Errors
    /// Fewer than three cell samples (with the window in the message), unequal sample spacing,
    /// or a failed write.
    pub fn finish(mut self) -> Result<Summary, PipelineError> {
        let mut summary = Summary {
            frames: self.track.len(),
            bead_frames: self.rows.len(),
            t0: self.track.steps.first().copied(),
            dir: self.tables.dir().map(PathBuf::from),
            ..Summary::default()
        };
        let mean = |f: fn(&FrameRow) -> Option<f64>, rows: &[FrameRow]| {
            let v: Vec<f64> = rows.iter().filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        summary.mean_shape_index = mean(|r| Some(r.mean_s), &self.rows);
        summary.area_fraction = mean(|r| Some(r.phi), &self.rows);
        summary.mean_z = mean(|r| r.mean_z, &self.rows);
        summary.psi6 = mean(|r| r.psi6, &self.rows);
        if self.config.wants(ProbeKind::Contacts) && !self.rows.is_empty() {
            summary.t1_events = Some(self.t1.events().len());
            // An empty events table is still a table: register it.
            self.tables
                .register("t1_events", frame::t1_columns(&[]).schema())?;
        }
        self.write_tissue()?;
        self.write_window_histograms()?;
        self.write_bonds()?;
        if self.track.len() >= 3 {
            self.write_dynamics(&mut summary)?;
        } else if self.config.wants(ProbeKind::Msd)
            || self.config.wants(ProbeKind::Diffusivity)
            || self.config.wants(ProbeKind::Mobility)
        {
            self.tables.finish()?;
            return Err(PipelineError::Samples(format!(
                "{} cell sample(s) at or after step {}{}; the MSD needs at least 3 (set the \
                 reference step t0 with --from, or analysis.from in the scene)",
                self.track.len(),
                self.from,
                self.config
                    .to
                    .map_or(String::new(), |t| format!(" up to step {t}"))
            )));
        }
        self.tables.finish()?;
        Ok(summary)
    }
}
