//! A counting global allocator for the tests that prove a hot path (a 1 kHz tick, an MPM
//! substep, a publish) allocates nothing. A test binary installs it once:
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: knead_alloc_count::CountingAllocator = knead_alloc_count::CountingAllocator;
//! ```
//!
//! then measures with [`on_this_thread`] (ignores what other tests of the binary allocate in
//! parallel) or [`all_threads`] (includes worker threads; for a binary with one such test).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// Forwards to the system allocator and counts allocations and reallocations.
pub struct CountingAllocator;

static TOTAL: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static THIS_THREAD: Cell<Option<u64>> = const { Cell::new(None) };
}

fn count() {
    TOTAL.fetch_add(1, Ordering::Relaxed);
    let _ = THIS_THREAD.try_with(|c| {
        if let Some(n) = c.get() {
            c.set(Some(n + 1));
        }
    });
}

// SAFETY: forwards every call to the system allocator with the caller's arguments; only counts.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations so far, all threads.
pub fn total() -> u64 {
    TOTAL.load(Ordering::Relaxed)
}

/// Runs `f`; returns its result and the allocations the calling thread made meanwhile.
pub fn on_this_thread<R>(f: impl FnOnce() -> R) -> (R, u64) {
    THIS_THREAD.with(|c| c.set(Some(0)));
    let r = f();
    let n = THIS_THREAD.with(|c| c.replace(None)).unwrap_or(0);
    (r, n)
}

/// Runs `f`; returns its result and the allocations of every thread meanwhile.
pub fn all_threads<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = total();
    let r = f();
    (r, total() - before)
}
