//! Periodic Voronoi tessellation of cell centres and the hexatic order parameter.
//!
//! The centres are wrapped into the box and inserted into a Delaunay triangulation
//! ([`spade`]) together with their periodic images within a margin of the box; the Voronoi cell
//! of an original centre is the polygon of the circumcentres of its Delaunay triangles, and its
//! Voronoi neighbours are its Delaunay neighbours (images included, so a cell next to the
//! boundary has its neighbours on the other side).
//!
//! The hexatic order of cell `j` is `psi6_j = (1/n_j) sum_k exp(6 i theta_jk)` over its `n_j`
//! Voronoi neighbours `k`, `theta_jk` the angle of the bond from `j` to `k`.

use spade::{DelaunayTriangulation, Point2, Triangulation};

/// The Voronoi cell of one centre. With walls ([`bounded_voronoi`]) the sides along a wall
/// count in `sides` but not among the neighbours.
#[derive(Clone, Debug, PartialEq)]
pub struct VoronoiCell {
    /// Number of sides (= Voronoi neighbours).
    pub sides: u32,
    /// Polygon area.
    pub area: f64,
    /// Polygon perimeter.
    pub perimeter: f64,
    /// Neighbouring cells (indices into the centres; a cell appears twice if two of its images
    /// border this one, which happens only in tiny boxes).
    pub neighbours: Vec<u32>,
    /// Hexatic order `psi6` as (real, imaginary).
    pub psi6: (f64, f64),
}

impl VoronoiCell {
    /// Shape index `P / sqrt(A)` of the polygon.
    #[must_use]
    pub fn shape_index(&self) -> f64 {
        self.perimeter / self.area.sqrt()
    }
}

/// Why a tessellation failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum VoronoiError {
    /// A centre outside a bounded box.
    #[error("the centre of cell {0} is outside the box")]
    Outside(usize),
    /// The triangulation refused a centre (not finite).
    #[error("centre of cell {cell} at ({}, {}): {message}", .at.0, .at.1)]
    Insert {
        /// The cell.
        cell: u32,
        /// Its centre.
        at: (f64, f64),
        /// The triangulation's message.
        message: String,
    },
    /// Two centres at the same point: the cell, and the cell already there.
    #[error("cell {0} has its centre at the same point as cell {1}")]
    Coincident(usize, u32),
    /// A Voronoi cell reaches the edge of the image region.
    #[error(
        "the Voronoi cell of cell {0} is open: its centres are too sparse for the image margin"
    )]
    Open(usize),
}

/// Voronoi cells of `centres` (any unwrapped coordinates) in the periodic box `lx x ly`.
///
/// Images are inserted within `min(L/2, 4 L / sqrt(N))` of each side, several typical
/// spacings, which is enough for a space-filling tissue; when a cell is still open (centres
/// clustered in a dilute tissue) the tessellation is redone with all eight image boxes.
///
/// # Errors
/// Non-finite centres, two centres at the same point, or a Voronoi cell that reaches the edge
/// of the image region (centres so unevenly spread that the margin does not cover it).
pub fn periodic_voronoi(
    centres: &[(f64, f64)],
    lx: f64,
    ly: f64,
) -> Result<Vec<VoronoiCell>, VoronoiError> {
    let n = centres.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    let frac = (4.0 / (n as f64).sqrt()).min(0.5);
    periodic_with_margin(centres, lx, ly, frac).or_else(|e| {
        if matches!(e, VoronoiError::Open(_)) {
            // Centres clustered unevenly (a dilute tissue): every image, which closes every cell.
            periodic_with_margin(centres, lx, ly, 1.0)
        } else {
            Err(e)
        }
    })
}

