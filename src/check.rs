//! What `tissue-ecs check` reports on a scene (also `Scene.check()` in Python).

use std::fmt::Write as _;

use crate::params::{Severity, stability};
use crate::scene::{CellsSpec, LoadedScene};

/// The check of one scene.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Report {
    /// The lines `tissue-ecs check` prints.
    pub text: String,
    /// Whether a stability ratio is an error (the run would blow up).
    pub unstable: bool,
}

/// `writeln!` into a String, which cannot fail.
macro_rules! say {
    ($out:expr, $($arg:tt)*) => {{
        let _ = writeln!($out, $($arg)*);
    }};
}

/// The word `check` prints for a severity.
fn verdict(s: Severity) -> &'static str {
    match s {
        Severity::Ok => "ok",
        Severity::Warning => "WARNING",
        Severity::Error => "ERROR",
    }
}

/// The report of `tissue-ecs check` on a loaded scene: its cells, stages and parameters, the
/// dimensionless groups, derived quantities and the stability ratios of the explicit step.
#[must_use]
pub fn report(scene: &LoadedScene) -> Report {
    let mut out = String::new();
    let p = &scene.params;
    let s = &scene.scene;
    say!(out, "scene {}", scene.file.display());
    match &s.cells {
        CellsSpec::Random { count, beads, .. } => {
            say!(
                out,
                "  cells: {count} random circles x {beads} beads, box {}",
                s.domain.side()
            );
        }
        CellsSpec::FromCheckpoint { file } => {
            say!(
                out,
                "  cells: from checkpoint {file}, box {}",
                s.domain.side()
            );
        }
        CellsSpec::FromRun { run, step } => say!(
            out,
            "  cells: from run {run} at {}, box {}",
            step.map_or("the last frame".to_string(), |s| format!("step {s}")),
            s.domain.side()
        ),
    }
    let steps: u64 = s.stages.iter().map(|x| x.steps()).sum();
    let plan: Vec<String> = s
        .stages
        .iter()
        .map(|x| format!("{} {}", x.name(), x.steps()))
        .collect();
    say!(out, "  stages: {} ({steps} steps)", plan.join(", "));
    say!(
        out,
        "  parameters: K_s {} l0 {} P {} K_adh {} K_rep {} rc_adh {} rc_rep {} c {} F_mot {} D_r {} dt {}",
        p.k_s,
        p.l0,
        p.pressure,
        p.k_adh,
        p.k_rep,
        p.rc_adh,
        p.rc_rep,
        p.drag,
        p.f_mot,
        p.d_r,
        p.dt
    );
    say!(out, "dimensionless groups (length l0, time c/K_s):");
    say!(out, "  P~     = P / K_s           = {:.6}", p.p_tilde());
    say!(
        out,
        "  K_adh~ = K_adh / K_s       = {:.6e}",
        p.k_adh_tilde()
    );
    say!(out, "  v0~    = F_mot / (K_s l0)  = {:.6e}", p.v0_tilde());
    say!(out, "  D_r~   = D_r c / K_s       = {:.6e}", p.d_r_tilde());
    say!(out, "derived:");
    let d0 = if p.d_r > 0.0 {
        format!("{:.6}", p.d0())
    } else {
        "n/a (no noise)".into()
    };
    say!(
        out,
        "  v0 = F_mot / c = {:.6}, D0 = v0^2 / (2 D_r) = {d0}",
        p.v0()
    );
    if let CellsSpec::Random { beads, .. } = &s.cells {
        let l = p.isolated_bond_length(*beads);
        say!(
            out,
            "  isolated-cell bond length l0 (1 + P / (2 K_s tan(pi/M))) = {l:.6} (radius {:.4})",
            l / (2.0 * (std::f64::consts::PI / f64::from(*beads)).sin())
        );
    }
    if let (Some(g), CellsSpec::Random { beads, .. }) = (&s.growth, &s.cells) {
        let m = *beads as usize;
        let free = crate::growth::free_area(m, p.k_s, p.l0, p.pressure);
        let cycle = g.divide_ratio.ln() / g.rate;
        // The ring's breathing relaxation: how fast its area follows a change of bead count.
        let breathing = p.drag * (m * m) as f64 / (4.0 * std::f64::consts::PI.powi(2) * p.k_s);
        say!(out, "growth (docs/model.md 8):");
        say!(
            out,
            "  free area of a {m}-bead cell = {free:.4}; cycle ln(divide_ratio) / g = {cycle:.4} \
             ({:.0} steps)",
            cycle / p.dt
        );
        say!(
            out,
            "  ring breathing time c M^2 / (4 pi^2 K_s) = {breathing:.4}: a free cell's area lags \
             its free area by about {:.2} %",
            100.0 * g.rate * breathing
        );
    }
    say!(out, "stability of the explicit Euler step:");
    let mut error = false;
    for r in stability(p) {
        say!(
            out,
            "  {:<20} = {:>10.4}  {:<7}  {}",
            r.name,
            r.value,
            verdict(r.severity),
            r.note
        );
        error |= r.severity == Severity::Error;
    }
    Report {
        text: out,
        unstable: error,
    }
}
