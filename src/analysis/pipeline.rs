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

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::contacts::{T1Detector, T1Event, contact_pairs, coordination_from_pairs};
use super::distributions::{Histogram, exponential_tail, fit_k_gamma};
use super::msd;
use super::voronoi::{bounded_voronoi, hexatic_order, periodic_voronoi};
use crate::geometry;
use crate::observe::{cell_geometry, tissue_observables};
use crate::output::{Columns, OutputError, Tables};
use crate::tissue::Beads;

/// The analyses a user can ask for (all by default).
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum ProbeKind {
    /// MSD and alpha2 from t0 and averaged over origins (`analysis/msd`).
    Msd,
    /// D_eff, MSD exponent, phase, dt*, per-cell D_a (`diffusivity`, `cell_diffusivity`).
    Diffusivity,
    /// P(dx) at dt*, raw and scaled, with fits (`displacements`, `displacement_fit`).
    Displacements,
    /// Shape index and area statistics, P(S) per frame and over the window.
    Shape,
    /// Area fraction phi and phi'.
    Packing,
    /// Bond tensions: per bond (last frame), per cell, distribution of l - l0.
    Tension,
    /// Coordination number, contact graph per frame, T1 events.
    Contacts,
    /// Periodic Voronoi tessellation of the centres: sides, Voronoi shape index.
    Voronoi,
    /// psi6 per cell from Voronoi neighbours; mean modulus and global order.
    Hexatic,
    /// Path length per cell normalised by the sum over cells, displacement field.
    Mobility,
    /// Junctions of three, four, five or more cells (rosettes, Fig. S9) per frame.
    Rosettes,
}

impl ProbeKind {
    /// Every analysis.
    pub const ALL: [ProbeKind; 11] = [
        ProbeKind::Msd,
        ProbeKind::Diffusivity,
        ProbeKind::Displacements,
        ProbeKind::Shape,
        ProbeKind::Packing,
        ProbeKind::Tension,
        ProbeKind::Contacts,
        ProbeKind::Voronoi,
        ProbeKind::Hexatic,
        ProbeKind::Mobility,
        ProbeKind::Rosettes,
    ];
}

/// The tables the analysis writes under `analysis/`: an analysis replaces these and leaves any
/// other table there (a user's probe's, `analysis/NAME`) alone.
pub const TABLES: [&str; 16] = [
    "bonds",
    "cell_diffusivity",
    "cell_structure",
    "contacts",
    "diffusivity",
    "displacement_fit",
    "displacements",
    "histograms",
    "junctions",
    "mobility",
    "msd",
    "rosettes",
    "shape",
    "shape_histograms",
    "t1_events",
    "tissue",
];

/// Removes the analysis's own tables ([`TABLES`]) from `dir`.
///
/// # Errors
/// A table directory cannot be removed.
pub fn clear_tables(dir: &Path) -> Result<(), crate::output::OutputError> {
    for t in TABLES {
        crate::output::remove_dir(&dir.join(t))?;
    }
    Ok(())
}

/// `fluid` above the threshold, else `solid` (the paper's rule, Fig. 3).
#[must_use]
pub fn phase_of(d_eff: f64, threshold: f64) -> &'static str {
    if d_eff > threshold { "fluid" } else { "solid" }
}

/// The D_eff estimate that decides the phase (`docs/model.md` 6.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum PhaseRule {
    /// The paper's estimator (`d_eff_paper`: the slope of the MSD from t0 over lags of 5e6 to
    /// 1e7 iterations, over 4 D0) where the run reaches that far, else the ratio.
    #[default]
    Paper,
    /// `MSD(dt) / (4 D0 dt)` of the time-origin-averaged MSD over the fit window (`d_eff`).
    Ratio,
    /// The time-origin-averaged MSD's slope over the fit window / (4 D0) (`d_eff_slope`).
    Slope,
}

impl PhaseRule {
    /// The rule's name as written in the tables.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Ratio => "ratio",
            Self::Slope => "slope",
        }
    }

    /// The estimate the rule picks and the name of the estimator it came from: the paper's
    /// falls back to the ratio where the run is too short for its window.
    #[must_use]
    pub fn pick(
        self,
        paper: Option<f64>,
        ratio: Option<f64>,
        slope: Option<f64>,
    ) -> (Option<f64>, &'static str) {
        match self {
            Self::Paper if paper.is_some() => (paper, "paper"),
            Self::Paper | Self::Ratio => (ratio, "ratio"),
            Self::Slope => (slope, "slope"),
        }
    }

    /// The rule of a name written by [`PhaseRule::name`] (older tables: `ratio`).
    #[must_use]
    pub fn from_name(name: &str) -> Self {
        match name {
            "paper" => Self::Paper,
            "slope" => Self::Slope,
            _ => Self::Ratio,
        }
    }
}

