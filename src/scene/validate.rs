//! Scene validation: every field checked against its range and against the others, each problem
//! with the path of the field it concerns (the loader adds the file, line and column).

use super::{CellsSpec, Frame, Scene};
use crate::params::Params;

/// Random sequential adsorption of equal disks jams at a coverage of about 0.547.
pub const RSA_JAMMING_COVERAGE: f64 = 0.547;

/// Every problem of `scene` with resolved parameters `p`, as (field path, message).
pub(super) fn validate(scene: &Scene, p: &Params) -> Vec<(String, String)> {
    let mut e = Problems::default();
    params_problems(&mut e, scene, p);
    domain_problems(&mut e, scene, p);
    sweep_problems(&mut e, scene);
    analysis_problems(&mut e, scene);
    growth_problems(&mut e, scene);
    cells_problems(&mut e, scene, p);
    overrides_problems(&mut e, scene);
    protocol_problems(&mut e, scene);
    output_problems(&mut e, scene);
    e.0
}

/// The problems found in a scene, each with the path of the field it concerns.
#[derive(Default)]
struct Problems(Vec<(String, String)>);

impl Problems {
    /// Records `msg` against `path` unless `ok`.
    fn need(&mut self, ok: bool, path: &str, msg: impl Into<String>) {
        if !ok {
            self.0.push((path.to_string(), msg.into()));
        }
    }

    /// `v` at `path` must be a finite number > 0.
    fn positive(&mut self, path: &str, v: f64) {
        let msg = format!("must be a finite number > 0, got {v}");
        self.need(v.is_finite() && v > 0.0, path, msg);
    }

    /// `v` at `path` must be a finite number >= 0.
    fn non_negative(&mut self, path: &str, v: f64) {
        let msg = format!("must be a finite number >= 0, got {v}");
        self.need(v.is_finite() && v >= 0.0, path, msg);
    }
}

/// The tissue-wide parameters: positive and non-negative values, and rc_adh above rc_rep.
fn params_problems(e: &mut Problems, scene: &Scene, p: &Params) {
    let positive = [
        ("k_s", p.k_s),
        ("l0", p.l0),
        ("k_rep", p.k_rep),
        ("rc_adh", p.rc_adh),
        ("rc_rep", p.rc_rep),
        ("drag", p.drag),
        ("dt", p.dt),
    ];
    for (name, v) in positive {
        e.positive(&format!("params.{name}"), v);
    }
    let non_negative = [
        ("pressure", p.pressure, "p_tilde"),
        ("k_adh", p.k_adh, "k_adh_tilde"),
        ("f_mot", p.f_mot, "v0_tilde"),
        ("d_r", p.d_r, "d_r_tilde"),
    ];
    for (name, v, tilde) in non_negative {
        let given_tilde = match tilde {
            "p_tilde" => scene.params.p_tilde.is_some(),
            "k_adh_tilde" => scene.params.k_adh_tilde.is_some(),
            "v0_tilde" => scene.params.v0_tilde.is_some(),
            _ => scene.params.d_r_tilde.is_some(),
        };
        let path = if given_tilde { tilde } else { name };
        e.non_negative(&format!("params.{path}"), v);
    }
    e.need(
        p.rc_adh > p.rc_rep || p.rc_adh.is_nan() || p.rc_rep.is_nan(),
        "params.rc_adh",
        format!(
            "the adhesion cut-off ({}) must exceed the repulsion cut-off rc_rep ({})",
            p.rc_adh, p.rc_rep
        ),
    );
}

/// The box and its frame, and the neighbour list's skin that must fit in it.
fn domain_problems(e: &mut Problems, scene: &Scene, p: &Params) {
    e.need(
        !(scene.domain.is_rigid() && scene.frame == Some(Frame::CentreOfMass)),
        "frame",
        "CentreOfMass shifts every bead each step, including the beads a rigid wall holds \
         still; use Lab (the default with Rigid walls)",
    );
    let side = scene.domain.side();
    let skin = scene.neighbour.skin;
    e.positive("neighbour.skin", skin);
    let list_radius = p.rc_adh + skin.max(0.0);
    if !(side.is_finite() && side > 0.0) {
        e.need(
            false,
            "box.side",
            format!("must be a finite number > 0, got {side}"),
        );
    } else {
        e.need(
            side >= 2.0 * list_radius,
            "box.side",
            format!(
                "the box side {side} must be at least twice the neighbour radius rc_adh + skin = {list_radius}"
            ),
        );
    }
}

/// The sweep section expands to runs; a boundary section is sound and not beside a sweep.
fn sweep_problems(e: &mut Problems, scene: &Scene) {
    if let Some(b) = &scene.boundary {
        e.need(
            scene.sweep.is_none(),
            "boundary",
            "a scene has a `sweep` or a `boundary` section, not both",
        );
        e.0.extend(b.problems());
    }
    if let Some(sw) = &scene.sweep
        && let Err(m) = crate::sweep_plan::runs(sw, scene.seed)
    {
        e.need(false, "sweep", m.to_string());
    }
}

/// The growth law's settings.
fn growth_problems(e: &mut Problems, scene: &Scene) {
    let Some(g) = &scene.growth else {
        return;
    };
    for (field, msg) in g.problems() {
        e.need(false, &format!("growth.{field}"), msg);
    }
}

/// The analysis settings.
fn analysis_problems(e: &mut Problems, scene: &Scene) {
    if let Some(a) = &scene.analysis {
        e.need(
            a.t1_persist >= 1,
            "analysis.t1_persist",
            format!("must be at least 1 frame, got {}", a.t1_persist),
        );
        e.non_negative("analysis.fluid_threshold", a.fluid_threshold);
        e.need(
            a.displacement_lag.is_none_or(|l| l > 0),
            "analysis.displacement_lag",
            "must be a positive number of steps",
        );
    }
}

