//! Interpenetration detection: a bead lying inside another cell's polygon, farther than a margin
//! from its boundary, means two cells have passed through each other and the run is garbage.
//!
//! Candidates come from a grid of cell centres whose bins are at least as wide as the largest
//! cell's bounding radius, so every cell that could contain a bead has its centre in the bead's
//! 3x3 bins. The polygon test is the crossing-number rule on the unwrapped ring, with the bead
//! moved to the ring's periodic image; the bead's distance to the ring's edges gives the margin.

use rayon::prelude::*;

use tissue_ecs_model::tissue::Beads;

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
    use tissue_ecs_kernels::neighbour::{floor_integer, nearest_integer};
    let cells = beads.cells();
    if cells < 2 {
        return None;
    }
    let inv_side = 1.0 / side;
    let wrap = |v: f64| v - side * floor_integer(v * inv_side);
    // Minimum image of a separation (|d| well below 2^51 box sides).
    let image = |d: f64| d - side * nearest_integer(d * inv_side);
    let (centre, radius2): (Vec<(f64, f64)>, Vec<f64>) = (0..cells)
        .into_par_iter()
        .map(|a| {
            let (x, y) = beads.ring(a);
            let c = tissue_ecs_kernels::geometry::centre(x, y);
            let r2 = x
                .iter()
                .zip(y)
                .map(|(&px, &py)| (px - c.0) * (px - c.0) + (py - c.1) * (py - c.1))
                .fold(0.0, f64::max);
            (c, r2)
        })
        .unzip();
    let r_max = radius2.iter().copied().fold(0.0, f64::max).sqrt();
    let bins = ((side / r_max.max(1e-9)).floor() as usize).clamp(1, 4096);
    let width = side / bins as f64;
    let bin = |v: f64| ((wrap(v) / width) as usize).min(bins - 1);
    // The cells by the bin of their centre: `members[start[b] .. start[b + 1]]`.
    let home: Vec<u32> = centre
        .iter()
        .map(|c| (bin(c.1) * bins + bin(c.0)) as u32)
        .collect();
    let (mut start, mut members) = (Vec::new(), Vec::new());
    tissue_ecs_kernels::neighbour::counting_sort(&home, bins * bins, &mut start, &mut members);
    let n = bins as isize;
    // bx + ox, by + oy lie in -1 ..= bins: one wrap, not a division.
    let wrap_bin = |v: isize| {
        if v < 0 {
            v + n
        } else if v >= n {
            v - n
        } else {
            v
        }
    };
    (0..beads.len()).into_par_iter().find_map_first(|i| {
        let (px, py) = (beads.x[i], beads.y[i]);
        let own = beads.cell[i];
        let (bx, by) = (bin(px) as isize, bin(py) as isize);
        let mut seen = [u32::MAX; 9];
        for (k, (ox, oy)) in (-1..=1)
            .flat_map(|oy| (-1..=1).map(move |ox| (ox, oy)))
            .enumerate()
        {
            let b = (wrap_bin(by + oy) * n + wrap_bin(bx + ox)) as u32;
            // With fewer than three bins a side, the 3x3 neighbourhood repeats bins.
            if bins < 3 && seen[..k].contains(&b) {
                continue;
            }
            seen[k] = b;
            let b = b as usize;
            for &a in &members[start[b] as usize..start[b + 1] as usize] {
                if a == own {
                    continue;
                }
                let c = centre[a as usize];
                let (dx, dy) = (image(c.0 - px), image(c.1 - py));
                // Outside the circle through the ring's farthest bead, outside the ring.
                if dx * dx + dy * dy > radius2[a as usize] {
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
///
/// The crossing test runs first, over all edges; the distance (a division per edge) only for a
/// point found inside, which in a healthy tissue is never.
#[must_use]
pub fn inside_by(x: &[f64], y: &[f64], qx: f64, qy: f64) -> Option<f64> {
    let m = x.len();
    let y = &y[..m];
    let edges = || (0..m).map(|k| if k == 0 { (m - 1, k) } else { (k - 1, k) });
    let mut inside = false;
    for (j, k) in edges() {
        let (ax, ay, bx, by) = (x[j], y[j], x[k], y[k]);
        if (ay > qy) != (by > qy) && qx < (bx - ax) * (qy - ay) / (by - ay) + ax {
            inside = !inside;
        }
    }
    if !inside {
        return None;
    }
    let mut d2 = f64::INFINITY;
    for (j, k) in edges() {
        let (ax, ay, bx, by) = (x[j], y[j], x[k], y[k]);
        let (ex, ey) = (bx - ax, by - ay);
        let t = (((qx - ax) * ex + (qy - ay) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
        let (cx, cy) = (ax + t * ex - qx, ay + t * ey - qy);
        d2 = d2.min(cx * cx + cy * cy);
    }
    Some(d2.sqrt())
}
