//! A map from lattice keys to `u32`: the per-base-triangle vertex look-ups
//! of subdivision and of the balance and check passes.
//!
//! Input: keys ([`crate::lattice::Key`]: `a | b << 16`, never `u32::MAX`)
//! and values. Output: the value of a key, or whether it is present.
//!
//! Why not `FxHashMap`: these look-ups are the largest part of subdivision
//! (finding each leaf's side chains probes a midpoint per side, mostly
//! absent, and each output corner is looked up by key), and a table made
//! for them is simpler than a general one: open addressing with linear
//! probing over `(key, value)` pairs, one multiplication to hash (the high
//! bits of a Fibonacci product, as lattice keys of one level share their
//! low bits), kept at most half full, so that a probe is one or two loads
//! from one cache line. No removal; iteration is never needed.
//!
//! Invariants: capacity is a power of two at least twice the length; an
//! empty slot holds [`EMPTY`]; the contents do not depend on the order of
//! growth (a key's value is the last inserted).

use crate::lattice::Key;

/// An empty slot's key: no lattice key packs to it.
pub(crate) const EMPTY: Key = u32::MAX;

/// Lattice keys to values (`u32` vertex ids; none for a [`KeySet`]).
#[derive(Clone, Debug)]
pub struct KeyMap<V = u32> {
    slots: Vec<(Key, V)>,
    /// `32 - log2(slots.len())`: the product's high bits index the slots.
    shift: u32,
    len: usize,
}

impl<V: Copy + Default> Default for KeyMap<V> {
    fn default() -> Self {
        KeyMap::with_capacity(0)
    }
}

impl<V: Copy + Default> KeyMap<V> {
    /// An empty map that holds `n` keys without growing.
    pub fn with_capacity(n: usize) -> Self {
        let slots = (2 * n).next_power_of_two().max(16);
        KeyMap { slots: vec![(EMPTY, V::default()); slots], shift: 32 - slots.trailing_zeros(), len: 0 }
    }

    /// How many keys are present.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no key is present.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline]
    fn home(&self, k: Key) -> usize {
        (k.wrapping_mul(0x9e37_79b9) >> self.shift) as usize
    }

    /// The slot holding `k`, or the empty slot where it would go.
    #[inline]
    fn find(&self, k: Key) -> usize {
        let mask = self.slots.len() - 1;
        let mut i = self.home(k);
        loop {
            let key = self.slot(i).0;
            if key == k || key == EMPTY {
                return i;
            }
            i = (i + 1) & mask;
        }
    }

    /// Slot `i` of a probe, without a bounds check: the look-ups are most
    /// of subdivision's and the check's work, and every index they make
    /// is in range (see the SAFETY note). Callgrind `--threads 1`, the
    /// Blender peer job: error mode 4.896 -> 4.830 G, budget 5.366 ->
    /// 5.296 G, derivative 2.203 -> 2.136 G, the same bytes on 14 jobs
    /// (the insert's too gave 0.1% more: left checked).
    #[inline(always)]
    fn slot(&self, i: usize) -> (Key, V) {
        debug_assert!(i < self.slots.len());
        // SAFETY: `i` is a home slot, the product's top `32 - shift` bits,
        // so below `2^(32 - shift) = slots.len()`, or the last probe's
        // plus one masked by `slots.len() - 1` (a power of two): in range.
        unsafe { *self.slots.get_unchecked(i) }
    }

    /// The value of `k`, if present.
    #[inline]
    pub fn get(&self, k: Key) -> Option<V> {
        let (key, value) = self.slot(self.find(k));
        (key == k).then_some(value)
    }

    /// Whether `k` is present.
    #[inline]
    pub fn contains(&self, k: Key) -> bool {
        self.slot(self.find(k)).0 == k
    }

    /// Sets `k`'s value; true if `k` was not present.
    #[inline]
    pub fn insert(&mut self, k: Key, value: V) -> bool {
        debug_assert_ne!(k, EMPTY, "not a lattice key");
        let i = self.find(k);
        let new = self.slots[i].0 == EMPTY;
        self.slots[i] = (k, value);
        if new {
            self.len += 1;
            if 2 * self.len > self.slots.len() {
                self.grow();
            }
        }
        new
    }

