//! The growth and division law (`docs/model.md`, section 8): the scene's `growth` section and the
//! geometry it needs, free of the ECS. [`tissue_ecs_step::topology`] applies it to the tissue.
//!
//! A growing cell keeps the paper's constant pressure; what grows is its membrane. Its target
//! area rises exponentially, and its bead count follows, one bead at a time: up while the free
//! (force-balanced) area of one bead more is within the target, down while that of one bead
//! fewer still covers it, the ring re-sampled evenly at each change. At a set multiple of its
//! birth target it divides along its short axis.

use serde::{Deserialize, Serialize};

/// The scene's `growth` section. Without it (the default) no cell grows, divides or is removed,
/// and the run is the paper's model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrowthSpec {
    /// Growth rate `g` (1/time): the target area of a cell that is not inhibited grows as
    /// `exp(g t)`, so a free cell divides every `ln(divide_ratio) / g`.
    pub rate: f64,
    /// A cell divides when its target area reaches this multiple of its target at birth
    /// (default 2: daughters are born at their mother's birth size).
    #[serde(default = "default_divide_ratio")]
    pub divide_ratio: f64,
    /// Steps between two applications of the law (default 100); at most one bead is inserted or
    /// removed per cell per application.
    #[serde(default = "default_check_every")]
    pub check_every: u64,
    /// Contact inhibition: a cell whose area is below this fraction of its free area (it is
    /// compressed) does not grow. None (the default): no inhibition.
    #[serde(default)]
    pub inhibit_below: Option<f64>,
    /// Extrusion: a cell whose area falls below this fraction of its free area is removed.
    /// None (the default): never.
    #[serde(default)]
    pub extrude_below: Option<f64>,
    /// Death: every cell is removed at this rate (1/time), independently. 0 by default.
    #[serde(default)]
    pub death_rate: f64,
    /// Whether the law also runs in passive stages (default: active stages only).
    #[serde(default)]
    pub in_passive: bool,
    /// Start each of the run's first cells at a random point of its cycle (its target area
    /// `divide_ratio^u` times its birth target, `u` uniform in [0, 1) from the topology stream),
    /// so that they do not all divide at once. Off by default: they start at birth.
    #[serde(default)]
    pub random_start: bool,
}

fn default_divide_ratio() -> f64 {
    2.0
}

fn default_check_every() -> u64 {
    100
}

impl GrowthSpec {
    /// What is wrong with the section, as (field under `growth.`, message) pairs.
    #[must_use]
    pub fn problems(&self) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        let mut need = |ok: bool, field, msg: String| {
            if !ok {
                out.push((field, msg));
            }
        };
        need(
            self.rate.is_finite() && self.rate >= 0.0,
            "rate",
            format!("must be a finite number >= 0, got {}", self.rate),
        );
        need(
            self.divide_ratio.is_finite() && self.divide_ratio > 1.0,
            "divide_ratio",
            format!("must be a finite number > 1, got {}", self.divide_ratio),
        );
        need(
            self.check_every >= 1,
            "check_every",
            "must be at least 1 step".into(),
        );
        for (field, v) in [
            ("inhibit_below", self.inhibit_below),
            ("extrude_below", self.extrude_below),
        ] {
            if let Some(v) = v {
                need(
                    v.is_finite() && v > 0.0 && v <= 1.0,
                    field,
                    format!("must be a fraction in (0, 1], got {v}"),
                );
            }
        }
        need(
            self.death_rate.is_finite() && self.death_rate >= 0.0,
            "death_rate",
            format!("must be a finite number >= 0, got {}", self.death_rate),
        );
        out
    }
}

/// Bond length of a free `m`-bead ring in force balance, `l0 (1 + P / (2 K_s tan(pi/m)))`
/// (`docs/model.md` 7).
#[must_use]
pub fn free_bond(m: usize, k_s: f64, l0: f64, pressure: f64) -> f64 {
    let t = (std::f64::consts::PI / m as f64).tan();
    l0 * (1.0 + pressure / (2.0 * k_s * t))
}

