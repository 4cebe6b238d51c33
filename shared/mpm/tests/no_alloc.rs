//! Nothing allocates inside a substep once the grid is sized: a counting global allocator
//! watches `advance` with one and with two threads.

mod common;

use common::*;
use knead_mpm::{MpmSettings, MpmSolver, SphereDrive};

#[global_allocator]
static GLOBAL: knead_alloc_count::CountingAllocator = knead_alloc_count::CountingAllocator;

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
        // Worker threads included: this binary has no other test.
        let ((), n) = knead_alloc_count::all_threads(|| run(&mut sim, 0.1));
        assert_eq!(n, 0, "{threads} thread(s): {n} allocations in 100 ticks");
    }
}
