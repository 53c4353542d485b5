//! Model parameters in code units, their dimensionless groups and the stability of the explicit
//! Euler step (`docs/model.md` sections 1 and 5).

use serde::{Deserialize, Serialize};

/// Tissue-wide parameters, resolved (every value present), in the published code units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Bead-bead spring stiffness `K_s`.
    pub k_s: f64,
    /// Spring rest length `l0`.
    pub l0: f64,
    /// Internal pressure `P` (the force per bead is `P l0`).
    pub pressure: f64,
    /// Adhesion stiffness `K_adh`.
    pub k_adh: f64,
    /// Repulsion stiffness `K_rep`.
    pub k_rep: f64,
    /// Adhesion cut-off `rc_adh`.
    pub rc_adh: f64,
    /// Repulsion cut-off `rc_rep`.
    pub rc_rep: f64,
    /// Viscous drag `c`.
    pub drag: f64,
    /// Motility force per bead `F_mot = c v0`.
    pub f_mot: f64,
    /// Rotational diffusion constant `D_r`.
    pub d_r: f64,
    /// Euler time step `dt`.
    pub dt: f64,
}

impl Default for Params {
    /// The paper's Table S1.
    fn default() -> Self {
        Self {
            k_s: 120.0,
            l0: 0.1,
            pressure: 25.0,
            k_adh: 0.001,
            k_rep: 1000.0,
            rc_adh: 0.28,
            rc_rep: 0.18,
            drag: 0.5,
            f_mot: 0.2,
            d_r: 0.125,
            dt: 0.001,
        }
    }
}

impl Params {
    /// `P~ = P / K_s`.
    #[must_use]
    pub fn p_tilde(&self) -> f64 {
        self.pressure / self.k_s
    }
    /// `K_adh~ = K_adh / K_s`.
    #[must_use]
    pub fn k_adh_tilde(&self) -> f64 {
        self.k_adh / self.k_s
    }
    /// `v0~ = F_mot / (K_s l0)`.
    #[must_use]
    pub fn v0_tilde(&self) -> f64 {
        self.f_mot / (self.k_s * self.l0)
    }
    /// `D_r~ = D_r c / K_s`.
    #[must_use]
    pub fn d_r_tilde(&self) -> f64 {
        self.d_r * self.drag / self.k_s
    }
    /// Free speed `v0 = F_mot / c`.
    #[must_use]
    pub fn v0(&self) -> f64 {
        self.f_mot / self.drag
    }
    /// Active-Brownian diffusivity `D0 = v0^2 / (2 D_r)` (infinite without rotational noise).
    #[must_use]
    pub fn d0(&self) -> f64 {
        self.v0().powi(2) / (2.0 * self.d_r)
    }
    /// Equilibrium bond length of an isolated regular `m`-gon (Young-Laplace, SI Sec. III):
    /// `l = l0 (1 + P / (2 K_s tan(pi / m)))`.
    #[must_use]
    pub fn isolated_bond_length(&self, m: u32) -> f64 {
        self.l0
            * (1.0 + self.pressure / (2.0 * self.k_s * (std::f64::consts::PI / f64::from(m)).tan()))
    }
}

/// How serious a diagnostic is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub enum Severity {
    /// Informational.
    Ok,
    /// Runs, but the user should know.
    Warning,
    /// Will not run.
    Error,
}

/// One stability ratio of the explicit Euler step with its verdict.
#[derive(Clone, Debug, Serialize)]
pub struct StabilityRatio {
    /// What is compared, e.g. `c/K_rep over dt`.
    pub name: &'static str,
    /// The value.
    pub value: f64,
    /// The verdict.
    pub severity: Severity,
    /// Why.
    pub note: String,
}