/// What to analyse and how; the `analysis` section of a scene and the flags of `analyze`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisConfig {
    /// When the in-run probe samples (scenes only; default: the frames trigger). Ignored by
    /// `tissue-ecs analyze`, which uses the samples the run wrote.
    pub trigger: Option<crate::trigger::Trigger>,
    /// First step used, the reference t0 (`None`: [`default_from`]).
    pub from: Option<i64>,
    /// Last step used.
    pub to: Option<i64>,
    /// Analyses to run; empty means all.
    pub probes: Vec<ProbeKind>,
    /// D_eff above which the tissue is called fluid (the paper: 0.001).
    pub fluid_threshold: f64,
    /// Which D_eff estimate the phase rule uses (default the paper's estimator where the run is
    /// long enough for it, else the ratio).
    pub phase_rule: PhaseRule,
    /// Frames a contact change must persist to count for T1 events.
    pub t1_persist: usize,
    /// Lag of the displacement distributions in steps (`None`: dt*, the alpha2 peak).
    pub displacement_lag: Option<i64>,
    /// With rigid walls, a cell is in the bulk when none of its beads is closer than this to a
    /// wall (`None`: rc_rep, the distance at which a wall holds a bead still).
    pub bulk_margin: Option<f64>,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        Self {
            trigger: None,
            from: None,
            to: None,
            probes: Vec::new(),
            fluid_threshold: 0.001,
            phase_rule: PhaseRule::Paper,
            t1_persist: 3,
            displacement_lag: None,
            bulk_margin: None,
        }
    }
}

impl AnalysisConfig {
    /// Whether analysis `k` runs.
    #[must_use]
    pub fn wants(&self, k: ProbeKind) -> bool {
        self.probes.is_empty() || self.probes.contains(&k)
    }
}

/// The default t0: 1e5 steps into the last active stage when that stage is longer than 2e5
/// steps, else its first step; the first step of the run without an active stage.
/// `stages` are `(active, first_step, steps)`.
#[must_use]
pub fn default_from(stages: &[(bool, i64, i64)]) -> i64 {
    match stages.iter().rev().find(|s| s.0) {
        Some(&(_, first, steps)) if steps > 200_000 => first + 100_000,
        Some(&(_, first, _)) => first,
        None => 0,
    }
}

/// What the analyses need to know about the run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunInfo {
    /// Time step.
    pub dt: f64,
    /// Free diffusivity `D0 = v0^2 / (2 D_r)` (the normalisation of D_eff).
    pub d0: f64,
    /// Box side.
    pub side: f64,
    /// Adhesion cut-off (contacts).
    pub rc_adh: f64,
    /// Repulsion cut-off (phi').
    pub rc_rep: f64,
    /// Rest length of every cell's bonds.
    pub l0: Vec<f64>,
    /// Rigid walls (else periodic).
    pub rigid: bool,
}

/// What the analysis found, printed at the end.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    /// Effective diffusivity, the ratio estimator.
    pub d_eff: Option<f64>,
    /// Effective diffusivity, the paper's estimator (`None` for runs too short for it).
    pub d_eff_paper: Option<f64>,
    /// The estimator that decided the phase (`paper`, `ratio` or `slope`).
    pub phase_estimator: Option<&'static str>,
    /// MSD exponent.
    pub beta: Option<f64>,
    /// `fluid` or `solid`.
    pub phase: Option<&'static str>,
    /// Lag of the alpha2 peak, in steps.
    pub dt_star: Option<i64>,
    /// Cell samples analysed.
    pub frames: usize,
    /// Bead frames analysed.
    pub bead_frames: usize,
    /// Reference step t0.
    pub t0: Option<i64>,
    /// Time-mean over the bead frames of the mean shape index.
    pub mean_shape_index: Option<f64>,
    /// Time-mean area fraction.
    pub area_fraction: Option<f64>,
    /// Time-mean coordination number.
    pub mean_z: Option<f64>,
    /// k of the k-gamma fit of the normalised cell areas.
    pub k_gamma: Option<f64>,
    /// T1 events found.
    pub t1_events: Option<usize>,
    /// Time-mean of the mean |psi6|.
    pub psi6: Option<f64>,
    /// Where the tables went.
    pub dir: Option<PathBuf>,
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or("n/a".to_string(), |v| {
        if (1e-3..1e4).contains(&v.abs()) {
            format!("{v:.4}")
        } else {
            format!("{v:.3e}")
        }
    })
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} cell samples and {} bead frames from step {}: D_eff {} (ratio), {} (paper's \
             slope), MSD exponent {}, phase {} (by the {}), alpha2 peak at {} steps",
            self.frames,
            self.bead_frames,
            self.t0.unwrap_or(0),
            fmt_opt(self.d_eff),
            self.d_eff_paper
                .map_or("n/a, run too short".to_string(), |v| fmt_opt(Some(v))),
            self.beta.map_or("n/a".to_string(), |v| format!("{v:.3}")),
            self.phase.unwrap_or("n/a"),
            self.phase_estimator.unwrap_or("n/a"),
            self.dt_star.map_or("n/a".to_string(), |v| v.to_string()),
        )?;
        write!(
            f,
            "  mean shape index {}, area fraction {}, mean Z {}, T1 events {}, mean |psi6| {}, \
             k-gamma k of A/<A> {}",
            fmt_opt(self.mean_shape_index),
            fmt_opt(self.area_fraction),
            fmt_opt(self.mean_z),
            self.t1_events.map_or("n/a".to_string(), |v| v.to_string()),
            fmt_opt(self.psi6),
            fmt_opt(self.k_gamma),
        )?;
        if let Some(d) = &self.dir {
            write!(f, "\ntables: {}", d.display())?;
        }
        Ok(())
    }
}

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

