//! Coordination numbers of one configuration (`docs/model.md` 6).

use super::contacts::{contact_pairs, coordination_from_pairs};
use tissue_ecs_model::tissue::Beads;

/// Coordination number of every cell: the number of other cells with at least one bead pair
/// closer than `rc_adh` (minimum image).
#[must_use]
pub fn coordination(beads: &Beads, side: f64, rc_adh: f64) -> Vec<u32> {
    coordination_from_pairs(&contact_pairs(beads, side, rc_adh), beads.cells())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rings on a triangular lattice, neighbours `gap` apart at their closest: every cell has
    /// exactly six neighbours within rc_adh, and identical shape indices.
    #[test]
    fn triangular_lattice_of_rings_has_z_six() {
        let (m, radius, gap) = (60usize, 1.0, 0.15);
        let a = 2.0 * radius + gap;
        // 7 x 8 cells: 8 rows of height a sqrt(3)/2 nearly match 7 columns of width a, so a
        // square periodic box holds the lattice with rows stretched by 1%.
        let (nx, ny) = (7usize, 8usize);
        let side_x = a * nx as f64;
        let h = a * 3f64.sqrt() / 2.0;
        let side = side_x;
        let scale_y = side / (ny as f64 * h);
        let mut b = Beads {
            ring_start: vec![0],
            ..Beads::default()
        };
        for j in 0..ny {
            for i in 0..nx {
                let cx = a * (i as f64 + 0.5 * (j % 2) as f64);
                let cy = h * scale_y * j as f64;
                let id = (j * nx + i) as u32;
                for k in 0..m {
                    let phi = std::f64::consts::TAU * k as f64 / m as f64;
                    b.x.push(cx + radius * phi.cos());
                    b.y.push(cy + radius * phi.sin());
                    b.cell.push(id);
                }
                b.ring_start.push(b.x.len() as u32);
            }
        }
        // scale_y stretches rows apart by (scale_y - 1) h; keep it small enough for contact.
        assert!(scale_y >= 1.0 && (scale_y - 1.0) * h < 0.1, "{scale_y}");
        let z = coordination(&b, side, 0.28);
        assert!(z.iter().all(|&v| v == 6), "{z:?}");
        let s = tissue_ecs_kernels::geometry::regular_polygon_shape_index(m as u32);
        for a in 0..nx * ny {
            let (x, y) = b.ring(a);
            assert!((tissue_ecs_kernels::geometry::shape_index(x, y) - s).abs() < 1e-9);
        }
    }
}