/// The stability ratios of MODEL.md / `docs/model.md` section 5 for beads on rings of `m` beads.
///
/// For a linear force `-k x` the Euler map is `x -> (1 - dt k / c) x`: monotone for
/// `dt k / c < 1`, oscillating but decaying for `1 < dt k / c < 2`, growing beyond 2. The stiffest
/// ring mode (neighbouring beads moving in antiphase) has `k = 4 K_s`, a bead in one repulsive
/// contact has `k = K_rep`, and `k` adds up over contacts.
#[must_use]
pub fn stability(p: &Params) -> Vec<StabilityRatio> {
    let mut out = Vec::new();
    let ring = p.drag / p.k_s / p.dt;
    let ring_gain = 4.0 / ring;
    out.push(StabilityRatio {
        name: "c/K_s over dt",
        value: ring,
        severity: if ring_gain >= 2.0 {
            Severity::Error
        } else if ring_gain >= 1.0 {
            Severity::Warning
        } else {
            Severity::Ok
        },
        note: format!(
            "stiffest ring mode has dt*4K_s/c = {ring_gain:.3} (unstable from 2: the ring blows up)"
        ),
    });
    let rep = p.drag / p.k_rep / p.dt;
    let rep_gain = 1.0 / rep;
    out.push(StabilityRatio {
        name: "c/K_rep over dt",
        value: rep,
        severity: if rep_gain > 4.0 {
            Severity::Error
        } else if rep_gain >= 1.0 {
            Severity::Warning
        } else {
            Severity::Ok
        },
        note: if rep_gain > 4.0 {
            format!("dt*K_rep/c = {rep_gain:.3} per contact: beads jump across the repulsive shell")
        } else if rep_gain >= 1.0 {
            format!(
                "dt*K_rep/c = {rep_gain:.3} per contact: at or past the explicit-Euler edge, as in the \
                 published runs (2 at the paper's values); beads rattle in repulsive contacts \
                 (docs/model.md 7), the one-sided law bounds it"
            )
        } else {
            format!("dt*K_rep/c = {rep_gain:.3}: contacts relax monotonically")
        },
    });
    if p.pressure > 0.0 {
        let pr = p.drag / p.pressure / p.dt;
        out.push(StabilityRatio {
            name: "c/P over dt",
            value: pr,
            severity: if pr < 1.0 {
                Severity::Warning
            } else {
                Severity::Ok
            },
            note: format!(
                "pressure moves a bead by {:.3} l0 per step",
                p.pressure * p.dt / p.drag
            ),
        });
    }
    let step = p.v0() * p.dt;
    out.push(StabilityRatio {
        name: "v0 dt over l0",
        value: step / p.l0,
        severity: if step / p.l0 > 0.1 {
            Severity::Warning
        } else {
            Severity::Ok
        },
        note: "free-flight step in units of the rest length".into(),
    });
    out.push(StabilityRatio {
        name: "v0 dt over rc_rep",
        value: step / p.rc_rep,
        severity: if step / p.rc_rep > 0.5 {
            Severity::Error
        } else if step / p.rc_rep > 0.1 {
            Severity::Warning
        } else {
            Severity::Ok
        },
        note: "free-flight step in units of the repulsion range (beads could pass through each other from 0.5)".into(),
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_groups_and_bond_length() {
        let p = Params::default();
        assert!((p.p_tilde() - 0.208_333).abs() < 1e-5);
        assert!((p.v0_tilde() - 0.016_666).abs() < 1e-5);
        assert!((p.d_r_tilde() - 5.208e-4).abs() < 1e-6);
        assert!((p.isolated_bond_length(50) - 0.265_568).abs() < 1e-6);
    }

    #[test]
    fn paper_values_warn_but_pass() {
        let r = stability(&Params::default());
        let rep = r.iter().find(|s| s.name == "c/K_rep over dt").unwrap();
        assert_eq!(rep.severity, Severity::Warning);
        assert!((rep.value - 0.5).abs() < 1e-12);
        assert!(r.iter().all(|s| s.severity != Severity::Error));
        let big_dt = Params {
            dt: 0.01,
            ..Params::default()
        };
        assert!(
            stability(&big_dt)
                .iter()
                .any(|s| s.severity == Severity::Error)
        );
    }
}