/// The streaming analysis (see the module docs).
#[derive(Debug)]
pub struct Analyzer {
    config: AnalysisConfig,
    info: RunInfo,
    from: i64,
    tables: Tables,
    steps: Vec<i64>,
    centres: Vec<Vec<(f64, f64)>>,
    areas: Vec<Vec<f64>>,
    shapes: Vec<Vec<f64>>,
    rows: Vec<FrameRow>,
    t1: T1Detector,
    t1_events_written: usize,
    stretch: Histogram,
    voronoi_s: Histogram,
    sides: Histogram,
    last: Option<(i64, i32, f64, Beads)>,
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
            steps: Vec::new(),
            centres: Vec::new(),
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

    /// Feeds the cells of one sample: unwrapped centres, areas and shape indices, in cell order.
    /// Samples outside the window are ignored.
    ///
    /// # Errors
    /// A sample with a different number of cells, or out of step order.
    pub fn push_cells(
        &mut self,
        step: i64,
        centres: Vec<(f64, f64)>,
        areas: Vec<f64>,
        shapes: Vec<f64>,
    ) -> Result<(), PipelineError> {
        if !self.in_window(step) {
            return Ok(());
        }
        if let Some(&last) = self.steps.last()
            && step <= last
        {
            return Err(PipelineError::Samples(format!(
                "cell sample at step {step} after step {last}"
            )));
        }
        if let Some(first) = self.centres.first()
            && first.len() != centres.len()
        {
            return Err(PipelineError::Samples(format!(
                "cell sample at step {step} has {} cells, the first has {}",
                centres.len(),
                first.len()
            )));
        }
        self.steps.push(step);
        self.centres.push(centres);
        self.areas.push(areas);
        self.shapes.push(shapes);
        Ok(())
    }

    /// Feeds one bead configuration (unwrapped rings, cells in order). Frames outside the
    /// window are ignored.
    ///
    /// # Errors
    /// A frame whose cells do not match the run, a failed Voronoi tessellation, or a failed
    /// table write.
    pub fn push_frame(
        &mut self,
        step: i64,
        stage: i32,
        time: f64,
        beads: &Beads,
    ) -> Result<(), PipelineError> {
        if !self.in_window(step) {
            return Ok(());
        }
        let n = beads.cells();
        if n != self.info.l0.len() {
            return Err(PipelineError::Samples(format!(
                "frame at step {step} has {n} cells, the run has {}",
                self.info.l0.len()
            )));
        }
        let geo = cell_geometry(beads, &self.info.l0);
        self.push_frame_geometry(step, stage, time, beads, &geo)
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
    ) -> Result<(), PipelineError> {
        if !self.in_window(step) {
            return Ok(());
        }
        if beads.cells() != self.info.l0.len() {
            return self.push_frame(step, stage, time, beads);
        }
        let geo = cell_geometry(beads, &self.info.l0);
        self.push_cells(
            step,
            geo.iter().map(|g| g.centre).collect(),
            geo.iter().map(|g| g.area).collect(),
            geo.iter()
                .map(|g| g.perimeter / g.area.abs().sqrt())
                .collect(),
        )?;
        self.push_frame_geometry(step, stage, time, beads, &geo)
    }

