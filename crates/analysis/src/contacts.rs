//! The contact graph of a configuration and T1 (neighbour exchange) events over a sequence of
//! graphs.
//!
//! Two cells are in contact when any bead of one is within `rc_adh` of a bead of the other
//! (minimum image), the definition of the coordination number Z.
//!
//! # The T1 rule
//! Contacts flicker: a pair of touching cells can lose and regain its closest bead pair from
//! one frame to the next without anything happening to the tissue. The detector therefore works
//! on a *debounced* graph: a pair's debounced state changes only after its raw state has
//! differed from the debounced one for `persist` consecutive frames, and the change is dated at
//! the first of those frames. A T1 event is a debounced loss of contact `(a, b)` and a debounced
//! gain of contact `(c, d)`, dated at most `persist` frames apart, such that
//! - `c` and `d` both touch `a` and `b` (debounced graph when the loss is confirmed), and
//! - `a` and `b` both touch `c` and `d` (debounced graph when the gain is confirmed),
//!
//! i.e. the four cells form the quadrilateral in which the shared edge switched from `a-b` to
//! `c-d`. Every loss and every gain takes part in at most one event.
//!
//! In a changing tissue ([`T1Detector::push_present`]) a cell enters the debounced graph with
//! the contacts it has in its first frame and leaves it with its contacts after its last: a
//! birth is not a gain of contact and a division or a removal is not a loss, so only changes
//! between cells present on both sides of them count.

use std::collections::{BTreeMap, BTreeSet};

use tissue_ecs_kernels::neighbour::{CellList, NeighbourList, build_verlet_list};
use tissue_ecs_model::tissue::Beads;

/// The full list of bead pairs of different cells within `cutoff` (minimum image in a box of
/// side `side`), as the force kernels use it.
#[must_use]
pub fn inter_cell_list(beads: &Beads, side: f64, cutoff: f64) -> NeighbourList {
    let mut list = NeighbourList::default();
    let mut bins = CellList::default();
    build_verlet_list(
        &mut list,
        &mut bins,
        &beads.x,
        &beads.y,
        &beads.cell,
        side,
        cutoff,
    );
    list
}

/// Pairs `(a, b)`, `a < b`, of cells in contact, sorted.
#[must_use]
pub fn contact_pairs(beads: &Beads, side: f64, rc_adh: f64) -> Vec<(u32, u32)> {
    let list = inter_cell_list(beads, side, rc_adh);
    let mut pairs: Vec<(u32, u32)> = (0..beads.len())
        .flat_map(|i| {
            let a = beads.cell[i];
            let list = &list;
            list.entries(i).filter_map(move |e| {
                let b = beads.cell[list.partner(e).0];
                (a < b).then_some((a, b))
            })
        })
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    pairs
}

/// Coordination number of every one of `cells` cells from its contact pairs.
#[must_use]
pub fn coordination_from_pairs(pairs: &[(u32, u32)], cells: usize) -> Vec<u32> {
    let mut z = vec![0; cells];
    for &(a, b) in pairs {
        z[a as usize] += 1;
        z[b as usize] += 1;
    }
    z
}

/// One neighbour exchange.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct T1Event {
    /// Step at which the lost contact was first seen missing.
    pub step: i64,
    /// Step at which the gained contact was first seen.
    pub gain_step: i64,
    /// The pair that lost contact.
    pub lost: (u32, u32),
    /// The pair that gained contact.
    pub gained: (u32, u32),
}

#[derive(Clone, Debug)]
struct Change {
    frame: usize,
    step: i64,
    pair: (u32, u32),
    /// Cells touching both members of `pair` when the change was confirmed.
    flank: BTreeSet<u32>,
}

/// Streams contact graphs frame by frame and collects T1 events (see the module docs).
#[derive(Clone, Debug)]
pub struct T1Detector {
    persist: usize,
    frame: usize,
    steps: Vec<i64>,
    stable: BTreeSet<(u32, u32)>,
    /// Pairs whose raw state differs from the debounced one: frames in a row and the first.
    pending: BTreeMap<(u32, u32), (usize, usize)>,
    losses: Vec<Change>,
    gains: Vec<Change>,
    events: Vec<T1Event>,
    /// The cells of the last frame fed by [`Self::push_present`], ascending.
    present: Vec<u32>,
}

impl T1Detector {
    /// A detector confirming changes after `persist` (at least 1) frames.
    #[must_use]
    pub fn new(persist: usize) -> Self {
        Self {
            persist: persist.max(1),
            frame: 0,
            steps: Vec::new(),
            stable: BTreeSet::new(),
            pending: BTreeMap::new(),
            losses: Vec::new(),
            gains: Vec::new(),
            events: Vec::new(),
            present: Vec::new(),
        }
    }