    /// Forgets every key, with room for `n` without growing. The room is
    /// cut down when far larger than that: emptying costs a pass over it,
    /// and a worker reusing one map meets trees of every size.
    pub fn reset(&mut self, n: usize) {
        let want = (2 * n).next_power_of_two().max(16);
        if self.slots.len() < want || self.slots.len() > 4 * want {
            *self = KeyMap::with_capacity(n);
        } else if self.len > 0 {
            self.slots.fill((EMPTY, V::default()));
            self.len = 0;
        }
    }

    // Rare (the table doubles): kept out of `insert`, which is then small
    // enough to inline where vertices are registered (with the registering
    // itself inlined, callgrind `--threads 1` on the peer job 5.122 ->
    // 5.066 G, the same bytes).
    #[cold]
    #[inline(never)]
    fn grow(&mut self) {
        self.rehash(2 * self.slots.len());
    }

    fn rehash(&mut self, slots: usize) {
        let old = std::mem::replace(&mut self.slots, vec![(EMPTY, V::default()); slots]);
        self.shift = 32 - slots.trailing_zeros();
        for (k, v) in old.into_iter().filter(|s| s.0 != EMPTY) {
            let i = self.find(k);
            self.slots[i] = (k, v);
        }
    }
}

/// A set of lattice keys: a [`KeyMap`] of no values, four bytes a slot.
#[derive(Clone, Debug, Default)]
pub struct KeySet(KeyMap<()>);

impl KeySet {
    /// An empty set that holds `n` keys without growing.
    pub fn with_capacity(n: usize) -> Self {
        KeySet(KeyMap::with_capacity(n))
    }

    /// Adds `k`; true if it was not present.
    #[inline]
    pub fn insert(&mut self, k: Key) -> bool {
        self.0.insert(k, ())
    }

    /// Whether `k` is present.
    #[inline]
    pub fn contains(&self, k: Key) -> bool {
        self.0.contains(k)
    }

    /// How many keys are present.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether no key is present.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// [`KeyMap::reset`].
    pub fn reset(&mut self, n: usize) {
        self.0.reset(n);
    }
}

impl FromIterator<Key> for KeySet {
    fn from_iter<I: IntoIterator<Item = Key>>(keys: I) -> Self {
        let mut set = KeySet::default();
        set.extend(keys);
        set
    }
}

impl Extend<Key> for KeySet {
    fn extend<I: IntoIterator<Item = Key>>(&mut self, keys: I) {
        for k in keys {
            self.insert(k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice;

    #[test]
    fn holds_what_a_hash_map_holds_through_growth() {
        // Keys of one level share their low bits: the worst case for a
        // hash of the low bits alone.
        let mut map: KeyMap = KeyMap::default();
        let mut reference = std::collections::HashMap::new();
        for a in (0..=lattice::N).step_by(1 << 9) {
            for b in (0..=lattice::N - a).step_by(1 << 9) {
                let k = lattice::key(a, b);
                let v = a.wrapping_mul(31) ^ b;
                assert_eq!(map.insert(k, v), reference.insert(k, v).is_none());
            }
        }
        assert!(!map.insert(lattice::key(0, 0), 7), "present: its value is replaced");
        reference.insert(lattice::key(0, 0), 7);
        assert_eq!(map.len(), reference.len());
        assert!(map.slots.len() >= 2 * map.len());
        for (&k, &v) in &reference {
            assert_eq!(map.get(k), Some(v));
        }
        for k in [lattice::key(1, 0), lattice::key(3, 5), lattice::key(lattice::N, 1)] {
            assert!(!map.contains(k) && map.get(k).is_none());
        }
        map.reset(5000);
        assert!(map.is_empty() && !map.contains(lattice::key(0, 0)));
        assert!(map.slots.len() >= 10_000);
        map.reset(3);
        assert_eq!(map.slots.len(), 16);
    }
}