    /// The frame's junctions (`analysis::rosettes`): counts by size into `rosettes`, and every
    /// junction of four or more cells into `junctions`.
    fn write_rosettes(&mut self, step: i64, beads: &Beads) -> Result<(), PipelineError> {
        let side = self.info.side;
        let search = crate::geometry::search_side(side, self.info.rigid, self.info.rc_adh);
        let found = super::rosettes::junctions(beads, search, self.info.rc_adh);
        let count = |k: usize| found.iter().filter(|j| j.cells.len() == k).count() as i32;
        let rosettes = found.iter().filter(|j| j.is_rosette()).count() as i32;
        let largest = found.iter().map(|j| j.cells.len()).max().unwrap_or(0) as i32;
        self.tables.write(
            "rosettes",
            Columns::new()
                .i64("step", [step])
                .i32("junctions_3", [count(3)])
                .i32("junctions_4", [count(4)])
                .i32("rosettes", [rosettes])
                .i32("largest", [largest]),
        )?;
        let big: Vec<&super::rosettes::Junction> =
            found.iter().filter(|j| j.cells.len() >= 4).collect();
        let wrap = |v: f64| {
            if self.info.rigid {
                v
            } else {
                v.rem_euclid(side)
            }
        };
        self.tables.write(
            "junctions",
            Columns::new()
                .i64("step", big.iter().map(|_| step))
                .f64("x", big.iter().map(|j| wrap(j.x)))
                .f64("y", big.iter().map(|j| wrap(j.y)))
                .i32("cells", big.iter().map(|j| j.cells.len() as i32))
                .str(
                    "members",
                    big.iter().map(|j| {
                        j.cells
                            .iter()
                            .map(u32::to_string)
                            .collect::<Vec<_>>()
                            .join(",")
                    }),
                ),
        )?;
        Ok(())
    }

    fn push_frame_geometry(
        &mut self,
        step: i64,
        stage: i32,
        time: f64,
        beads: &Beads,
        geo: &[crate::observe::CellGeometry],
    ) -> Result<(), PipelineError> {
        let n = beads.cells();
        let side = self.info.side;
        let o = tissue_observables(geo, beads.len(), side);
        let s: Vec<f64> = geo
            .iter()
            .map(|g| g.perimeter / g.area.abs().sqrt())
            .collect();
        let var = s
            .iter()
            .map(|v| (v - o.mean_shape_index).powi(2))
            .sum::<f64>()
            / n as f64;
        let mut row = FrameRow {
            step,
            stage,
            time,
            phi: o.area_fraction,
            phi_prime: o.area_fraction
                + beads.len() as f64 * std::f64::consts::PI * self.info.rc_rep.powi(2)
                    / (8.0 * side * side),
            mean_s: o.mean_shape_index,
            sigma_s: var.sqrt(),
            mean_tension: o.mean_tension,
            ..FrameRow::default()
        };
        let c = self.config.clone();
        let mut z: Option<Vec<u32>> = None;
        if c.wants(ProbeKind::Contacts) {
            let search = crate::geometry::search_side(side, self.info.rigid, self.info.rc_adh);
            let pairs = contact_pairs(beads, search, self.info.rc_adh);
            let zz = coordination_from_pairs(&pairs, n);
            row.mean_z = Some(zz.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64);
            z = Some(zz);
            self.t1.push(step, &pairs);
            self.tables.write(
                "contacts",
                Columns::new()
                    .i64("step", pairs.iter().map(|_| step))
                    .i32("cell_a", pairs.iter().map(|p| p.0 as i32))
                    .i32("cell_b", pairs.iter().map(|p| p.1 as i32)),
            )?;
            self.write_new_t1_events()?;
        }
        if c.wants(ProbeKind::Rosettes) {
            self.write_rosettes(step, beads)?;
        }
        let mut vor = None;
        if c.wants(ProbeKind::Voronoi) || c.wants(ProbeKind::Hexatic) || c.wants(ProbeKind::Packing)
        {
            let centres: Vec<(f64, f64)> = geo.iter().map(|g| g.centre).collect();
            let cells = if self.info.rigid {
                bounded_voronoi(&centres, side)
            } else {
                periodic_voronoi(&centres, side, side)
            }
            .map_err(|e| PipelineError::Samples(format!("step {step}: Voronoi: {e}")))?;
            let mean_s = cells.iter().map(|v| v.shape_index()).sum::<f64>() / n as f64;
            for v in &cells {
                self.voronoi_s.add(v.shape_index());
                self.sides.add(f64::from(v.sides));
            }
            row.voronoi_s = Some(mean_s);
            if c.wants(ProbeKind::Hexatic) {
                let (m, g) = hexatic_order(&cells);
                row.psi6 = Some(m);
                row.psi6_global = Some(g);
            }
            vor = Some(cells);
        }
        let want_tension = c.wants(ProbeKind::Tension);
        if want_tension {
            for a in 0..n {
                let (x, y) = beads.ring(a);
                let l0 = self.info.l0[a];
                geometry::bond_lengths(x, y).for_each(|l| self.stretch.add(l - l0));
            }
        }
        // Mean |l - l0| over the cell's bonds.
        let cell_tension: Vec<f64> = (0..n)
            .map(|a| geo[a].tension_sum / beads.layout().range(a).len() as f64)
            .collect();
        // Bulk cells: with walls, those with no bead within the margin of a wall; all otherwise.
        let margin = c.bulk_margin.unwrap_or(self.info.rc_rep);
        let bulk: Vec<bool> = (0..n)
            .map(|a| {
                !self.info.rigid || {
                    let (x, y) = beads.ring(a);
                    x.iter()
                        .zip(y)
                        .all(|(&x, &y)| crate::geometry::wall_distance(x, y, side) >= margin)
                }
            })
            .collect();
        let nb = bulk.iter().filter(|&&b| b).count();
        row.bulk_cells = nb as i64;
        if nb > 0 {
            let over_bulk =
                |f: &dyn Fn(usize) -> f64| (0..n).filter(|&a| bulk[a]).map(f).sum::<f64>();
            row.bulk_s = Some(over_bulk(&|a| s[a]) / nb as f64);
            row.bulk_z = z
                .as_ref()
                .map(|z| over_bulk(&|a| f64::from(z[a])) / nb as f64);
            if c.wants(ProbeKind::Packing) {
                row.bulk_phi = vor
                    .as_ref()
                    .map(|v| over_bulk(&|a| geo[a].area) / over_bulk(&|a| v[a].area));
            }
        }
        if !(c.wants(ProbeKind::Voronoi) || c.wants(ProbeKind::Hexatic)) {
            vor = None;
        }
        if c.wants(ProbeKind::Shape) {
            let h = {
                let mut h = Histogram::new(S_RANGE.0, S_RANGE.1, S_RANGE.2);
                s.iter().for_each(|&v| h.add(v));
                h
            };
            let edges = h.edges();
            self.tables.write(
                "shape_histograms",
                Columns::new()
                    .i64("step", edges.iter().map(|_| step))
                    .f64("low", edges.iter().map(|e| e.0))
                    .f64("high", edges.iter().map(|e| e.1))
                    .f64("density", h.density()),
            )?;
        }
        self.tables.write(
            "cell_structure",
            Columns::new()
                .i64("step", (0..n).map(|_| step))
                .i32("cell", 0..n as i32)
                .f64("area", geo.iter().map(|g| g.area))
                .f64("perimeter", geo.iter().map(|g| g.perimeter))
                .f64("shape_index", s.iter().copied())
                .opt_f64(
                    "tension",
                    cell_tension.iter().map(|&t| want_tension.then_some(t)),
                )
                .opt_i32("z", (0..n).map(|a| z.as_ref().map(|z| z[a] as i32)))
                .opt_i32(
                    "voronoi_sides",
                    (0..n).map(|a| vor.as_ref().map(|v| v[a].sides as i32)),
                )
                .opt_f64(
                    "voronoi_area",
                    (0..n).map(|a| vor.as_ref().map(|v| v[a].area)),
                )
                .opt_f64(
                    "voronoi_shape_index",
                    (0..n).map(|a| vor.as_ref().map(|v| v[a].shape_index())),
                )
                .opt_f64("psi6_re", (0..n).map(|a| vor.as_ref().map(|v| v[a].psi6.0)))
                .opt_f64("psi6_im", (0..n).map(|a| vor.as_ref().map(|v| v[a].psi6.1)))
                .bool("bulk", bulk.clone()),
        )?;
        self.rows.push(row);
        if want_tension {
            self.last = Some((step, stage, time, beads.clone()));
        }
        Ok(())
    }

