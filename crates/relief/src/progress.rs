//! Progress reports from the long stages, for a user interface to show.
//!
//! Input: the pipeline calls [`Progress::stage`] as each stage begins and
//! [`Progress::advance`] from worker threads as units of it (base
//! triangles, output chunks) finish. Output: whatever the implementer
//! draws. Reports never change the result: the output bytes are the same
//! with any progress sink, or none ([`Silent`]).

/// A sink for progress reports; called from several threads at once.
pub trait Progress: Sync {
    /// A stage begins, with `total` units of work (0: not counted).
    fn stage(&self, name: &'static str, total: u64);
    /// `n` more units of the current stage are done.
    fn advance(&self, n: u64);
}

/// Reports nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Progress for Silent {
    fn stage(&self, _: &'static str, _: u64) {}
    fn advance(&self, _: u64) {}
}
