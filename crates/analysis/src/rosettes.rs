//! Multicellular junctions and rosettes (Fig. S9 of the paper's SI: five or more cells sharing a
//! vertex).
//!
//! The rule, from the contact graph and the bead geometry, with the junction reach `r` (the
//! adhesion cut-off rc_adh: cells within it of a point hold on to each other there):
//! 1. A bead with beads of two or more other cells within `r` sits at a junction: the candidate
//!    point starts at the centroid of that bead and the nearest bead of each of those cells.
//! 2. The candidate's cells are the cells whose outline (the ring of bonds, not only its beads)
//!    passes within `r` of the point; the point moves to the centroid of their nearest outline
//!    points and the cells are found again, until they settle (at most four rounds). A candidate
//!    of three or more cells is a junction candidate.
//! 3. Candidates are merged into junctions, largest first: a candidate within `r` of a junction's
//!    point belongs to it. A junction has the cells of its largest candidate.
//! 4. A junction of five or more cells is a rosette.
//!
//! An ordinary vertex of three cells gives a junction of three; a rosette's cells all reach
//! within `r` of its centre, since their tips converge on it with gaps of about rc_rep between
//! neighbours. The rule needs no Voronoi tessellation, so it sees what the cells themselves do.

use tissue_ecs_model::tissue::Beads;

/// A point, relative to a bead.
type Point = (f64, f64);

/// One junction of three or more cells.
#[derive(Clone, Debug, PartialEq)]
pub struct Junction {
    /// Its point (box coordinates of the first bead's frame; not wrapped).
    pub x: f64,
    /// Its point.
    pub y: f64,
    /// The cells that meet there, sorted.
    pub cells: Vec<u32>,
}

impl Junction {
    /// Whether five or more cells meet here.
    #[must_use]
    pub fn is_rosette(&self) -> bool {
        self.cells.len() >= 5
    }
}

/// Distance from `p` to the segment `a`-`b`, and the segment's point nearest `p`.
fn nearest_on_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> (f64, (f64, f64)) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = (a.0 + t * dx, a.1 + t * dy);
    ((p.0 - q.0).hypot(p.1 - q.1), q)
}