/// Area of a free `m`-bead ring in force balance: the regular `m`-gon of bond
/// [`free_bond`], `m l^2 / (4 tan(pi/m))`.
#[must_use]
pub fn free_area(m: usize, k_s: f64, l0: f64, pressure: f64) -> f64 {
    let l = free_bond(m, k_s, l0, pressure);
    m as f64 * l * l / (4.0 * (std::f64::consts::PI / m as f64).tan())
}

/// The bead count an `m`-bead ring should have for its target area: `m + 1` if
/// `free(m + 1) <= target`, `m - 1` if `free(m - 1) >= target` (never below 3), else `m`.
#[must_use]
pub fn bead_count(m: usize, target: f64, free: impl Fn(usize) -> f64) -> usize {
    if free(m + 1) <= target {
        m + 1
    } else if m > 3 && free(m - 1) >= target {
        m - 1
    } else {
        m
    }
}

/// The ring re-sampled with `m` beads evenly spaced along its perimeter, the first at its first
/// bead: its shape unchanged, its bonds equal.
#[must_use]
pub fn resample(x: &[f64], y: &[f64], m: usize) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let bonds: Vec<f64> = tissue_ecs_kernels::geometry::bond_lengths(x, y).collect();
    let total: f64 = bonds.iter().sum();
    let (mut rx, mut ry) = (Vec::with_capacity(m), Vec::with_capacity(m));
    // Walk the bonds once: bond `i` covers arc length `start .. start + bonds[i]`.
    let (mut i, mut start) = (0, 0.0);
    for k in 0..m {
        let s = total * k as f64 / m as f64;
        while i + 1 < n && start + bonds[i] < s {
            start += bonds[i];
            i += 1;
        }
        let j = (i + 1) % n;
        let f = if bonds[i] > 0.0 {
            ((s - start) / bonds[i]).clamp(0.0, 1.0)
        } else {
            0.0
        };
        rx.push(x[i] + f * (x[j] - x[i]));
        ry.push(y[i] + f * (y[j] - y[i]));
    }
    (rx, ry)
}