/// The initial cells: counts, sizes, and whether random placement can fit them.
fn cells_problems(e: &mut Problems, scene: &Scene, p: &Params) {
    let side = scene.domain.side();
    match &scene.cells {
        CellsSpec::Random {
            count,
            beads,
            radius,
            gap,
            jitter,
            placement,
        } => {
            e.need(*count >= 1, "cells.count", "must be at least 1");
            if *placement == crate::init::Placement::Published {
                let (lo, hi) = crate::init::Placement::published_range(*count as usize, *radius);
                e.need(
                    !scene.domain.is_rigid() && hi <= side && lo < hi,
                    "cells.placement",
                    format!(
                        "the published placement draws centres from [{lo:.3}, {hi:.3}] (sqrt(7.3 N)) \
                         and needs a periodic box at least that large, got side {side}"
                    ),
                );
            }
            e.need(
                *beads >= 3,
                "cells.beads",
                format!("a ring needs at least 3 beads, got {beads}"),
            );
            e.need(
                radius.is_finite() && *radius > 0.0,
                "cells.radius",
                format!("must be a finite number > 0, got {radius}"),
            );
            let gap_v = gap.unwrap_or(p.rc_rep);
            e.non_negative("cells.gap", gap_v);
            e.need(
                (0.0..0.5).contains(jitter),
                "cells.jitter",
                format!("must lie in [0, 0.5) (a fraction of the bead spacing), got {jitter}"),
            );
            if side.is_finite() && side > 0.0 && radius.is_finite() && *radius > 0.0 {
                let disk = radius + 0.5 * gap_v.max(0.0);
                // With walls the disks (radius + gap/2) must lie in a box of side L - gap.
                let free = if scene.domain.is_rigid() {
                    side - gap_v.max(0.0)
                } else {
                    side
                };
                let coverage =
                    f64::from(*count) * std::f64::consts::PI * disk * disk / (free * free);
                e.need(
                    coverage <= RSA_JAMMING_COVERAGE,
                    "cells.count",
                    format!(
                        "{count} initial circles of radius {radius} with gap {gap_v} would cover {coverage:.3} of \
                         the {side} x {side} box; random placement jams near {RSA_JAMMING_COVERAGE}: use fewer or \
                         smaller cells or a larger box"
                    ),
                );
                e.need(
                    2.0 * disk < side / 2.0,
                    "cells.radius",
                    format!(
                        "an initial cell of radius {radius} does not fit twice across the box side {side}"
                    ),
                );
            }
        }
        CellsSpec::FromRun { run, .. } => {
            e.need(!run.is_empty(), "cells.run", "must name a run directory");
        }
        CellsSpec::FromCheckpoint { file } => {
            e.need(
                !file.is_empty(),
                "cells.file",
                "must name a checkpoint file",
            );
        }
    }
}

/// Per-cell overrides: cells that exist, values in range.
fn overrides_problems(e: &mut Problems, scene: &Scene) {
    let cell_count = match &scene.cells {
        CellsSpec::Random { count, .. } => Some(*count),
        CellsSpec::FromRun { .. } | CellsSpec::FromCheckpoint { .. } => None,
    };
    for (k, o) in scene.overrides.iter().enumerate() {
        let base = format!("overrides[{k}]");
        e.need(o.count >= 1, &format!("{base}.count"), "must be at least 1");
        if let Some(n) = cell_count {
            e.need(
                u64::from(o.first) + u64::from(o.count) <= u64::from(n),
                &format!("{base}.count"),
                format!(
                    "cells {}..{} do not exist: the scene has {n} cells",
                    o.first,
                    u64::from(o.first) + u64::from(o.count)
                ),
            );
        }
        for (name, v, strict) in [
            ("k_s", o.k_s, true),
            ("l0", o.l0, true),
            ("pressure", o.pressure, false),
            ("f_mot", o.f_mot, false),
            ("d_r", o.d_r, false),
        ] {
            if let Some(v) = v {
                e.need(
                    v.is_finite() && (v > 0.0 || (!strict && v == 0.0)),
                    &format!("{base}.{name}"),
                    format!(
                        "must be a finite number {} 0, got {v}",
                        if strict { ">" } else { ">=" }
                    ),
                );
            }
        }
    }
}

/// The stages and the run's safety bounds.
fn protocol_problems(e: &mut Problems, scene: &Scene) {
    e.need(
        !scene.stages.is_empty(),
        "stages",
        "a scene needs at least one stage",
    );
    for (k, s) in scene.stages.iter().enumerate() {
        e.need(
            s.steps() >= 1,
            &format!("stages[{k}].steps"),
            "must be at least 1",
        );
    }
    let max_step = scene.safety.max_step;
    e.positive("safety.max_step", max_step);
    if let Some(m) = scene.safety.overlap_margin {
        e.non_negative("safety.overlap_margin", m);
    }
}

/// Every trigger of the output and the safety checks.
fn output_problems(e: &mut Problems, scene: &Scene) {
    let o = &scene.output;
    let mut triggers = vec![
        ("output.frames.trigger", &o.frames.trigger),
        ("output.observables", &o.observables),
        ("output.flush", &o.flush),
        ("output.checkpoint", &o.checkpoint),
        ("safety.overlap_check", &scene.safety.overlap_check),
    ];
    if let Some(c) = &o.cells {
        triggers.push(("output.cells", c));
    }
    for (path, t) in triggers {
        if let Err(m) = t.validate() {
            e.need(false, path, m.to_string());
        }
    }
}