    fn write_new_t1_events(&mut self) -> Result<(), PipelineError> {
        let new = &self.t1.events()[self.t1_events_written..];
        if new.is_empty() {
            return Ok(());
        }
        let cols = t1_columns(new);
        self.t1_events_written += new.len();
        self.tables.write("t1_events", cols)?;
        Ok(())
    }

    /// Computes the window results, writes every table and returns the summary.
    ///
    /// # Errors
    /// Fewer than three cell samples (with the window in the message), unequal sample spacing,
    /// or a failed write.
    pub fn finish(mut self) -> Result<Summary, PipelineError> {
        let mut summary = Summary {
            frames: self.steps.len(),
            bead_frames: self.rows.len(),
            t0: self.steps.first().copied(),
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
                .register("t1_events", t1_columns(&[]).schema())?;
        }
        self.write_tissue()?;
        self.write_window_histograms()?;
        self.write_bonds()?;
        if self.steps.len() >= 3 {
            self.write_dynamics(&mut summary)?;
        } else if self.config.wants(ProbeKind::Msd)
            || self.config.wants(ProbeKind::Diffusivity)
            || self.config.wants(ProbeKind::Mobility)
        {
            self.tables.finish()?;
            return Err(PipelineError::Samples(format!(
                "{} cell sample(s) at or after step {}{}; the MSD needs at least 3 (set the \
                 reference step t0 with --from, or analysis.from in the scene)",
                self.steps.len(),
                self.from,
                self.config
                    .to
                    .map_or(String::new(), |t| format!(" up to step {t}"))
            )));
        }
        self.tables.finish()?;
        Ok(summary)
    }

