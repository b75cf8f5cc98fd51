//! A base triangle's vertices as lattice keys, and where they were added
//! lately, for the passes over its leaves that balance and check them.
//!
//! Input: the keys a tree sees (its corners, interior vertices and the
//! points on its sides) and its leaf count. Output: a set answering "is
//! this key a vertex", and per kind of pass a coarse grid of the lattice
//! cells where keys were added since that kind's last pass began.
//!
//! Why: a leaf's drawing — and so what a balance or check pass decides for
//! it — depends only on the vertices on its sides. A leaf whose bounding
//! box holds no cell marked since the last pass of the same kind has the
//! sides it had then, and the pass would decide as it did: it is passed
//! over. Most passes split a few leaves among thousands, and the next pass
//! looked at every leaf again to find the few next to them: on the Blender
//! peer job, 5.3 balance and check looks per leaf, 2.1 with the grids
//! (repair check 0.211 -> 0.143 s, 2 threads, medians of 10 interleaved
//! runs; output bytes unchanged).
//!
//! Invariants: every key added is marked in every grid, except side points
//! already present; a split's midpoints are marked even when present, so
//! that its children, whose corners they are, are looked at. Grids start
//! fully marked, so each kind's first pass looks at every leaf.

use crate::key_map::KeySet;
use crate::lattice::{self, Key};

/// The kinds of passes, each with its own marks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pass {
    Balance,
    Check,
}

/// A tree's vertex keys and where they changed.
#[derive(Clone, Debug)]
pub struct VertexKeys {
    set: KeySet,
    /// Per kind of pass, the cells of keys added since it last began.
    fresh: [Cells; 2],
    /// The running pass's: the fresh cells it began with, and those of
    /// keys added since (later leaves of the pass see them).
    current: Cells,
}

impl VertexKeys {
    /// `set` for a tree of `leaves` leaves, every cell marked.
    pub fn new(set: KeySet, leaves: usize) -> Self {
        let cells = Cells::new(leaves);
        VertexKeys { set, fresh: [cells.clone(), cells.clone()], current: cells }
    }

    /// Whether `k` is a vertex.
    #[inline]
    pub fn contains(&self, k: Key) -> bool {
        self.set.contains(k)
    }

    /// How many vertices the tree sees.
    pub fn count(&self) -> usize {
        self.set.len()
    }

    /// The keys, for registering new interior vertices.
    pub(crate) fn set_mut(&mut self) -> &mut KeySet {
        &mut self.set
    }

    /// Adds a split's midpoints, marking them whether or not they were
    /// vertices already (the split's children must be looked at).
    pub fn add_split(&mut self, mid: [Key; 3]) {
        for m in mid {
            self.set.insert(m);
            self.mark(m);
        }
    }

    /// Adds side points, marking those that are new.
    pub fn add_points(&mut self, points: impl Iterator<Item = Key>) {
        for k in points {
            if self.set.insert(k) {
                self.mark(k);
            }
        }
    }

    fn mark(&mut self, k: Key) {
        self.fresh.iter_mut().for_each(|c| c.mark(k));
        self.current.mark(k);
    }

    /// Begins a pass of kind `pass`: its fresh cells become the running
    /// pass's, and start over.
    pub fn begin(&mut self, pass: Pass) {
        let fresh = &mut self.fresh[pass as usize];
        std::mem::swap(&mut self.current, fresh);
        fresh.clear();
    }

    /// Whether `leaf`'s sides may hold keys added since the running pass's
    /// kind last began (then the pass must look at it).
    pub fn touched(&self, leaf: &[Key; 3]) -> bool {
        self.current.touches(leaf)
    }
}

/// A coarse grid over a base triangle's lattice: `side + 1` cells a row
/// (the lattice runs from 0 to N inclusive), each `2^shift` units wide.
#[derive(Clone, Debug)]
struct Cells {
    shift: u32,
    row: usize,
    bits: Vec<u64>,
    /// The bounding box, `[a0, a1, b0, b1]` in cells, of the cells marked
    /// since the last clear ([`EMPTY_SPAN`] when none is).
    span: [u32; 4],
    /// Every cell marked (before the first pass).
    all: bool,
}

/// No cell: a [`Cells::span`] that every mark widens.
const EMPTY_SPAN: [u32; 4] = [u32::MAX, 0, u32::MAX, 0];

/// Cells a side at most: 65 x 65 bits, about half a kilobyte a grid.
const MAX_SIDE: u32 = 64;

impl Cells {
    /// About one cell per leaf, for a tree of `leaves` leaves.
    fn new(leaves: usize) -> Self {
        let side = ((leaves as f64).sqrt().ceil() as u32).next_power_of_two().clamp(1, MAX_SIDE);
        let row = side as usize + 1;
        Cells {
            shift: lattice::MAX_LEVEL - side.ilog2(),
            row,
            bits: vec![0; (row * row).div_ceil(64)],
            span: EMPTY_SPAN,
            all: true,
        }
    }

    fn cell(&self, a: u32, b: u32) -> usize {
        (b >> self.shift) as usize * self.row + (a >> self.shift) as usize
    }

    fn mark(&mut self, k: Key) {
        if !self.all {
            let (a, b) = lattice::coords(k);
            let c = self.cell(a, b);
            self.bits[c / 64] |= 1 << (c % 64);
            let (a, b) = (a >> self.shift, b >> self.shift);
            let s = &mut self.span;
            *s = [s[0].min(a), s[1].max(a), s[2].min(b), s[3].max(b)];
        }
    }

    fn clear(&mut self) {
        if self.marked() {
            self.bits.fill(0);
        }
        self.span = EMPTY_SPAN;
        self.all = false;
    }

