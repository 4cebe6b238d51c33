//! A fixed team of worker threads that run one closure per phase, each on its own index, with
//! the calling thread as worker 0. Made for the MPM substep: a phase is 50 – 500 µs, so workers
//! spin briefly for the next phase before parking, and nothing allocates per phase (rayon's
//! injector allocates a block every 63 calls from outside its pool; `std::thread::scope`
//! spawns threads every call).

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker spins for the next phase before it parks.
const SPIN: Duration = Duration::from_micros(200);

/// The phase's closure, lifetime erased: valid while [`Team::run`] waits for the workers.
#[derive(Clone, Copy)]
struct Job(*const (dyn Fn(usize) + Sync));

// SAFETY: the pointee is Sync and outlives every use (see `Team::run`).
unsafe impl Send for Job {}

struct Shared {
    /// Bumped for every phase; workers run the job when it changes.
    generation: AtomicU64,
    /// Workers that finished the current phase.
    done: AtomicUsize,
    job: Mutex<Option<Job>>,
    wake: Condvar,
    quit: AtomicBool,
}

/// A team of `size` threads (the caller and `size − 1` workers).
pub(crate) struct Team {
    size: usize,
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
}

impl Team {
    /// Starts `size − 1` worker threads named `mpm-1` …
    pub fn new(size: usize) -> std::io::Result<Team> {
        let shared = Arc::new(Shared {
            generation: AtomicU64::new(0),
            done: AtomicUsize::new(0),
            job: Mutex::new(None),
            wake: Condvar::new(),
            quit: AtomicBool::new(false),
        });
        let mut workers = Vec::with_capacity(size.saturating_sub(1));
        for index in 1..size {
            let shared = Arc::clone(&shared);
            workers.push(
                std::thread::Builder::new()
                    .name(format!("mpm-{index}"))
                    .spawn(move || worker(&shared, index))?,
            );
        }
        Ok(Team {
            size,
            shared,
            workers,
        })
    }

    /// Runs `f(i)` for every i in 0 .. size, `f(0)` on the caller; returns when all are done.
    pub fn run(&self, f: &(dyn Fn(usize) + Sync)) {
        if self.size == 1 {
            f(0);
            return;
        }
        // SAFETY (lifetime erasure): the job is only dereferenced by workers between the
        // generation bump below and their `done` increment, and this function does not return
        // before every worker has incremented `done`.
        let job = Job(unsafe {
            std::mem::transmute::<*const (dyn Fn(usize) + Sync + '_), *const (dyn Fn(usize) + Sync)>(
                f as *const _,
            )
        });
        {
            let mut slot = self.shared.job.lock().unwrap_or_else(|p| p.into_inner());
            *slot = Some(job);
            self.shared.done.store(0, Ordering::Release);
            self.shared.generation.fetch_add(1, Ordering::AcqRel);
        }
        self.shared.wake.notify_all();
        f(0);
        let workers = self.size - 1;
        let start = Instant::now();
        while self.shared.done.load(Ordering::Acquire) < workers {
            if start.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }
}

fn worker(shared: &Shared, index: usize) {
    let mut seen = 0u64;
    loop {
        // Spin for the next phase, then park.
        let start = Instant::now();
        while shared.generation.load(Ordering::Acquire) == seen
            && !shared.quit.load(Ordering::Acquire)
        {
            if start.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                let slot = shared.job.lock().unwrap_or_else(|p| p.into_inner());
                let _slot = shared
                    .wake
                    .wait_while(slot, |_| {
                        shared.generation.load(Ordering::Acquire) == seen
                            && !shared.quit.load(Ordering::Acquire)
                    })
                    .unwrap_or_else(|p| p.into_inner());
                break;
            }
        }
        if shared.quit.load(Ordering::Acquire) {
            return;
        }
        let job = {
            let slot = shared.job.lock().unwrap_or_else(|p| p.into_inner());
            seen = shared.generation.load(Ordering::Acquire);
            *slot
        };
        if let Some(Job(f)) = job {
            // SAFETY: see `Team::run`: the caller waits for our `done` before `f` goes away.
            unsafe { (*f)(index) };
        }
        shared.done.fetch_add(1, Ordering::AcqRel);
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        {
            let _slot = self.shared.job.lock().unwrap_or_else(|p| p.into_inner());
            self.shared.quit.store(true, Ordering::Release);
        }
        self.shared.wake.notify_all();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_index_runs_once_per_phase() {
        let team = Team::new(3).unwrap();
        let counts: Vec<AtomicUsize> = (0..3).map(|_| AtomicUsize::new(0)).collect();
        for _ in 0..1000 {
            team.run(&|i| {
                counts[i].fetch_add(1, Ordering::Relaxed);
            });
        }
        for c in &counts {
            assert_eq!(c.load(Ordering::Relaxed), 1000);
        }
        // Parked workers wake for a later phase.
        std::thread::sleep(Duration::from_millis(5));
        team.run(&|i| {
            counts[i].fetch_add(1, Ordering::Relaxed);
        });
        assert!(counts.iter().all(|c| c.load(Ordering::Relaxed) == 1001));
    }
}
