//! Interpenetration detection: a bead lying inside another cell's polygon, farther than a margin
//! from its boundary, means two cells have passed through each other and the run is garbage.
//!
//! Candidates come from a grid of cell centres whose bins are at least as wide as the largest
//! cell's bounding radius, so every cell that could contain a bead has its centre in the bead's
//! 3x3 bins. The polygon test is the crossing-number rule on the unwrapped ring, with the bead
//! moved to the ring's periodic image; the bead's distance to the ring's edges gives the margin.

use rayon::prelude::*;

use crate::tissue::Beads;

/// A bead found inside another cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overlap {
    /// The bead.
    pub bead: usize,
    /// Its cell.
    pub cell: u32,
    /// The cell it is inside.
    pub other: u32,
    /// Its distance to the other cell's boundary.
    pub depth: f64,
}

/// The first bead (in bead order) inside another cell by more than `margin`, if any.
#[must_use]
pub fn first_overlap(beads: &Beads, side: f64, margin: f64) -> Option<Overlap> {
    let cells = beads.cells();
    if cells < 2 {
        return None;
    }
    let wrap = |v: f64| v - side * (v / side).floor();
    let image = |d: f64| d - side * (d / side).round();
    let (centre, radius): (Vec<(f64, f64)>, Vec<f64>) = (0..cells)
        .into_par_iter()
        .map(|a| {
            let (x, y) = beads.ring(a);
            let c = crate::geometry::centre(x, y);
            let r = x
                .iter()
                .zip(y)
                .map(|(&px, &py)| (px - c.0).hypot(py - c.1))
                .fold(0.0, f64::max);
            (c, r)
        })
        .unzip();
    let r_max = radius.iter().copied().fold(0.0, f64::max);
    let bins = ((side / r_max.max(1e-9)).floor() as usize).clamp(1, 4096);
    let width = side / bins as f64;
    let bin = |v: f64| ((wrap(v) / width) as usize).min(bins - 1);
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); bins * bins];
    for (a, c) in centre.iter().enumerate() {
        grid[bin(c.1) * bins + bin(c.0)].push(a as u32);
    }
    let n = bins as isize;
    (0..beads.len()).into_par_iter().find_map_first(|i| {
        let (px, py) = (beads.x[i], beads.y[i]);
        let own = beads.cell[i];
        let (bx, by) = (bin(px) as isize, bin(py) as isize);
        let mut seen = [u32::MAX; 9];
        for (k, (ox, oy)) in (-1..=1)
            .flat_map(|oy| (-1..=1).map(move |ox| (ox, oy)))
            .enumerate()
        {
            let b = ((by + oy).rem_euclid(n) * n + (bx + ox).rem_euclid(n)) as u32;
            if seen[..k].contains(&b) {
                continue;
            }
            seen[k] = b;
            for &a in &grid[b as usize] {
                if a == own {
                    continue;
                }
                let c = centre[a as usize];
                let (dx, dy) = (image(c.0 - px), image(c.1 - py));
                if dx.hypot(dy) > radius[a as usize] {
                    continue;
                }
                // The bead's image next to cell a, in a's unwrapped coordinates.
                let (qx, qy) = (c.0 - dx, c.1 - dy);
                let (x, y) = beads.ring(a as usize);
                if let Some(depth) = inside_by(x, y, qx, qy)
                    && depth > margin
                {
                    return Some(Overlap {
                        bead: i,
                        cell: own,
                        other: a,
                        depth,
                    });
                }
            }
        }
        None
    })
}

/// If `(qx, qy)` is inside the closed polygon `x, y`, its distance to the boundary.
#[must_use]
pub fn inside_by(x: &[f64], y: &[f64], qx: f64, qy: f64) -> Option<f64> {
    let m = x.len();
    let mut inside = false;
    let mut d2 = f64::INFINITY;
    for k in 0..m {
        let j = if k == 0 { m - 1 } else { k - 1 };
        let (ax, ay, bx, by) = (x[j], y[j], x[k], y[k]);
        if (ay > qy) != (by > qy) && qx < (bx - ax) * (qy - ay) / (by - ay) + ax {
            inside = !inside;
        }
        let (ex, ey) = (bx - ax, by - ay);
        let t = (((qx - ax) * ex + (qy - ay) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
        let (cx, cy) = (ax + t * ex - qx, ay + t * ey - qy);
        d2 = d2.min(cx * cx + cy * cy);
    }
    inside.then(|| d2.sqrt())
}
