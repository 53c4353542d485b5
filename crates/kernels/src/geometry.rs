//! Ring geometry on unwrapped coordinates: centre, area, perimeter, shape index, bond tension
//! (`docs/model.md` section 6).

/// Mean bead position of the beads `x`, `y` of one ring (the cell centre).
#[must_use]
pub fn centre(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n)
}

/// Signed area of the polygon (shoelace), positive for a counter-clockwise ring. Computed
/// relative to the first bead so that large unwrapped coordinates lose no precision.
#[must_use]
pub fn area(x: &[f64], y: &[f64]) -> f64 {
    let (x0, y0) = (x[0], y[0]);
    let n = x.len();
    let mut s = 0.0;
    for i in 0..n {
        let j = if i + 1 == n { 0 } else { i + 1 };
        s += (x[i] - x0) * (y[j] - y0) - (x[j] - x0) * (y[i] - y0);
    }
    0.5 * s
}

/// Length of every bond of the ring in order: bond `i` joins beads `i` and `i + 1`, the last
/// closes the ring.
pub fn bond_lengths<'a>(x: &'a [f64], y: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
    let n = x.len();
    (0..n).map(move |i| {
        let j = if i + 1 == n { 0 } else { i + 1 };
        (x[j] - x[i]).hypot(y[j] - y[i])
    })
}

/// Perimeter: sum of bond lengths, closing bond included.
#[must_use]
pub fn perimeter(x: &[f64], y: &[f64]) -> f64 {
    bond_lengths(x, y).sum()
}

/// Sum over bonds of the edge tension `T_i = |l_i - l0|`.
#[must_use]
pub fn tension_sum(x: &[f64], y: &[f64], l0: f64) -> f64 {
    bond_lengths(x, y).map(|l| (l - l0).abs()).sum()
}

/// Shape index `P / sqrt(A)`.
#[must_use]
pub fn shape_index(x: &[f64], y: &[f64]) -> f64 {
    perimeter(x, y) / area(x, y).abs().sqrt()
}

/// Shape index of a regular `m`-gon, `2 sqrt(m tan(pi / m))`.
#[must_use]
pub fn regular_polygon_shape_index(m: u32) -> f64 {
    2.0 * (f64::from(m) * (std::f64::consts::PI / f64::from(m)).tan()).sqrt()
}

/// Distance of the point (x, y) to the nearest wall of the box `[0, side]^2`.
#[must_use]
pub fn wall_distance(x: f64, y: f64, side: f64) -> f64 {
    x.min(side - x).min(y.min(side - y))
}

/// The side neighbour searches use for a cut-off `cutoff` in a box of side `side`: `side` when
/// periodic; for rigid walls a box padded by more than the cut-off, so that the minimum-image
/// search never pairs beads across a wall.
#[must_use]
pub fn search_side(side: f64, rigid: bool, cutoff: f64) -> f64 {
    if rigid {
        side + 2.0 * cutoff + 1.0
    } else {
        side
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_and_regular_polygons() {
        let (x, y) = ([10.0, 11.0, 11.0, 10.0], [5.0, 5.0, 6.0, 6.0]);
        assert!((area(&x, &y) - 1.0).abs() < 1e-15);
        assert!((perimeter(&x, &y) - 4.0).abs() < 1e-15);
        assert!((shape_index(&x, &y) - 4.0).abs() < 1e-15);
        assert!((regular_polygon_shape_index(6) - 3.7224).abs() < 1e-4);
        assert!((regular_polygon_shape_index(5) - 3.8119).abs() < 1e-4);
        assert!((regular_polygon_shape_index(50) - 3.5472).abs() < 1e-4);
        let xr: Vec<f64> = x.iter().rev().copied().collect();
        let yr: Vec<f64> = y.iter().rev().copied().collect();
        assert!((area(&xr, &yr) + 1.0).abs() < 1e-15);
    }
}
