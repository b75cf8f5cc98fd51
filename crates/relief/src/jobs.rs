//! How the per-base-triangle stages split their work into parallel jobs.
//!
//! Input: a stage's parallel iterator over base triangles. Output: the
//! same work in jobs of at most [`TREES_PER_JOB`] triangles, each job's
//! scratch lent from a [`Pool`] and given back when the job ends.
//!
//! Why: rayon splits a job in two only while it has splits left or when
//! it is stolen, and otherwise runs it to the end. With the default splits
//! the last jobs held about a quarter of the trees each, and when one
//! thread's ran long (a costly stretch of the mesh, or time the host took
//! from it), the other sat idle: up to 54 ms of the error mode's ~0.25 s
//! refinement on the Blender peer job (timed per tree). Jobs of two trees
//! leave it at most one tree's time.
//!
//! Invariant: which scratch a job gets never changes what it makes (every
//! user clears its scratch for each triangle, or keys it exactly), so the
//! output does not depend on the thread count or the order jobs ran in.

use std::sync::Mutex;

/// Base triangles a parallel job takes at most.
pub(crate) const TREES_PER_JOB: usize = 2;

/// Scratch lent to parallel jobs and given back as each ends: `map_init`
/// and `for_each_init` make one scratch per job, and with jobs of
/// [`TREES_PER_JOB`] triangles fresh ones, growing their buffers anew,
/// cost refinement 0.6% more instructions (callgrind `--threads 1`, peer
/// job); lent, 0.06%.
pub(crate) struct Pool<T>(Mutex<Vec<T>>);

impl<T: Default> Pool<T> {
    pub(crate) fn new() -> Self {
        Pool(Mutex::new(Vec::new()))
    }

    /// A scratch from the pool, or a new one when all are lent.
    pub(crate) fn lend(&self) -> Lent<'_, T> {
        let pooled = self.0.lock().ok().and_then(|mut pool| pool.pop());
        Lent { pool: self, scratch: pooled.unwrap_or_default() }
    }
}

/// A scratch out of its [`Pool`] until dropped.
pub(crate) struct Lent<'a, T: Default> {
    pool: &'a Pool<T>,
    scratch: T,
}

impl<T: Default> std::ops::Deref for Lent<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.scratch
    }
}

impl<T: Default> std::ops::DerefMut for Lent<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        &mut self.scratch
    }
}

impl<T: Default> Drop for Lent<'_, T> {
    fn drop(&mut self) {
        // A poisoned lock (a job panicked) only loses the scratch.
        if let Ok(mut pool) = self.pool.0.lock() {
            pool.push(std::mem::take(&mut self.scratch));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scratch_given_back_is_lent_again() {
        let pool: Pool<Vec<u32>> = Pool::new();
        {
            let mut a = pool.lend();
            a.push(7);
            let b = pool.lend();
            assert!(b.is_empty(), "lent while the first is out: a new one");
        }
        let (a, b) = (pool.lend(), pool.lend());
        assert_eq!((a.len() + b.len(), a.capacity().max(b.capacity()) > 0), (1, true));
    }
}
