//! Giving freed memory back to the system between stages, taking the
//! output's fresh memory in bulk, and, for hosts that run the pipeline
//! again and again, keeping freed memory for the next run ([`keep_freed`]).
//!
//! Fresh pages fault in one by one as they are first written, at ~2.5-4
//! us each on these machines (a virtual machine); asked for in one call
//! ([`reserve_populated`]) they cost ~40% less (an 80 MB buffer: 3.0-4.2
//! against 1.9-2.6 us per page, measured in a small program). On the
//! Blender peer job, with subdivision's output and the writers' vertex
//! split populated, the process's system time went 0.205 -> 0.155 s
//! (medians of 8 interleaved runs).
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

/// Set by [`keep_freed`]: [`release`] then returns nothing.
static KEEP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Returns the allocator's free memory to the system (glibc's
/// `malloc_trim`, which also releases free pages inside its heaps), unless
/// the process keeps it ([`keep_freed`]).
pub fn release() {
    if KEEP.load(std::sync::atomic::Ordering::Relaxed) {
        return;
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks the allocator's own free lists; it
    // takes no pointers and is safe to call from any thread at any time.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// Keeps the memory the pipeline frees for the process's next run, for a
/// host that runs it again and again (an editor re-displacing as a slider
/// moves, a batch over many assets, a benchmark of warm runs): the GNU C
/// library is told to serve even large blocks from its heaps rather than
/// fresh mappings (`M_MMAP_MAX` 0), and to return none of their free
/// memory to the system (`M_TRIM_THRESHOLD` at its largest), and
/// [`release`] stops returning it. A later run then writes pages the
/// process already has instead of having the system back fresh ones, each
/// zeroed and faulted in (uniform level 6 on the Blender peer job,
/// `relief bench pipeline --runs 7 [--warm]`, medians of runs 2 to 7 in
/// three pairs of processes: the subdivide stage 80-91 -> 40-49 ms, the
/// page faults ~29 K -> ~150 a run).
/// The price is a peak as large as the largest run's, kept until the
/// process ends. Call it before the first run; it cannot be undone. Other
/// allocators and systems keep or return memory their own way: there it
/// only stops [`release`].
pub fn keep_freed() {
    KEEP.store(true, std::sync::atomic::Ordering::Relaxed);
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets the allocator's parameters; glibc takes
    // its own lock for it and accepts calls at any time.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX);
    }
}

/// Jobs of fewer leaves than this keep their freed memory for reuse:
/// returned, it is faulted back in page by page as the next stages grow
/// (~2.5 us a page here), while what it saves is small beside the output.
/// On the Blender peer job (1.47 M leaves) keeping it took the page faults
/// from 20.5 K to 14.5 K and the whole process from 0.40-0.46 s to
/// 0.37-0.41 s (derivative mode, three interleaved runs), the peak from 134
/// to 145 MB; `relief bench speed --triangles 2000000` peaked at 98 bytes
/// per output triangle instead of 87. From 10 M triangles up, where the
/// memory target lies, the returns keep the peak under 100 bytes.
pub const RELEASE_MIN_LEAVES: usize = 1 << 22;

/// [`release`], for a job of `leaves` leaves: only from
/// [`RELEASE_MIN_LEAVES`] up.
pub fn release_for(leaves: usize) {
    if leaves >= RELEASE_MIN_LEAVES {
        release();
    }
}

/// Makes room in `v` for `additional` more elements and has the system
/// back that room with memory now, in one call (Linux's
/// `MADV_POPULATE_WRITE`), rather than page by page as it is first written.
pub fn reserve_populated<T>(v: &mut Vec<T>, additional: usize) {
    v.reserve(additional);
    if let Some((first, last)) = spare_pages(v, additional) {
        populate(first, last);
    }
}

/// [`reserve_populated`] with the room split between the threads: the
/// system backs pages for two threads at once about twice as fast as for
/// one (256 MB: 0.17-0.20 s on one, 0.084-0.098 s on two, measured in a
/// small C program on these machines).
pub fn reserve_populated_in_parallel<T>(v: &mut Vec<T>, additional: usize) {
    use rayon::prelude::*;
    v.reserve(additional);
    let Some((first, last)) = spare_pages(v, additional) else {
        return;
    };
    let page = page_size();
    let pages = (last - first) / page;
    let pieces = rayon::current_num_threads().clamp(1, pages.max(1));
    (0..pieces).into_par_iter().for_each(|i| {
        let (a, b) = (first + pages * i / pieces * page, first + pages * (i + 1) / pieces * page);
        populate(a, b);
    });
}

/// The whole pages inside `v`'s spare room for `additional` elements, as
/// addresses (`None` when there is none, or off Linux).
fn spare_pages<T>(v: &Vec<T>, additional: usize) -> Option<(usize, usize)> {
    if !cfg!(target_os = "linux") {
        return None;
    }
    let page = page_size();
    let start = v.as_ptr() as usize + v.len() * std::mem::size_of::<T>();
    let end = start + additional.min(v.capacity() - v.len()) * std::mem::size_of::<T>();
    let (first, last) = (start.div_ceil(page) * page, end / page * page);
    (last > first).then_some((first, last))
}

fn page_size() -> usize {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sysconf reads a constant of the system.
        usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) }).unwrap_or(4096).max(1)
    }
    #[cfg(not(target_os = "linux"))]
    4096
}

/// Backs the pages from `first` to `last` (page-aligned addresses inside
/// one allocation's spare room) with memory.
fn populate(first: usize, last: usize) {
    #[cfg(target_os = "linux")]
    // SAFETY: the range lies inside a vector's spare capacity (see
    // `spare_pages`); populating pages changes no byte a program can read.
    // Errors (older kernels) leave the pages to fault in as usual.
    unsafe {
        libc::madvise(first as *mut libc::c_void, last - first, libc::MADV_POPULATE_WRITE);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (first, last);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn populated_room_keeps_the_contents_and_makes_the_room() {
        let reserves: [fn(&mut Vec<u64>, usize); 2] = [reserve_populated, reserve_populated_in_parallel];
        for reserve in reserves {
            let mut v: Vec<u64> = (0..777).collect();
            reserve(&mut v, 3 << 20);
            assert!(v.capacity() >= 777 + (3 << 20));
            assert!(v.iter().copied().eq(0..777));
            v.extend(0..3 << 20);
            assert_eq!(v[777 + 54321], 54321);
        }
    }
}