/// The junctions of three or more cells in a frame (`side`: the periodic box side, or the padded
/// search side with walls), in a deterministic order (by their first candidate bead).
#[must_use]
pub fn junctions(beads: &Beads, side: f64, reach: f64) -> Vec<Junction> {
    let n = beads.len();
    if n == 0 {
        return Vec::new();
    }
    // Outline segments near a point lie within reach + half the longest bond of one of its beads.
    let longest = (0..beads.cells())
        .flat_map(|a| {
            let (x, y) = beads.ring(a);
            tissue_ecs_kernels::geometry::bond_lengths(x, y)
        })
        .fold(0.0f64, f64::max);
    let search = 2.0 * reach + 0.5 * longest;
    let list = super::contacts::inter_cell_list(beads, side, search);
    let image = |d: f64| d - side * (d / side).round();
    let ring = beads.layout();
    let mut candidates: Vec<(usize, (f64, f64), Vec<u32>)> = Vec::new();
    for i in 0..n {
        let (xi, yi) = (beads.x[i], beads.y[i]);
        let a = beads.cell[i];
        // Partners as vectors from bead i, with their cells.
        let near: Vec<(u32, usize, f64, f64)> = list
            .entries(i)
            .map(|e| {
                let j = list.partner(e).0;
                (
                    beads.cell[j],
                    j,
                    image(beads.x[j] - xi),
                    image(beads.y[j] - yi),
                )
            })
            .collect();
        // Nearest bead of each other cell within reach.
        let mut nearest: Vec<(u32, f64, f64, f64)> = Vec::new();
        for &(c, _, dx, dy) in &near {
            let d = dx.hypot(dy);
            if d > reach {
                continue;
            }
            match nearest.iter_mut().find(|m| m.0 == c) {
                Some(m) if d < m.1 => *m = (c, d, dx, dy),
                Some(_) => {}
                None => nearest.push((c, d, dx, dy)),
            }
        }
        if nearest.len() < 2 {
            continue;
        }
        let k = (nearest.len() + 1) as f64;
        let mut p = (
            nearest.iter().map(|m| m.2).sum::<f64>() / k,
            nearest.iter().map(|m| m.3).sum::<f64>() / k,
        );
        // The outline points of each nearby cell: bead j's two bonds, relative to bead i.
        let mut outline: Vec<(u32, Point, Point)> = Vec::new();
        let mut bonds_of = |c: u32, j: usize, rel: (f64, f64)| {
            let r = ring.range(c as usize);
            let m = r.len();
            let q = j - r.start;
            let at = |s: usize| {
                let b = r.start + s % m;
                (
                    rel.0 + image(beads.x[b] - beads.x[j]),
                    rel.1 + image(beads.y[b] - beads.y[j]),
                )
            };
            outline.push((c, at(q + m - 1), at(q)));
            outline.push((c, at(q), at(q + 1)));
        };
        bonds_of(a, i, (0.0, 0.0));
        for &(c, j, dx, dy) in &near {
            bonds_of(c, j, (dx, dy));
        }
        // The cells whose outline passes within reach of p, and p moved to the centroid of their
        // nearest outline points, until the set settles (a point first placed off-centre finds
        // the far side of the junction).
        let mut cells: Vec<u32> = Vec::new();
        for _ in 0..4 {
            let mut best: Vec<(u32, f64, (f64, f64))> = Vec::new();
            for &(c, s0, s1) in &outline {
                let (d, q) = nearest_on_segment(p, s0, s1);
                match best.iter_mut().find(|b| b.0 == c) {
                    Some(b) if d < b.1 => *b = (c, d, q),
                    Some(_) => {}
                    None => best.push((c, d, q)),
                }
            }
            best.retain(|b| b.1 <= reach);
            let mut now: Vec<u32> = best.iter().map(|b| b.0).collect();
            now.sort_unstable();
            if now == cells || best.is_empty() {
                break;
            }
            cells = now;
            let k = best.len() as f64;
            p = (
                best.iter().map(|b| b.2.0).sum::<f64>() / k,
                best.iter().map(|b| b.2.1).sum::<f64>() / k,
            );
        }
        if cells.len() >= 3 {
            cells.sort_unstable();
            candidates.push((i, (xi + p.0, yi + p.1), cells));
        }
    }
    // Largest first; ties by bead index, so the result does not depend on anything else.
    candidates.sort_by(|u, v| v.2.len().cmp(&u.2.len()).then(u.0.cmp(&v.0)));
    let mut found: Vec<(usize, Junction)> = Vec::new();
    for (i, (x, y), cells) in candidates {
        let close = found
            .iter()
            .any(|(_, j)| image(j.x - x).hypot(image(j.y - y)) <= reach);
        if !close {
            found.push((i, Junction { x, y, cells }));
        }
    }
    found.sort_by_key(|(i, _)| *i);
    found.into_iter().map(|(_, j)| j).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `k` wedge-shaped cells around the origin: wedge `w` spans the angles between the rays at
    /// `(w +- 1/2) 2 pi / k`, its edges `gap / 2` inside them, its tip where they meet, out to
    /// radius `outer`; beads about `spacing` apart, counter-clockwise.
    fn wedges(k: usize, gap: f64, outer: f64, spacing: f64, centre: (f64, f64)) -> Beads {
        let mut b = Beads {
            ring_start: vec![0],
            ..Beads::default()
        };
        let half = std::f64::consts::PI / k as f64;
        for w in 0..k {
            let mid = 2.0 * half * w as f64;
            let tip = 0.5 * gap / half.sin();
            let t = (centre.0 + tip * mid.cos(), centre.1 + tip * mid.sin());
            // Edge directions: along the rays, each shifted inwards.
            let edge = |side: f64| {
                let ang = mid + side * half;
                let far = outer - tip;
                (t.0 + far * ang.cos(), t.1 + far * ang.sin())
            };
            let (e1, e2) = (edge(-1.0), edge(1.0));
            let mut pts = Vec::new();
            let line = |from: (f64, f64), to: (f64, f64), pts: &mut Vec<(f64, f64)>| {
                let len = (to.0 - from.0).hypot(to.1 - from.1);
                let steps = (len / spacing).ceil().max(1.0) as usize;
                for s in 0..steps {
                    let f = s as f64 / steps as f64;
                    pts.push((from.0 + f * (to.0 - from.0), from.1 + f * (to.1 - from.1)));
                }
            };
            line(t, e1, &mut pts);
            line(e1, e2, &mut pts);
            line(e2, t, &mut pts);
            for (x, y) in pts {
                b.x.push(x);
                b.y.push(y);
                b.cell.push(w as u32);
            }
            b.ring_start.push(b.x.len() as u32);
        }
        b
    }

    #[test]
    fn five_wedges_meeting_at_a_point_are_one_rosette() {
        let beads = wedges(5, 0.18, 2.0, 0.12, (10.0, 10.0));
        let j = junctions(&beads, 20.0, 0.28);
        assert_eq!(j.len(), 1, "{j:?}");
        assert_eq!(j[0].cells, vec![0, 1, 2, 3, 4]);
        assert!(j[0].is_rosette());
        assert!((j[0].x - 10.0).hypot(j[0].y - 10.0) < 0.2, "{:?}", j[0]);
    }

    #[test]
    fn three_wedges_are_an_ordinary_vertex() {
        let beads = wedges(3, 0.18, 2.0, 0.12, (10.0, 10.0));
        let j = junctions(&beads, 20.0, 0.28);
        assert_eq!(j.len(), 1, "{j:?}");
        assert_eq!(j[0].cells, vec![0, 1, 2]);
        assert!(!j[0].is_rosette());
    }

    #[test]
    fn a_rosette_across_the_periodic_edge_is_found_once() {
        let beads = wedges(6, 0.18, 2.0, 0.12, (0.05, 19.95));
        let j = junctions(&beads, 20.0, 0.28);
        assert_eq!(j.len(), 1, "{j:?}");
        assert_eq!(j[0].cells.len(), 6);
    }

    #[test]
    fn wedges_too_far_apart_meet_nowhere() {
        // A gap of 0.8 between neighbours: the tips are more than the reach from the centre.
        let beads = wedges(5, 0.8, 2.0, 0.12, (10.0, 10.0));
        assert!(junctions(&beads, 20.0, 0.28).is_empty());
    }
}