    fn write_tissue(&mut self) -> Result<(), PipelineError> {
        if self.rows.is_empty() {
            return Ok(());
        }
        let r = &self.rows;
        self.tables.write(
            "tissue",
            Columns::new()
                .i64("step", r.iter().map(|r| r.step))
                .i32("stage", r.iter().map(|r| r.stage))
                .f64("time", r.iter().map(|r| r.time))
                .f64("area_fraction", r.iter().map(|r| r.phi))
                .f64("area_fraction_prime", r.iter().map(|r| r.phi_prime))
                .f64("mean_shape_index", r.iter().map(|r| r.mean_s))
                .f64("sigma_shape_index", r.iter().map(|r| r.sigma_s))
                .f64("mean_tension", r.iter().map(|r| r.mean_tension))
                .opt_f64("mean_z", r.iter().map(|r| r.mean_z))
                .opt_f64("mean_voronoi_shape_index", r.iter().map(|r| r.voronoi_s))
                .opt_f64("mean_psi6_modulus", r.iter().map(|r| r.psi6))
                .opt_f64("psi6_global", r.iter().map(|r| r.psi6_global))
                .i64("bulk_cells", r.iter().map(|r| r.bulk_cells))
                .opt_f64("bulk_area_fraction", r.iter().map(|r| r.bulk_phi))
                .opt_f64("bulk_mean_shape_index", r.iter().map(|r| r.bulk_s))
                .opt_f64("bulk_mean_z", r.iter().map(|r| r.bulk_z)),
        )?;
        Ok(())
    }

    fn append_histogram(&mut self, name: &str, h: &Histogram) -> Result<(), PipelineError> {
        let edges = h.edges();
        let cols = Columns::new()
            .str("quantity", std::iter::repeat_n(name, edges.len()))
            .f64("low", edges.iter().map(|e| e.0))
            .f64("high", edges.iter().map(|e| e.1))
            .f64("density", h.density());
        self.tables.write("histograms", cols)?;
        Ok(())
    }

    fn write_window_histograms(&mut self) -> Result<(), PipelineError> {
        if self.config.wants(ProbeKind::Tension) && self.stretch.total() > 0 {
            let h = self.stretch.clone();
            self.append_histogram("bond_stretch", &h)?;
        }
        if self.voronoi_s.total() > 0 {
            let (a, b) = (self.voronoi_s.clone(), self.sides.clone());
            self.append_histogram("voronoi_shape_index", &a)?;
            self.append_histogram("voronoi_sides", &b)?;
        }
        Ok(())
    }

    fn write_bonds(&mut self) -> Result<(), PipelineError> {
        let Some((step, _, _, beads)) = self.last.take() else {
            return Ok(());
        };
        let (mut cell, mut bond, mut len, mut l0s) = (vec![], vec![], vec![], vec![]);
        for a in 0..beads.cells() {
            let (x, y) = beads.ring(a);
            for (i, l) in geometry::bond_lengths(x, y).enumerate() {
                cell.push(a as i32);
                bond.push(i as i32);
                len.push(l);
                l0s.push(self.info.l0[a]);
            }
        }
        self.tables.write(
            "bonds",
            Columns::new()
                .i64("step", cell.iter().map(|_| step))
                .i32("cell", cell.iter().copied())
                .i32("bond", bond.iter().copied())
                .f64("length", len.iter().copied())
                .f64("stretch", len.iter().zip(&l0s).map(|(l, l0)| l - l0))
                .f64(
                    "tension",
                    len.iter().zip(&l0s).map(|(l, l0)| (l - l0).abs()),
                ),
        )?;
        Ok(())
    }