    /// Feeds the next frame of a changing tissue: its sorted contact pairs and the ascending ids
    /// of the cells present (see the module docs). With the same cells in every frame this is
    /// [`Self::push`].
    pub fn push_present(&mut self, step: i64, pairs: &[(u32, u32)], cells: &[u32]) {
        if self.frame > 0 && cells != self.present.as_slice() {
            let now: BTreeSet<u32> = cells.iter().copied().collect();
            let before: BTreeSet<u32> = self.present.iter().copied().collect();
            let ended = |p: &(u32, u32)| !now.contains(&p.0) || !now.contains(&p.1);
            self.stable.retain(|p| !ended(p));
            self.pending.retain(|p, _| !ended(p));
            let born = |c: u32| !before.contains(&c);
            self.stable
                .extend(pairs.iter().copied().filter(|p| born(p.0) || born(p.1)));
        }
        self.present.clear();
        self.present.extend_from_slice(cells);
        self.push(step, pairs);
    }

    fn neighbours(&self, a: u32) -> BTreeSet<u32> {
        self.stable
            .iter()
            .filter_map(|&(p, q)| {
                if p == a {
                    Some(q)
                } else if q == a {
                    Some(p)
                } else {
                    None
                }
            })
            .collect()
    }

    fn flank(&self, (a, b): (u32, u32)) -> BTreeSet<u32> {
        let na = self.neighbours(a);
        self.neighbours(b)
            .into_iter()
            .filter(|c| na.contains(c))
            .collect()
    }

    /// Feeds the sorted contact pairs of the next frame, at `step`.
    pub fn push(&mut self, step: i64, pairs: &[(u32, u32)]) {
        self.steps.push(step);
        let now: BTreeSet<(u32, u32)> = pairs.iter().copied().collect();
        if self.frame == 0 {
            self.stable = now;
            self.frame = 1;
            return;
        }
        let f = self.frame;
        self.frame += 1;
        // Pairs differing from the debounced graph now.
        let differing: BTreeSet<(u32, u32)> =
            now.symmetric_difference(&self.stable).copied().collect();
        self.pending.retain(|p, _| differing.contains(p));
        let mut confirmed = Vec::new();
        for &p in &differing {
            let entry = self.pending.entry(p).or_insert((0, f));
            entry.0 += 1;
            if entry.0 >= self.persist {
                confirmed.push((p, entry.1));
            }
        }
        // Apply every confirmed change, then take the flanks on the updated graph.
        for &(p, _) in &confirmed {
            self.pending.remove(&p);
            if now.contains(&p) {
                self.stable.insert(p);
            } else {
                self.stable.remove(&p);
            }
        }
        for (p, first) in confirmed {
            let change = Change {
                frame: first,
                step: self.steps[first],
                pair: p,
                flank: self.flank(p),
            };
            if self.stable.contains(&p) {
                self.gains.push(change);
            } else {
                self.losses.push(change);
            }
        }
        self.match_changes();
        // Changes too old to be matched by anything confirmed later.
        let horizon = f.saturating_sub(2 * self.persist);
        self.losses.retain(|c| c.frame >= horizon);
        self.gains.retain(|c| c.frame >= horizon);
    }

    fn match_changes(&mut self) {
        let mut k = 0;
        while k < self.losses.len() {
            let loss = &self.losses[k];
            let (a, b) = loss.pair;
            let found = self.gains.iter().position(|g| {
                let (c, d) = g.pair;
                g.frame.abs_diff(loss.frame) <= self.persist
                    && loss.flank.contains(&c)
                    && loss.flank.contains(&d)
                    && g.flank.contains(&a)
                    && g.flank.contains(&b)
            });
            if let Some(j) = found {
                let gain = self.gains.remove(j);
                let loss = self.losses.remove(k);
                self.events.push(T1Event {
                    step: loss.step,
                    gain_step: gain.step,
                    lost: loss.pair,
                    gained: gain.pair,
                });
            } else {
                k += 1;
            }
        }
    }

