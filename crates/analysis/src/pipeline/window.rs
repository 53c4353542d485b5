//! The results over the whole window, computed at [`Analyzer::finish`]: MSD, D_eff, the
//! displacement distributions, mobility, the shape statistics and the window histograms.

use super::{Analyzer, LastFrame, PipelineError, ProbeKind, S_RANGE, Summary, phase_of};
use crate::distributions::{Histogram, exponential_tail, fit_k_gamma};
use crate::msd;
use tissue_ecs_kernels::geometry;
use tissue_ecs_model::output::Columns;

impl Analyzer {
    pub(super) fn write_tissue(&mut self) -> Result<(), PipelineError> {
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

    pub(super) fn write_window_histograms(&mut self) -> Result<(), PipelineError> {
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

    pub(super) fn write_bonds(&mut self) -> Result<(), PipelineError> {
        let Some(LastFrame {
            step,
            beads,
            ids,
            l0,
        }) = self.last.take()
        else {
            return Ok(());
        };
        let (mut cell, mut bond, mut len, mut l0s) = (vec![], vec![], vec![], vec![]);
        for a in 0..beads.cells() {
            let (x, y) = beads.ring(a);
            for (i, l) in geometry::bond_lengths(x, y).enumerate() {
                cell.push(ids[a] as i32);
                bond.push(i as i32);
                len.push(l);
                l0s.push(l0[a]);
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
    pub(super) fn write_dynamics(&mut self, summary: &mut Summary) -> Result<(), PipelineError> {
        let steps = &self.track.steps;
        let spacing = steps[1] - steps[0];
        if let Some(w) = steps.windows(2).find(|w| w[1] - w[0] != spacing) {
            return Err(PipelineError::Samples(format!(
                "cell samples are not equally spaced ({} to {} after a spacing of {spacing})",
                w[0], w[1]
            )));
        }
        let (dt, d0) = (self.info.dt, self.info.d0);
        let dt_frame = spacing as f64 * dt;
        let track = &self.track.rows;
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
        let max_lag = averaged.last().map_or(0.0, |s| s.lag as f64 * dt_frame);
        let window = msd::fit_window(max_lag);
        let per_cell = msd::per_cell_window(track, dt_frame, window, d0);
        let d_a: Vec<f64> = per_cell.iter().map(|c| c.0).collect();
        if self.config.wants(ProbeKind::Diffusivity) {
            let d_eff = msd::effective_diffusivity(&averaged, dt_frame, window, d0);
            let d_eff_slope = msd::effective_diffusivity_slope(&averaged, dt_frame, window, d0);
            let beta = msd::msd_exponent(&averaged, dt_frame, window);
            // Independent time origins at the window's shortest lag: the run's span over that
            // lag. About 2 in the paper's window, where beta scatters by +-0.4 between runs.
            let origins = (window.0 > 0.0).then(|| max_lag / window.0);
            let beta_note = beta.zip(origins).and_then(|(b, n)| {
                (n < msd::BETA_MIN_ORIGINS).then(|| {
                    format!(
                        "from {n:.1} independent time origins{}",
                        if b > 1.0 {
                            ": a beta above 1 here is their scatter, not superdiffusion"
                        } else {
                            ": scatters by about 0.4 between runs"
                        }
                    )
                })
            });
            // The exponent where every lag has at least BETA_MIN_ORIGINS independent origins.
            let beta_sampled = msd::msd_exponent(
                &averaged,
                dt_frame,
                (
                    max_lag / (4.0 * msd::BETA_MIN_ORIGINS),
                    max_lag / msd::BETA_MIN_ORIGINS,
                ),
            );
            let d_eff_paper = msd::paper_diffusivity(&single, dt_frame, d0);
            let paper_window = msd::paper_window(max_lag);
            // Each run's own error: the spread over cells of each cell's share of the estimate.
            let ratios: Vec<f64> = per_cell.iter().map(|c| c.1).collect();
            let d_eff_se = d_eff.and(msd::standard_error_over_cells(&ratios));
            let d_eff_paper_se = paper_window.and_then(|w| {
                d_eff_paper?;
                msd::standard_error_over_cells(&msd::per_cell_paper(track, dt_frame, w, d0))
            });
            let threshold = self.config.fluid_threshold;
            let rule = self.config.phase_rule;
            let (by, estimator) = rule.pick(d_eff_paper, d_eff, d_eff_slope);
            let phase = by.map(|d| phase_of(d, threshold));
            summary.d_eff = d_eff;
            summary.d_eff_paper = d_eff_paper;
            summary.phase_estimator = Some(estimator);
            summary.beta = beta;
            summary.beta_note.clone_from(&beta_note);
            summary.phase = phase;
            self.tables.write(
                "diffusivity",
                Columns::new()
                    .i64("t0_step", [self.track.steps[0]])
                    .f64("window_from_time", [window.0])
                    .f64("window_to_time", [window.1])
                    .f64("d0", [d0])
                    .opt_f64("d_eff", [d_eff])
                    .opt_f64("d_eff_slope", [d_eff_slope])
                    .opt_f64("d_eff_se_cells", [d_eff_se])
                    .opt_f64("d_eff_paper", [d_eff_paper])
                    .opt_f64("d_eff_paper_se_cells", [d_eff_paper_se])
                    .opt_f64("paper_from_time", [paper_window.map(|w| w.0)])
                    .opt_f64("paper_to_time", [paper_window.map(|w| w.1)])
                    .opt_f64("beta", [beta])
                    .opt_f64("beta_origins", [origins])
                    .opt_str("beta_note", [beta_note.clone()])
                    .opt_f64("beta_sampled", [beta_sampled])
                    .opt_str("phase", [phase])
                    .str("phase_rule", [rule.name()])
                    .str("phase_estimator", [estimator])
                    .f64("fluid_threshold", [threshold])
                    .opt_i64("dt_star_steps", [dt_star]),
            )?;
            self.tables.write(
                "cell_diffusivity",
                Columns::new()
                    .i32("cell", self.track.ids.iter().map(|&id| id as i32))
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
        let track = &self.track.rows;
        if k >= track.len() {
            return Ok(());
        }
        let mut dx = Vec::new();
        for o in 0..track.len() - k {
            for (a, b) in track[o].iter().zip(&track[o + k]) {
                if msd::present(*a) && msd::present(*b) {
                    dx.push(b.0 - a.0);
                    dx.push(b.1 - a.1);
                }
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
                .i64("frames", [self.track.len() as i64])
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

    /// Path length and net displacement of every cell over the part of the window it lived.
    fn write_mobility(&mut self) -> Result<(), PipelineError> {
        let t = &self.track;
        let path = msd::path_lengths(&t.rows);
        let total: f64 = path.iter().sum();
        let first = |k: usize| t.rows[t.span[k].0][k];
        let last = |k: usize| t.rows[t.span[k].1][k];
        let cols = 0..t.ids.len();
        let moving = total > 0.0;
        self.tables.write(
            "mobility",
            Columns::new()
                .i32("cell", t.ids.iter().map(|&id| id as i32))
                .i64("from_step", cols.clone().map(|k| t.steps[t.span[k].0]))
                .i64("to_step", cols.clone().map(|k| t.steps[t.span[k].1]))
                .f64("x0", cols.clone().map(|k| first(k).0))
                .f64("y0", cols.clone().map(|k| first(k).1))
                .f64("dx", cols.clone().map(|k| last(k).0 - first(k).0))
                .f64("dy", cols.map(|k| last(k).1 - first(k).1))
                .f64("path_length", path.iter().copied())
                .opt_f64("mobility", path.iter().map(|p| moving.then(|| p / total))),
        )?;
        Ok(())
    }
}
