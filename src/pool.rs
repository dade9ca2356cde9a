//! Running the pipeline where its parallel loops are cheapest: on a worker of rayon's pool,
//! with an allocator that keeps freed memory.

/// Runs `work` on a worker thread of rayon's global pool and returns its result (a panic in
/// it resumes on the caller). Every stage splits its per-element loops with rayon, thousands
/// of loops per design. Called from outside the pool, each loop hands its work to the pool
/// and sleeps until it is done (a futex wake and wait, tens of µs on this VM); from a worker
/// it starts at once on the calling thread, which saves that hand-off per loop (see
/// docs/method.md).
///
/// It first makes the allocator keep freed memory ([`keep_freed_memory`]).
pub fn on_pool_thread<R: Send>(work: impl FnOnce() -> R + Send) -> R {
    keep_freed_memory();
    // `scope` runs its closure on a worker, injecting it into the global pool when the
    // calling thread is not one.
    rayon::scope(|_| work())
}

/// Makes glibc's allocator keep freed memory for reuse instead of returning each large block
/// to the system. By default a block of 128 KiB or more is mapped on allocation and unmapped
/// on free (the threshold adapts only gradually), so the buffers that every Newton iteration
/// allocates anew (per-task Hessian accumulators, right-hand sides) are faulted in page by
/// page each time. Done once per process; elsewhere than glibc it does nothing.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // Blocks up to 64 MiB come from the heap; up to 256 MiB of free heap is kept.
            // SAFETY: mallopt only changes allocator parameters; it is called before the
            // work it tunes, and glibc serializes it against concurrent allocations.
            unsafe {
                libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
                libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
            }
        });
    }
}
