//! The cell samples of the window keyed by cell id, so that a changing tissue's cells keep their
//! own tracks across births and ends.

use std::collections::HashMap;

/// Cell centres over the samples: one column per cell id in order of first appearance, NaN
/// where the cell is absent (a row stops at the columns known when it was taken). Ids are
/// never reused and grow with time, so the columns are in id order, and a fixed tissue's
/// track is its `frames x cells` array of centres.
#[derive(Debug, Default)]
pub struct Track {
    /// Step of each sample.
    pub steps: Vec<i64>,
    /// Centres of each sample by column.
    pub rows: Vec<Vec<(f64, f64)>>,
    /// The cell id of each column.
    pub ids: Vec<u32>,
    /// First and last sample in which each column's cell is present.
    pub span: Vec<(usize, usize)>,
    column: HashMap<u32, usize>,
}

impl Track {
    /// Appends the sample at `step` of the cells `ids` (ascending) at `centres`.
    pub fn push(&mut self, step: i64, ids: &[u32], centres: &[(f64, f64)]) {
        let t = self.steps.len();
        for &id in ids {
            if !self.column.contains_key(&id) {
                self.column.insert(id, self.ids.len());
                self.ids.push(id);
                self.span.push((t, t));
            }
        }
        let mut row = vec![(f64::NAN, f64::NAN); self.ids.len()];
        for (&id, &c) in ids.iter().zip(centres) {
            let k = self.column[&id];
            row[k] = c;
            self.span[k].1 = t;
        }
        self.steps.push(step);
        self.rows.push(row);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether the track has no sample.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// The column of cell `id`, if the track has seen it.
    pub fn column_of(&self, id: u32) -> Option<usize> {
        self.column.get(&id).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Columns follow first appearance, rows are NaN where a cell is absent, and spans give
    /// the first and last sample of each.
    #[test]
    fn a_cell_keeps_its_column_across_births_and_ends() {
        let mut t = Track::default();
        t.push(0, &[0, 1], &[(0.0, 0.0), (1.0, 1.0)]);
        t.push(10, &[1, 2, 3], &[(1.5, 1.0), (2.0, 0.0), (3.0, 0.0)]);
        t.push(20, &[2, 3], &[(2.5, 0.0), (3.5, 0.0)]);
        assert_eq!(t.ids, vec![0, 1, 2, 3]);
        assert_eq!(t.rows[0].len(), 2);
        assert!(t.rows[1][0].0.is_nan());
        assert_eq!(t.rows[1][1], (1.5, 1.0));
        assert_eq!(t.rows[2][3], (3.5, 0.0));
        assert_eq!(t.span, vec![(0, 0), (0, 1), (1, 2), (1, 2)]);
        assert_eq!(t.len(), 3);
    }
}