    /// The events found so far, in the order they were confirmed.
    #[must_use]
    pub fn events(&self) -> &[T1Event] {
        &self.events
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cells 0 and 1 share an edge, flanked by 2 and 3; cells 4 and 5 are bystanders touching
    /// 2 and 3.
    fn before() -> Vec<(u32, u32)> {
        vec![(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 4), (3, 5)]
    }

    fn after() -> Vec<(u32, u32)> {
        vec![(0, 2), (0, 3), (1, 2), (1, 3), (2, 3), (2, 4), (3, 5)]
    }

    fn run(frames: &[Vec<(u32, u32)>], persist: usize) -> Vec<T1Event> {
        let mut d = T1Detector::new(persist);
        for (k, f) in frames.iter().enumerate() {
            let mut f = f.clone();
            f.sort_unstable();
            d.push(100 * k as i64, &f);
        }
        d.events().to_vec()
    }

    #[test]
    fn a_scripted_neighbour_swap_is_one_event_with_the_right_cells() {
        let mut frames = vec![before(); 5];
        frames.extend(vec![after(); 6]);
        let e = run(&frames, 3);
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].lost, (0, 1));
        assert_eq!(e[0].gained, (2, 3));
        assert_eq!((e[0].step, e[0].gain_step), (500, 500));
    }

    /// The swap with an intermediate frame where neither edge is there (a four-fold vertex):
    /// still one event, the loss and the gain one frame apart.
    #[test]
    fn a_swap_through_a_four_fold_vertex_is_one_event() {
        let mut frames = vec![before(); 5];
        let mut vertex = before();
        vertex.retain(|&p| p != (0, 1));
        frames.push(vertex);
        frames.extend(vec![after(); 6]);
        let e = run(&frames, 3);
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!((e[0].step, e[0].gain_step), (500, 600));
    }

    #[test]
    fn flickering_contacts_are_not_events() {
        let mut frames = vec![before(); 5];
        // The swap appears for two frames and reverts: shorter than persist = 3.
        frames.extend(vec![after(); 2]);
        frames.extend(vec![before(); 4]);
        // The shared edge flickers off for one frame, the flank pair on for one.
        let mut off = before();
        off.retain(|&p| p != (0, 1));
        frames.push(off);
        frames.extend(vec![before(); 4]);
        assert!(run(&frames, 3).is_empty());
        // With persist = 1 the same sequence has a swap and its reversal (the one-frame gap in
        // the shared edge loses and regains the same pair: no swap).
        assert_eq!(run(&frames, 1).len(), 2, "swap, swap back");
    }

    /// A lost contact whose new contact is between cells that do not flank it is not a T1.
    #[test]
    fn unrelated_loss_and_gain_are_not_an_event() {
        let mut frames = vec![before(); 4];
        let mut changed = before();
        changed.retain(|&p| p != (0, 1));
        changed.push((4, 5));
        frames.extend(vec![changed; 6]);
        assert!(run(&frames, 3).is_empty());
    }

    /// A cell that divides in a frame of its own: cell 0 of `before` gives way to daughters 6
    /// and 7 that take its contacts between them, with 6-7 a new contact. Neither the mother's
    /// lost contacts nor the daughters' new ones are a T1; a swap among the daughters and their
    /// neighbours afterwards is.
    #[test]
    fn births_and_ends_are_not_neighbour_exchanges() {
        let cells_before: Vec<u32> = (0..6).collect();
        let cells_after: Vec<u32> = (1..8).collect();
        let divided = vec![
            (1, 6),
            (1, 7),
            (2, 6),
            (3, 7),
            (2, 4),
            (3, 5),
            (6, 7),
            (1, 2),
            (1, 3),
        ];
        let mut d = T1Detector::new(3);
        let mut step = 0;
        let mut feed = |d: &mut T1Detector, pairs: &[(u32, u32)], cells: &[u32]| {
            let mut p = pairs.to_vec();
            p.sort_unstable();
            d.push_present(step, &p, cells);
            step += 100;
        };
        for _ in 0..5 {
            feed(&mut d, &before(), &cells_before);
        }
        for _ in 0..6 {
            feed(&mut d, &divided, &cells_after);
        }
        assert!(d.events().is_empty(), "{:?}", d.events());
        // The daughters then lose their shared edge to the pair that flanks it, 2 and 3: one
        // exchange.
        let mut swapped = divided.clone();
        swapped.retain(|&p| p != (6, 7));
        swapped.extend([(2, 7), (3, 6), (2, 3)]);
        for _ in 0..6 {
            feed(&mut d, &swapped, &cells_after);
        }
        assert_eq!(d.events().len(), 1, "{:?}", d.events());
        assert_eq!((d.events()[0].lost, d.events()[0].gained), ((6, 7), (2, 3)));
        // Without the rule the same frames are full of changes: the division's own contacts
        // would be losses and gains.
        let mut plain = T1Detector::new(3);
        let mut k = 0;
        for pairs in std::iter::repeat_n(before(), 5).chain(std::iter::repeat_n(divided.clone(), 6))
        {
            let mut p = pairs.clone();
            p.sort_unstable();
            plain.push(k, &p);
            k += 100;
        }
        assert!(plain.losses.len() + plain.gains.len() + plain.events.len() > 0);
    }

    #[test]
    fn coordination_counts_both_ends() {
        assert_eq!(
            coordination_from_pairs(&before(), 6),
            vec![3, 3, 3, 3, 1, 1]
        );
    }
}