    #[allow(clippy::too_many_lines)]
    fn write_dynamics(&mut self, summary: &mut Summary) -> Result<(), PipelineError> {
        let spacing = self.steps[1] - self.steps[0];
        if let Some(w) = self.steps.windows(2).find(|w| w[1] - w[0] != spacing) {
            return Err(PipelineError::Samples(format!(
                "cell samples are not equally spaced ({} to {} after a spacing of {spacing})",
                w[0], w[1]
            )));
        }
        let (dt, d0) = (self.info.dt, self.info.d0);
        let dt_frame = spacing as f64 * dt;
        let track = &self.centres;
        let single = msd::from_reference(track, 0);
        let averaged = msd::time_averaged(track, 0);
        let dt_star = msd::alpha2_peak(&single).map(|k| k as i64 * spacing);
        summary.dt_star = dt_star;
        if self.config.wants(ProbeKind::Msd) {
            self.tables.write(
                "msd",
                Columns::new()
                    .i64("lag_steps", averaged.iter().map(|s| s.lag as i64 * spacing))
                    .f64("lag_time", averaged.iter().map(|s| s.lag as f64 * dt_frame))
                    .f64("msd_t0", single.iter().map(|s| s.msd))
                    .f64("alpha2_t0", single.iter().map(|s| s.alpha2))
                    .f64("msd", averaged.iter().map(|s| s.msd))
                    .f64("alpha2", averaged.iter().map(|s| s.alpha2))
                    .i64("samples", averaged.iter().map(|s| s.samples as i64)),
            )?;
        }
        // Fit window: the paper's 5e6 - 1e7 steps when the lags reach that far, else the last
        // half of the lags.
        let max_lag = averaged.last().map_or(0.0, |s| s.lag as f64 * dt_frame);
        let paper = (5e6 * dt, 1e7 * dt);
        let window = if max_lag >= paper.1 {
            paper
        } else {
            (0.5 * max_lag, max_lag)
        };
        let d_a = msd::per_cell_diffusivity(track, dt_frame, window, d0);
        if self.config.wants(ProbeKind::Diffusivity) {
            let d_eff = msd::effective_diffusivity(&averaged, dt_frame, window, d0);
            let d_eff_slope = msd::effective_diffusivity_slope(&averaged, dt_frame, window, d0);
            let beta = msd::msd_exponent(&averaged, dt_frame, window);
            let d_eff_paper = msd::paper_diffusivity(&single, dt_frame, d0);
            let paper_window = msd::paper_window(max_lag);
            let threshold = self.config.fluid_threshold;
            let rule = self.config.phase_rule;
            let (by, estimator) = rule.pick(d_eff_paper, d_eff, d_eff_slope);
            let phase = by.map(|d| phase_of(d, threshold));
            summary.d_eff = d_eff;
            summary.d_eff_paper = d_eff_paper;
            summary.phase_estimator = Some(estimator);
            summary.beta = beta;
            summary.phase = phase;
            self.tables.write(
                "diffusivity",
                Columns::new()
                    .i64("t0_step", [self.steps[0]])
                    .f64("window_from_time", [window.0])
                    .f64("window_to_time", [window.1])
                    .f64("d0", [d0])
                    .opt_f64("d_eff", [d_eff])
                    .opt_f64("d_eff_slope", [d_eff_slope])
                    .opt_f64("d_eff_paper", [d_eff_paper])
                    .opt_f64("paper_from_time", [paper_window.map(|w| w.0)])
                    .opt_f64("paper_to_time", [paper_window.map(|w| w.1)])
                    .opt_f64("beta", [beta])
                    .opt_str("phase", [phase])
                    .str("phase_rule", [rule.name()])
                    .str("phase_estimator", [estimator])
                    .f64("fluid_threshold", [threshold])
                    .opt_i64("dt_star_steps", [dt_star]),
            )?;
            self.tables.write(
                "cell_diffusivity",
                Columns::new()
                    .i32("cell", 0..d_a.len() as i32)
                    .f64("d_a", d_a.iter().copied()),
            )?;
            let finite: Vec<f64> = d_a.iter().copied().filter(|v| v.is_finite()).collect();
            let hi = finite.iter().copied().fold(0.0f64, f64::max).max(1e-12) * 1.0001;
            let mut h = Histogram::new(0.0, hi, 40);
            finite.iter().for_each(|&v| h.add(v));
            self.append_histogram("d_a", &h)?;
        }
        if self.config.wants(ProbeKind::Displacements) {
            let lag_steps = self.config.displacement_lag.or(dt_star);
            if let Some(lag_steps) = lag_steps.filter(|l| *l > 0 && l % spacing == 0) {
                let k = (lag_steps / spacing) as usize;
                let finite: Vec<f64> = d_a.iter().copied().filter(|v| v.is_finite()).collect();
                // Mean per-cell diffusivity in physical units (D_a is in units of D0).
                let d_bar = d0 * finite.iter().sum::<f64>() / finite.len().max(1) as f64;
                self.write_displacements(k, spacing, d_bar)?;
            }
        }
        if self.config.wants(ProbeKind::Shape) {
            self.write_shape(summary)?;
        }
        if self.config.wants(ProbeKind::Mobility) {
            self.write_mobility()?;
        }
        Ok(())
    }