/// [`periodic_voronoi`] with images within `frac` box lengths of each side.
fn periodic_with_margin(
    centres: &[(f64, f64)],
    lx: f64,
    ly: f64,
    frac: f64,
) -> Result<Vec<VoronoiCell>, VoronoiError> {
    let n = centres.len();
    let (mx, my) = (frac * lx, frac * ly);
    let wrapped: Vec<(f64, f64)> = centres
        .iter()
        .map(|&(x, y)| (x.rem_euclid(lx), y.rem_euclid(ly)))
        .collect();
    let shifts = [
        (0.0, 0.0),
        (-1.0, -1.0),
        (0.0, -1.0),
        (1.0, -1.0),
        (-1.0, 0.0),
        (1.0, 0.0),
        (-1.0, 1.0),
        (0.0, 1.0),
        (1.0, 1.0),
    ];
    let mut points = Vec::with_capacity(4 * n);
    for (s, &(sx, sy)) in shifts.iter().enumerate() {
        for (a, &(x, y)) in wrapped.iter().enumerate() {
            let (px, py) = (x + sx * lx, y + sy * ly);
            if s > 0 && (px < -mx || px > lx + mx || py < -my || py > ly + my) {
                continue;
            }
            points.push((px, py, a as u32));
        }
    }
    tessellate(&points, n, (lx * ly / n as f64).sqrt())
}

/// Voronoi cells of `centres` inside the box `[0, l] x [0, l]` with walls: every centre is
/// mirrored across the four walls (and the four corners), so the cells are clipped exactly at
/// the walls and their areas sum to `l^2`. Neighbours are other cells only (not mirror images).
///
/// # Errors
/// A centre outside the box, or two centres at the same point.
pub fn bounded_voronoi(centres: &[(f64, f64)], l: f64) -> Result<Vec<VoronoiCell>, VoronoiError> {
    let n = centres.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    if let Some(a) = centres
        .iter()
        .position(|&(x, y)| !(0.0..=l).contains(&x) || !(0.0..=l).contains(&y))
    {
        return Err(VoronoiError::Outside(a));
    }
    let mut points = Vec::with_capacity(9 * n);
    let mirror = |v: f64, k: i32| match k {
        -1 => -v,
        1 => 2.0 * l - v,
        _ => v,
    };
    for (kx, ky) in [
        (0, 0),
        (-1, 0),
        (1, 0),
        (0, -1),
        (0, 1),
        (-1, -1),
        (1, -1),
        (-1, 1),
        (1, 1),
    ] {
        for (a, &(x, y)) in centres.iter().enumerate() {
            let owner = if (kx, ky) == (0, 0) {
                a as u32
            } else {
                u32::MAX
            };
            points.push((mirror(x, kx), mirror(y, ky), owner));
        }
    }
    tessellate(&points, n, l / (n as f64).sqrt())
}

/// Delaunay triangulation of `points` (x, y, owner; the first `n` are the originals, in order;
/// owner `u32::MAX` marks a mirror image that is no cell's neighbour) and the Voronoi cells of
/// the originals. `spacing` sets the tolerance of zero-length edges.
fn tessellate(
    points: &[(f64, f64, u32)],
    n: usize,
    spacing: f64,
) -> Result<Vec<VoronoiCell>, VoronoiError> {
    let mut tri: DelaunayTriangulation<Point2<f64>> = DelaunayTriangulation::new();
    let mut owner: Vec<u32> = Vec::with_capacity(points.len());
    let mut originals = Vec::with_capacity(n);
    for (k, &(px, py, a)) in points.iter().enumerate() {
        let before = tri.num_vertices();
        let h = tri
            .insert(Point2::new(px, py))
            .map_err(|e| VoronoiError::Insert {
                cell: a,
                at: (px, py),
                message: format!("{e:?}"),
            })?;
        if tri.num_vertices() == before {
            let cell = if a == u32::MAX {
                k % n.max(1)
            } else {
                a as usize
            };
            return Err(VoronoiError::Coincident(cell, owner[h.index()]));
        }
        debug_assert_eq!(h.index(), owner.len());
        owner.push(a);
        if k < n {
            originals.push(h);
        }
    }
    let mut cells = Vec::with_capacity(n);
    for (a, &h) in originals.iter().enumerate() {
        let v = tri.vertex(h);
        let p = v.position();
        let mut corners = Vec::new();
        let mut across = Vec::new();
        for e in v.out_edges() {
            let face = e.face().as_inner().ok_or(VoronoiError::Open(a))?;
            let c = face.circumcenter();
            corners.push((c.x, c.y));
            let q = e.to().position();
            across.push((owner[e.to().fix().index()], (q.y - p.y).atan2(q.x - p.x)));
        }
        // The Voronoi edge dual to Delaunay edge k joins the corners of faces k-1 and k; a
        // neighbour counts only if that edge has positive length (four cocircular centres, as
        // on a square lattice, give a diagonal Delaunay edge with a zero-length dual).
        let k = corners.len();
        let eps = 1e-9 * spacing;
        let (mut area, mut perimeter) = (0.0, 0.0);
        let mut neighbours = Vec::new();
        let (mut re, mut im) = (0.0, 0.0);
        for i in 0..k {
            let (x0, y0) = corners[(i + k - 1) % k];
            let (x1, y1) = corners[i];
            area += x0 * y1 - x1 * y0;
            let len = (x1 - x0).hypot(y1 - y0);
            perimeter += len;
            if len > eps {
                let (b, theta) = across[i];
                if b != u32::MAX {
                    neighbours.push(b);
                    re += (6.0 * theta).cos();
                    im += (6.0 * theta).sin();
                }
            }
        }
        let nk = (neighbours.len() as f64).max(1.0);
        let sides = (0..k)
            .filter(|&i| {
                let (x0, y0) = corners[(i + k - 1) % k];
                let (x1, y1) = corners[i];
                (x1 - x0).hypot(y1 - y0) > eps
            })
            .count();
        cells.push(VoronoiCell {
            sides: sides as u32,
            area: 0.5 * area.abs(),
            perimeter,
            neighbours,
            psi6: (re / nk, im / nk),
        });
    }
    Ok(cells)
}

