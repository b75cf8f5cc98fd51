//! Giving freed memory back to the system between stages.
//!
//! The trees, the repair check's maps and the per-triangle parts are many
//! small allocations, freed while the output's few large arrays grow. The
//! GNU C library keeps freed small blocks for reuse and returns them to the
//! system only from the top of its heaps, so without a nudge the freed
//! trees stay resident beside the output and set the peak (measured by
//! `relief bench speed --triangles 10000000`: 119 bytes per output triangle
//! without the calls when they were added, 77-82 with them and the later
//! changes, 104 without the ones inside subdivision). Other allocators
//! and systems return memory their own way; there this does nothing.

/// Returns the allocator's free memory to the system (glibc's
/// `malloc_trim`, which also releases free pages inside its heaps).
pub fn release() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks the allocator's own free lists; it
    // takes no pointers and is safe to call from any thread at any time.
    unsafe {
        libc::malloc_trim(0);
    }
}