    fn write_displacements(
        &mut self,
        k: usize,
        spacing: i64,
        d_bar: f64,
    ) -> Result<(), PipelineError> {
        let track = &self.centres;
        if k >= track.len() {
            return Ok(());
        }
        let mut dx = Vec::new();
        for o in 0..track.len() - k {
            for (a, b) in track[o].iter().zip(&track[o + k]) {
                dx.push(b.0 - a.0);
                dx.push(b.1 - a.1);
            }
        }
        let lag_time = k as f64 * spacing as f64 * self.info.dt;
        let sigma = (dx.iter().map(|v| v * v).sum::<f64>() / dx.len() as f64).sqrt();
        let scale = (2.0 * d_bar * lag_time).sqrt();
        let r = dx.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12) * 1.0001;
        let mut kinds: Vec<(&str, f64)> = vec![("raw", 1.0)];
        if scale > 0.0 && scale.is_finite() {
            kinds.push(("scaled", 1.0 / scale));
        }
        let mut fit_rows = Vec::new();
        for (kind, factor) in kinds {
            let mut h = Histogram::new(-r * factor, r * factor, 101);
            dx.iter().for_each(|v| h.add(v * factor));
            let s = sigma * factor;
            let tail = exponential_tail(&h, s, 10);
            let edges = h.edges();
            let centre = |e: &(f64, f64)| 0.5 * (e.0 + e.1);
            let gauss =
                |x: f64| (-x * x / (2.0 * s * s)).exp() / (s * std::f64::consts::TAU.sqrt());
            self.tables.write(
                "displacements",
                Columns::new()
                    .i64("lag_steps", edges.iter().map(|_| k as i64 * spacing))
                    .str("kind", std::iter::repeat_n(kind, edges.len()))
                    .f64("low", edges.iter().map(|e| e.0))
                    .f64("high", edges.iter().map(|e| e.1))
                    .f64("density", h.density())
                    .f64("gaussian", edges.iter().map(|e| gauss(centre(e))))
                    .opt_f64(
                        "exponential_tail",
                        edges.iter().map(|e| {
                            let x = centre(e).abs();
                            tail.filter(|_| x >= s).map(|(len, c)| c * (-x / len).exp())
                        }),
                    ),
            )?;
            fit_rows.push((kind, s, tail));
        }
        self.tables.write(
            "displacement_fit",
            Columns::new()
                .i64("lag_steps", fit_rows.iter().map(|_| k as i64 * spacing))
                .str("kind", fit_rows.iter().map(|r| r.0))
                .i64("samples", fit_rows.iter().map(|_| dx.len() as i64))
                .f64("d_bar", fit_rows.iter().map(|_| d_bar))
                .f64("diffusion_length", fit_rows.iter().map(|_| scale))
                .f64("gaussian_sigma", fit_rows.iter().map(|r| r.1))
                .opt_f64("tail_length", fit_rows.iter().map(|r| r.2.map(|t| t.0))),
        )?;
        Ok(())
    }

    fn write_shape(&mut self, summary: &mut Summary) -> Result<(), PipelineError> {
        let shapes: Vec<f64> = self.shapes.iter().flatten().copied().collect();
        let normalised: Vec<f64> = self
            .areas
            .iter()
            .flat_map(|f| {
                let mean = f.iter().sum::<f64>() / f.len() as f64;
                f.iter().map(move |a| a / mean)
            })
            .collect();
        let k_gamma = fit_k_gamma(&normalised);
        summary.k_gamma = k_gamma;
        let n = shapes.len() as f64;
        let s_mean = shapes.iter().sum::<f64>() / n;
        let s_sigma = (shapes.iter().map(|v| (v - s_mean).powi(2)).sum::<f64>() / n).sqrt();
        self.tables.write(
            "shape",
            Columns::new()
                .i64("frames", [self.steps.len() as i64])
                .f64("mean_shape_index", [s_mean])
                .f64("sigma_shape_index", [s_sigma])
                .opt_f64("k_gamma", [k_gamma]),
        )?;
        for (name, values, lo, hi) in [
            ("shape_index", &shapes, S_RANGE.0, S_RANGE.1),
            ("area_over_mean", &normalised, 0.0, 3.0),
        ] {
            let mut h = Histogram::new(lo, hi, S_RANGE.2);
            values.iter().for_each(|&v| h.add(v));
            self.append_histogram(name, &h)?;
        }
        Ok(())
    }

    fn write_mobility(&mut self) -> Result<(), PipelineError> {
        let track = &self.centres;
        let n = track[0].len();
        let path = msd::path_lengths(track);
        let total: f64 = path.iter().sum();
        let (first, last) = (&track[0], &track[track.len() - 1]);
        let moving = total > 0.0;
        self.tables.write(
            "mobility",
            Columns::new()
                .i32("cell", 0..n as i32)
                .i64("from_step", (0..n).map(|_| self.steps[0]))
                .i64("to_step", (0..n).map(|_| self.steps[self.steps.len() - 1]))
                .f64("x0", first.iter().map(|c| c.0))
                .f64("y0", first.iter().map(|c| c.1))
                .f64("dx", first.iter().zip(last).map(|(a, b)| b.0 - a.0))
                .f64("dy", first.iter().zip(last).map(|(a, b)| b.1 - a.1))
                .f64("path_length", path.iter().copied())
                .opt_f64("mobility", path.iter().map(|p| moving.then(|| p / total))),
        )?;
        Ok(())
    }
}

/// The `t1_events` rows of `events`.
fn t1_columns(events: &[T1Event]) -> Columns {
    Columns::new()
        .i64("step", events.iter().map(|e| e.step))
        .i64("gain_step", events.iter().map(|e| e.gain_step))
        .i32("lost_a", events.iter().map(|e| e.lost.0 as i32))
        .i32("lost_b", events.iter().map(|e| e.lost.1 as i32))
        .i32("gained_a", events.iter().map(|e| e.gained.0 as i32))
        .i32("gained_b", events.iter().map(|e| e.gained.1 as i32))
}