/// Mean of `|psi6_j|` over cells, and the global order `|mean_j psi6_j|`.
#[must_use]
pub fn hexatic_order(cells: &[VoronoiCell]) -> (f64, f64) {
    let n = cells.len() as f64;
    let modulus = cells.iter().map(|c| c.psi6.0.hypot(c.psi6.1)).sum::<f64>() / n;
    let re = cells.iter().map(|c| c.psi6.0).sum::<f64>() / n;
    let im = cells.iter().map(|c| c.psi6.1).sum::<f64>() / n;
    (modulus, re.hypot(im))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A perfect triangular lattice filling a periodic box: regular hexagons, shape index
    /// `sqrt(8 sqrt 3) = 3.7224`, `|psi6| = 1`, areas summing to the box.
    #[test]
    fn triangular_lattice_gives_regular_hexagons() {
        let (nx, ny, a) = (12usize, 14usize, 1.3);
        let h = a * 3f64.sqrt() / 2.0;
        let (lx, ly) = (nx as f64 * a, ny as f64 * h);
        let mut centres = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                // An offset so no centre sits on the box edge, and a whole-box shift on some
                // to check that unwrapped input is wrapped.
                let x = a * (i as f64 + 0.5 * (j % 2) as f64) + 0.37 + lx * (i % 3) as f64;
                centres.push((x, h * j as f64 + 0.21 - ly * (j % 2) as f64));
            }
        }
        let cells = periodic_voronoi(&centres, lx, ly).unwrap();
        let expected = (8.0 * 3f64.sqrt()).sqrt();
        assert!((expected - 3.7224).abs() < 1e-4);
        let mut total = 0.0;
        for c in &cells {
            assert_eq!(c.sides, 6);
            assert!(
                (c.shape_index() - expected).abs() < 1e-6,
                "{}",
                c.shape_index()
            );
            assert!((c.psi6.0.hypot(c.psi6.1) - 1.0).abs() < 1e-9);
            total += c.area;
        }
        assert!((total - lx * ly).abs() < 1e-6 * lx * ly);
        let (modulus, global) = hexatic_order(&cells);
        assert!((modulus - 1.0).abs() < 1e-9 && (global - 1.0).abs() < 1e-9);
    }

    /// Sixteen centres bunched in one corner of a large box (a dilute tissue): the image margin
    /// alone leaves cells open, every image closes them, and the cells still tile the torus.
    #[test]
    fn clustered_centres_in_a_large_box_still_tile_it() {
        let (lx, ly) = (40.0, 40.0);
        let centres: Vec<(f64, f64)> = (0..16)
            .map(|k| {
                (
                    1.0 + 1.1 * (k % 4) as f64 + 0.05 * k as f64,
                    1.0 + 0.9 * (k / 4) as f64,
                )
            })
            .collect();
        assert!(
            periodic_with_margin(&centres, lx, ly, 0.5)
                .unwrap_err()
                .to_string()
                .contains("is open")
        );
        let cells = periodic_voronoi(&centres, lx, ly).unwrap();
        let total: f64 = cells.iter().map(|c| c.area).sum();
        assert!((total - lx * ly).abs() < 1e-6 * lx * ly, "{total}");
    }

    /// A square lattice: squares of shape index 4, psi6 = 0 (the four bonds give exp(6 i k pi/2) = +1, -1, +1, -1).
    #[test]
    fn square_lattice_gives_squares() {
        let n = 10;
        let centres: Vec<(f64, f64)> = (0..n * n)
            .map(|k| ((k % n) as f64 + 0.5, (k / n) as f64 + 0.5))
            .collect();
        // Four cocircular centres per square corner: the triangulation picks a diagonal whose
        // dual Voronoi edge has zero length; it is not a side and not a neighbour.
        let cells = periodic_voronoi(&centres, n as f64, n as f64).unwrap();
        for c in &cells {
            assert_eq!(c.sides, 4);
            assert!((c.shape_index() - 4.0).abs() < 1e-9);
            assert!(c.psi6.0.hypot(c.psi6.1) < 1e-9, "{:?}", c.psi6);
            assert!((c.area - 1.0).abs() < 1e-9);
            assert!((c.perimeter - 4.0).abs() < 1e-9);
        }
    }

    /// A square lattice in a walled box: every cell is a square of side 1 (the walls clip the
    /// outer ones exactly), areas sum to the box; a corner cell has 2 neighbours, an edge cell 3,
    /// an inner cell 4.
    #[test]
    fn bounded_voronoi_clips_at_the_walls() {
        let n = 6;
        let centres: Vec<(f64, f64)> = (0..n * n)
            .map(|k| ((k % n) as f64 + 0.5, (k / n) as f64 + 0.5))
            .collect();
        let cells = bounded_voronoi(&centres, n as f64).unwrap();
        for (k, c) in cells.iter().enumerate() {
            assert!((c.area - 1.0).abs() < 1e-9, "{k}: {}", c.area);
            assert_eq!(c.sides, 4);
            let (i, j) = (k % n, k / n);
            let edges = usize::from(i == 0 || i == n - 1) + usize::from(j == 0 || j == n - 1);
            assert_eq!(c.neighbours.len(), 4 - edges, "{k}");
        }
        // Random centres: the cells tile the box.
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let centres: Vec<(f64, f64)> = (0..200)
            .map(|_| (rng.random::<f64>() * 15.0, rng.random::<f64>() * 15.0))
            .collect();
        let total: f64 = bounded_voronoi(&centres, 15.0)
            .unwrap()
            .iter()
            .map(|c| c.area)
            .sum();
        assert!((total - 225.0).abs() < 1e-6, "{total}");
        assert!(bounded_voronoi(&[(1.0, 16.0)], 15.0).is_err());
    }

    #[test]
    fn coincident_centres_are_an_error() {
        let e = periodic_voronoi(&[(1.0, 1.0), (3.0, 2.0), (1.0, 1.0)], 5.0, 5.0).unwrap_err();
        assert!(e.to_string().contains("same point"), "{e}");
    }

    /// Random centres: the Voronoi cells tile the box (areas sum to L^2) and the neighbour
    /// relation is symmetric.
    #[test]
    fn random_centres_tile_the_box() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let side = 20.0;
        let centres: Vec<(f64, f64)> = (0..300)
            .map(|_| (rng.random::<f64>() * side, rng.random::<f64>() * side))
            .collect();
        let cells = periodic_voronoi(&centres, side, side).unwrap();
        let total: f64 = cells.iter().map(|c| c.area).sum();
        assert!((total - side * side).abs() < 1e-6, "{total}");
        for (a, c) in cells.iter().enumerate() {
            for &b in &c.neighbours {
                assert!(cells[b as usize].neighbours.contains(&(a as u32)));
            }
        }
        let mean_sides = cells.iter().map(|c| f64::from(c.sides)).sum::<f64>() / 300.0;
        assert!(
            (mean_sides - 6.0).abs() < 1e-9,
            "Euler: mean sides 6, got {mean_sides}"
        );
    }
}