    /// Whether a marked cell meets `leaf`'s bounding box (which holds its
    /// sides). A box off the marked cells' own box is passed over first:
    /// 1.9 M of the 3.2 M grid tests on the Blender peer job (the error
    /// mode's 5.3 M looks; callgrind 6.40 -> 6.26 G, the budget mode
    /// 11.94 -> 11.57 G). Most leaves span a cell or two a row: a row's
    /// span is one range of bits, tested a word at a time.
    #[inline]
    fn touches(&self, leaf: &[Key; 3]) -> bool {
        if self.all {
            return true;
        }
        if !self.marked() {
            return false;
        }
        let [p, q, r] = leaf.map(lattice::coords);
        let (a0, a1) = (p.0.min(q.0).min(r.0) >> self.shift, p.0.max(q.0).max(r.0) >> self.shift);
        let (b0, b1) = (p.1.min(q.1).min(r.1) >> self.shift, p.1.max(q.1).max(r.1) >> self.shift);
        let s = self.span;
        if a1 < s[0] || a0 > s[1] || b1 < s[2] || b0 > s[3] {
            return false;
        }
        (b0..=b1).any(|b| {
            let start = b as usize * self.row;
            self.any_marked(start + a0 as usize, start + a1 as usize)
        })
    }

    /// Whether a cell was marked since the last clear.
    fn marked(&self) -> bool {
        self.span != EMPTY_SPAN
    }

    /// Whether a cell of `lo..=hi` is marked.
    fn any_marked(&self, lo: usize, hi: usize) -> bool {
        let (w0, w1) = (lo / 64, hi / 64);
        let (first, last) = (!0u64 << (lo % 64), !0u64 >> (63 - hi % 64));
        if w0 == w1 {
            return self.bits[w0] & first & last != 0;
        }
        self.bits[w0] & first != 0 || self.bits[w0 + 1..w1].iter().any(|&w| w != 0) || self.bits[w1] & last != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::{key, N};

    #[test]
    fn a_pass_sees_what_was_added_since_its_kind_last_began() {
        let mut keys = VertexKeys::new(lattice::CORNERS.into_iter().collect(), 1024);
        let (near, far) =
            ([key(0, 0), key(N / 32, 0), key(0, N / 32)], [key(N / 2, 0), key(N / 2 + N / 32, 0), key(N / 2, N / 32)]);
        // The first pass of each kind looks at everything.
        keys.begin(Pass::Balance);
        assert!(keys.touched(&near) && keys.touched(&far));
        keys.begin(Pass::Balance);
        assert!(!keys.touched(&near) && !keys.touched(&far));
        // A split near the first leaf, during a check pass: the check's
        // later leaves and the next balance see it; the balance after
        // that does not.
        keys.begin(Pass::Check);
        keys.begin(Pass::Check);
        keys.add_split([key(N / 64, 0), key(N / 64, N / 64), key(0, N / 64)]);
        assert!(keys.touched(&near) && !keys.touched(&far));
        keys.begin(Pass::Balance);
        assert!(keys.touched(&near) && !keys.touched(&far));
        keys.begin(Pass::Balance);
        assert!(!keys.touched(&near));
        keys.begin(Pass::Check);
        assert!(keys.touched(&near), "added during the check's last pass");
        // Side points already present mark nothing.
        keys.begin(Pass::Check);
        keys.add_points([key(N / 64, 0), key(N / 2 + N / 64, 0)].into_iter());
        assert!(!keys.touched(&near) && keys.touched(&far));
        assert!(keys.contains(key(N / 2 + N / 64, 0)) && !keys.contains(key(3, 3)));
    }

    #[test]
    fn marks_are_found_at_the_edges_of_their_bounding_box() {
        // Two marked cells far apart: leaves touching either are found,
        // leaves a cell beyond the box they span, or between them, are not.
        let mut cells = Cells::new(1 << 12);
        cells.clear();
        let w = 1u32 << cells.shift;
        let (c0, c1) = ((3, 5), (9, 7));
        cells.mark(key(c0.0 * w + 1, c0.1 * w + 1));
        cells.mark(key(c1.0 * w + 1, c1.1 * w + 1));
        let leaf =
            |(a, b): (u32, u32)| [key(a * w + 2, b * w + 2), key(a * w + 3, b * w + 2), key(a * w + 2, b * w + 3)];
        assert!(cells.touches(&leaf(c0)) && cells.touches(&leaf(c1)));
        for outside in [(2, 5), (3, 4), (10, 7), (9, 8), (6, 6)] {
            assert!(!cells.touches(&leaf(outside)), "{outside:?}");
        }
        // A leaf spanning from outside the box into a marked cell.
        assert!(cells.touches(&[key(2 * w, 5 * w + 1), key(3 * w + 1, 5 * w + 1), key(2 * w, 6 * w)]));
        cells.clear();
        assert!(!cells.touches(&leaf(c0)));
    }

    #[test]
    fn small_trees_have_small_grids_and_every_key_has_a_cell() {
        let mut cells = Cells::new(1);
        cells.clear();
        assert_eq!(cells.bits.len(), 1);
        for k in lattice::CORNERS.into_iter().chain([key(N / 2, N / 2), key(N - 1, 1)]) {
            cells.mark(k);
        }
        assert!(cells.touches(&lattice::CORNERS));
        let mut big = Cells::new(1 << 20);
        big.clear();
        big.mark(key(N, 0));
        big.mark(key(0, N));
        assert!(big.touches(&[key(N - 1, 0), key(N, 0), key(N - 1, 1)]));
        assert!(!big.touches(&[key(0, 0), key(1, 0), key(0, 1)]));
    }
}
