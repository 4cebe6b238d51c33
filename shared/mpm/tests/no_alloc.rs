//! Nothing allocates inside a substep once the grid is sized: a counting global allocator
//! watches `advance` with one and with two threads.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use common::*;
use knead_mpm::{MpmSettings, MpmSolver, SphereDrive};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn advancing_allocates_nothing() {
    for threads in [1, 2] {
        let settings = MpmSettings {
            threads,
            ..MpmSettings::default()
        };
        let particles = block(&settings, [0.06, 0.06, HEIGHT]);
        let sphere = ball(
            [0.0, 0.0, HEIGHT + 0.019],
            1.0,
            SphereDrive::Kinematic {
                velocity: [0.0, 0.0, -0.02],
            },
        );
        let mut sim = MpmSolver::new(settings, dough(), particles, Some(sphere)).unwrap();
        run(&mut sim, 0.02); // warm up: thread pool started, grid sized
        ALLOCATIONS.store(0, Ordering::Relaxed);
        COUNTING.store(true, Ordering::Relaxed);
        run(&mut sim, 0.1);
        COUNTING.store(false, Ordering::Relaxed);
        let n = ALLOCATIONS.load(Ordering::Relaxed);
        assert_eq!(n, 0, "{threads} thread(s): {n} allocations in 100 ticks");
    }
}
