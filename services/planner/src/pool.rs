//! A fixed pool of threads, each with its own [`LocalSolver`] (C3+ controller and Riccati
//! workspace, sized on its first job and kept), solving one planning cycle's candidates in
//! parallel. The calling thread is one of them: `threads` = 1 solves everything in line.
//!
//! Candidate i goes to thread i mod `threads`; results come back in candidate order. A
//! solver never carries anything from one job to the next that changes its result, so the
//! plans do not depend on the thread count or on scheduling — under an iteration budget.
//! Under a wall-clock deadline each solver's measured stage times decide when its ADMM
//! stops and whether it skips a candidate, so those plans depend on timing anyway.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;
use std::time::Instant;

use knead_model::{State, World};

use crate::local::{Job, LocalPlan, LocalSettings, LocalSolver};
use crate::planner::PlanError;
use crate::task_cost::TaskCost;

/// One cycle's candidates: model states that differ in the EE only.
#[derive(Debug)]
pub struct Cycle {
    /// The planner's world.
    pub world: World,
    /// One model state per candidate.
    pub states: Vec<State>,
    /// The task's cost.
    pub cost: TaskCost,
    /// How to plan.
    pub settings: LocalSettings,
    /// Stop ADMM past this.
    pub deadline: Option<Instant>,
    /// An EE goal (the bench's scripted baseline).
    pub goal: Option<([f64; 3], f64)>,
}

impl Cycle {
    fn job(&self, i: usize) -> Job<'_> {
        Job {
            world: &self.world,
            state: &self.states[i],
            cost: &self.cost,
            settings: &self.settings,
            deadline: self.deadline,
            skippable: i > 0,
            goal: self.goal,
        }
    }
}

type Results = Vec<(usize, Result<LocalPlan, PlanError>)>;

struct Worker {
    jobs: Option<Sender<(Arc<Cycle>, Vec<usize>)>>,
    results: Receiver<Results>,
    handle: Option<JoinHandle<()>>,
}

/// The pool.
pub struct SolverPool {
    own: LocalSolver,
    workers: Vec<Worker>,
}

impl SolverPool {
    /// A pool of `threads` (≥ 1) solvers, `threads − 1` of them on threads of their own.
    pub fn new(threads: usize) -> Self {
        let workers = (1..threads.max(1))
            .map(|t| {
                let (job_tx, job_rx) = channel::<(Arc<Cycle>, Vec<usize>)>();
                let (res_tx, res_rx) = channel::<Results>();
                let handle = std::thread::Builder::new()
                    .name(format!("knead-plan-{t}"))
                    .spawn(move || {
                        let mut solver = LocalSolver::new();
                        while let Ok((cycle, indices)) = job_rx.recv() {
                            let out = indices
                                .into_iter()
                                .map(|i| (i, solver.solve(&cycle.job(i))))
                                .collect();
                            if res_tx.send(out).is_err() {
                                break;
                            }
                        }
                    })
                    .expect("spawn a planner thread");
                Worker {
                    jobs: Some(job_tx),
                    results: res_rx,
                    handle: Some(handle),
                }
            })
            .collect();
        SolverPool {
            own: LocalSolver::new(),
            workers,
        }
    }

    /// Threads, the caller's included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Plans every candidate of `cycle`, in candidate order.
    pub fn solve_all(&mut self, cycle: Arc<Cycle>) -> Vec<Result<LocalPlan, PlanError>> {
        let count = cycle.states.len();
        let threads = self.threads();
        let mut out: Vec<Option<Result<LocalPlan, PlanError>>> = (0..count).map(|_| None).collect();
        let mut busy = Vec::new();
        for (w, worker) in self.workers.iter().enumerate() {
            let indices: Vec<usize> = (w + 1..count).step_by(threads).collect();
            if indices.is_empty() {
                continue;
            }
            let sent = worker
                .jobs
                .as_ref()
                .is_some_and(|tx| tx.send((cycle.clone(), indices.clone())).is_ok());
            if sent {
                busy.push(w);
            } else {
                // A worker that died: its candidates run here.
                for i in indices {
                    out[i] = Some(self.own.solve(&cycle.job(i)));
                }
            }
        }
        for i in (0..count).step_by(threads) {
            out[i] = Some(self.own.solve(&cycle.job(i)));
        }
        for w in busy {
            match self.workers[w].results.recv() {
                Ok(results) => {
                    for (i, r) in results {
                        out[i] = Some(r);
                    }
                }
                Err(_) => {
                    let indices: Vec<usize> = (w + 1..count).step_by(threads).collect();
                    for i in indices {
                        out[i] = Some(self.own.solve(&cycle.job(i)));
                    }
                }
            }
        }
        out.into_iter()
            .map(|r| r.unwrap_or_else(|| Err(PlanError::Qp("no solver ran this candidate".into()))))
            .collect()
    }
}

impl Drop for SolverPool {
    fn drop(&mut self) {
        for w in &mut self.workers {
            w.jobs = None;
        }
        for w in &mut self.workers {
            if let Some(h) = w.handle.take() {
                let _ = h.join();
            }
        }
    }
}