/// The long axis of a ring: the unit eigenvector of the largest eigenvalue of its beads'
/// covariance (an arbitrary but fixed direction, x, for a ring with none).
#[must_use]
pub fn long_axis(x: &[f64], y: &[f64]) -> (f64, f64) {
    let (cx, cy) = tissue_ecs_kernels::geometry::centre(x, y);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (&a, &b) in x.iter().zip(y) {
        let (dx, dy) = (a - cx, b - cy);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let phi = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    (phi.cos(), phi.sin())
}

/// The two daughter rings of a division of the ring `x`, `y` (counter-clockwise) by the line
/// through its centre perpendicular to `axis` (its long axis: the cut runs along the short
/// one). Each daughter keeps the mother's beads on its side further than `gap` from the line and
/// closes with beads about `spacing` apart on the line shifted `gap` to its side, so the two are
/// `2 gap` apart. `None` when the line crosses the ring other than twice (a ring too bent) or a
/// daughter would have fewer than 3 beads.
#[must_use]
pub fn divide(
    x: &[f64],
    y: &[f64],
    axis: (f64, f64),
    gap: f64,
    spacing: f64,
) -> Option<[(Vec<f64>, Vec<f64>); 2]> {
    let n = x.len();
    let (cx, cy) = tissue_ecs_kernels::geometry::centre(x, y);
    let d: Vec<f64> = (0..n)
        .map(|i| (x[i] - cx) * axis.0 + (y[i] - cy) * axis.1)
        .collect();
    let side = |i: usize| d[i] >= 0.0;
    // Bonds (i, i + 1) the line crosses, with the crossing point.
    let crossings: Vec<(usize, (f64, f64))> = (0..n)
        .filter(|&i| side(i) != side((i + 1) % n))
        .map(|i| {
            let j = (i + 1) % n;
            let s = d[i] / (d[i] - d[j]);
            (i, (x[i] + s * (x[j] - x[i]), y[i] + s * (y[j] - y[i])))
        })
        .collect();
    let [first, second] = crossings[..] else {
        return None;
    };
    let daughter = |(enter, p_in): (usize, (f64, f64)), (leave, p_out): (usize, (f64, f64))| {
        // The arc from the bead after `enter` to bead `leave`, on one side, then the chord from
        // the leaving point back to the entering one, shifted to that side.
        let sign = if side((enter + 1) % n) { 1.0 } else { -1.0 };
        let (mut dx, mut dy) = (Vec::new(), Vec::new());
        let mut i = (enter + 1) % n;
        loop {
            if sign * d[i] > gap {
                dx.push(x[i]);
                dy.push(y[i]);
            }
            if i == leave {
                break;
            }
            i = (i + 1) % n;
        }
        let shift = (sign * gap * axis.0, sign * gap * axis.1);
        let (a, b) = (
            (p_out.0 + shift.0, p_out.1 + shift.1),
            (p_in.0 + shift.0, p_in.1 + shift.1),
        );
        let segments = ((b.0 - a.0).hypot(b.1 - a.1) / spacing).round().max(1.0) as usize;
        for k in 0..=segments {
            let s = k as f64 / segments as f64;
            dx.push(a.0 + s * (b.0 - a.0));
            dy.push(a.1 + s * (b.1 - a.1));
        }
        (dx, dy)
    };
    let one = daughter(first, second);
    let two = daughter(second, first);
    (one.0.len() >= 3 && two.0.len() >= 3).then_some([one, two])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle(m: usize, r: f64, c: (f64, f64)) -> (Vec<f64>, Vec<f64>) {
        (0..m)
            .map(|k| {
                let phi = std::f64::consts::TAU * k as f64 / m as f64;
                (c.0 + r * phi.cos(), c.1 + r * phi.sin())
            })
            .unzip()
    }

    #[test]
    fn the_free_area_is_the_balanced_regular_polygon_and_grows_with_the_beads() {
        // The paper's defaults: K_s 120, l0 0.1, P 25 (bond 0.265568 at 50 beads).
        let l = free_bond(50, 120.0, 0.1, 25.0);
        assert!((l - 0.265568).abs() < 1e-6, "{l}");
        let a = free_area(50, 120.0, 0.1, 25.0);
        let r = l / (2.0 * (std::f64::consts::PI / 50.0).sin());
        let regular = 0.5 * 50.0 * r * r * (std::f64::consts::TAU / 50.0).sin();
        assert!((a - regular).abs() < 1e-12 * a);
        for m in 3..200 {
            assert!(free_area(m + 1, 120.0, 0.1, 25.0) > free_area(m, 120.0, 0.1, 25.0));
        }
    }

    #[test]
    fn the_bead_count_moves_one_bead_towards_the_target_and_stays_in_its_band() {
        let free = |m: usize| m as f64;
        assert_eq!(bead_count(20, 21.0, free), 21);
        assert_eq!(bead_count(20, 20.5, free), 20);
        assert_eq!(bead_count(20, 19.5, free), 20);
        assert_eq!(bead_count(20, 19.0, free), 19);
        assert_eq!(bead_count(3, 0.0, free), 3);
    }

    #[test]
    fn resampling_keeps_the_shape_and_spaces_the_beads_evenly() {
        // A square of side 2 with its corners as beads and one extra bead on the first side.
        let (x, y) = (vec![0.0, 0.5, 2.0, 2.0, 0.0], vec![0.0, 0.0, 0.0, 2.0, 2.0]);
        let (rx, ry) = resample(&x, &y, 8);
        let want = [
            (0.0, 0.0),
            (1.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (2.0, 2.0),
            (1.0, 2.0),
            (0.0, 2.0),
            (0.0, 1.0),
        ];
        for (k, w) in want.iter().enumerate() {
            assert!(
                (rx[k] - w.0).abs() < 1e-12 && (ry[k] - w.1).abs() < 1e-12,
                "{k}"
            );
        }
        let (cx, cy) = circle(50, 1.0, (3.0, -2.0));
        for m in [49, 51, 70] {
            let (rx, ry) = resample(&cx, &cy, m);
            let bonds: Vec<f64> = tissue_ecs_kernels::geometry::bond_lengths(&rx, &ry).collect();
            let (lo, hi) = bonds
                .iter()
                .fold((f64::MAX, 0.0f64), |a, &b| (a.0.min(b), a.1.max(b)));
            // Equal arc lengths, so chords differ only where one cuts a corner of the old ring.
            assert!(hi - lo < 5e-3 * hi, "{m}: {lo} {hi}");
            let (a, a0) = (
                tissue_ecs_kernels::geometry::area(&rx, &ry),
                tissue_ecs_kernels::geometry::area(&cx, &cy),
            );
            // The new beads lie on the old ring's chords, inside it: a little area is lost.
            assert!((a - a0).abs() < 5e-3 * a0, "{m}: {a} {a0}");
        }
    }

    #[test]
    fn a_division_cuts_across_the_long_axis_into_two_disjoint_counter_clockwise_rings() {
        // An ellipse, long along (cos 0.3, sin 0.3).
        let m = 80;
        let (rot_c, rot_s) = (0.3f64.cos(), 0.3f64.sin());
        let (x, y): (Vec<f64>, Vec<f64>) = (0..m)
            .map(|k| {
                let phi = std::f64::consts::TAU * k as f64 / m as f64;
                let (u, v) = (2.0 * phi.cos(), 1.0 * phi.sin());
                (5.0 + rot_c * u - rot_s * v, 7.0 + rot_s * u + rot_c * v)
            })
            .unzip();
        let axis = long_axis(&x, &y);
        assert!(
            (axis.0 * rot_c + axis.1 * rot_s).abs() > 1.0 - 1e-12,
            "{axis:?}"
        );
        let gap = 0.05;
        let [a, b] = divide(&x, &y, axis, gap, 0.1).expect("an ellipse divides");
        let mother = tissue_ecs_kernels::geometry::area(&x, &y);
        let (area_a, area_b) = (
            tissue_ecs_kernels::geometry::area(&a.0, &a.1),
            tissue_ecs_kernels::geometry::area(&b.0, &b.1),
        );
        assert!(
            area_a > 0.0 && area_b > 0.0,
            "counter-clockwise: {area_a} {area_b}"
        );
        assert!((area_a - area_b).abs() < 0.02 * mother, "{area_a} {area_b}");
        // The strip of width 2 gap is what the cut takes away, to within the beads' chords.
        assert!((mother - area_a - area_b) < 2.0 * gap * 2.0 * 1.0 * 1.1);
        let (cx, cy) = tissue_ecs_kernels::geometry::centre(&x, &y);
        let side = |px: f64, py: f64| (px - cx) * axis.0 + (py - cy) * axis.1;
        let (sa, sb) = (side(a.0[0], a.1[0]).signum(), side(b.0[0], b.1[0]).signum());
        assert_eq!(sa, -sb);
        for (px, py) in a.0.iter().zip(&a.1) {
            assert!(sa * side(*px, *py) >= gap - 1e-12);
        }
        for (px, py) in b.0.iter().zip(&b.1) {
            assert!(sb * side(*px, *py) >= gap - 1e-12);
        }
        // No bond longer than the mother's longest or the chord spacing, rounded.
        for (dx, dy) in [&a, &b] {
            let longest = tissue_ecs_kernels::geometry::bond_lengths(dx, dy).fold(0.0, f64::max);
            assert!(longest < 0.2, "{longest}");
        }
    }

    #[test]
    fn a_ring_the_line_crosses_four_times_does_not_divide() {
        // A dumbbell bent into a U: the vertical line through its centre crosses it 4 times.
        let (mut x, mut y) = (Vec::new(), Vec::new());
        let outline = [
            (0.0, 0.0),
            (3.0, 0.0),
            (3.0, 3.0),
            (2.0, 3.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 3.0),
            (0.0, 3.0),
        ];
        for k in 0..outline.len() {
            let (p, q) = (outline[k], outline[(k + 1) % outline.len()]);
            for s in 0..10 {
                let s = f64::from(s) / 10.0;
                x.push(p.0 + s * (q.0 - p.0));
                y.push(p.1 + s * (q.1 - p.1));
            }
        }
        // The centre is at x = 1.5; a cut normal to (0, 1) at y ~ 1.3 crosses all four arms.
        assert!(divide(&x, &y, (0.0, 1.0), 0.05, 0.1).is_none());
    }
}
