//! `knead bench c3`: C3+ solve time at the dough scene's size — a synthetic LCS with
//! n_x = 54, n_u = 3, m = 72, N = 10 laid out like the model's (27 positions and 27
//! velocities of 8 vertices and the EE; λ acting only through the velocities, so rank D ≤ 27;
//! the same LCS at every stage) — for admm_iter 3 and 10, Riccati against clarabel; and the
//! Riccati path on every back end of its dense kernels (knead's own on each kernel the CPU
//! runs, AVX2 forced on an AVX-512 machine; faer), interleaved in the same run.

use std::time::Instant;

use crate::stats::percentile;
use knead_c3::{Bounds, C3Plus, C3Settings, Cost, Lcs, QpPath, Stage, StageSolve};
use knead_lcp::generate::Rng;
use nalgebra::{DMatrix, DVector};
use serde_json::{Map, Value, json};

/// The dough-size problem, ready to build controllers from.
/// An LCS, its cost and the ADMM weights: what a controller of each benchmark case is built
/// from.
struct Problem {
    lcs: Lcs,
    cost: Cost,
    g: DVector<f64>,
    u: DVector<f64>,
}

/// G over [x; λ; u; η]: 1 on the consensus variables λ and η, 0 on x and u.
fn consensus_g(nx: usize, m: usize, nu: usize) -> DVector<f64> {
    DVector::from_fn(nx + 2 * m + nu, |i, _| {
        if (nx..nx + m).contains(&i) || i >= nx + m + nu {
            1.0
        } else {
            0.0
        }
    })
}

impl Problem {
    fn controller(&self, settings: C3Settings) -> C3Plus {
        C3Plus::new(
            self.lcs.clone(),
            self.cost.clone(),
            Bounds::default(),
            self.g.clone(),
            self.u.clone(),
            settings,
        )
    }
}

/// The synthetic dough-size LCS and its cost.
pub fn dough_size_problem() -> (Lcs, Cost, DVector<f64>, DVector<f64>, DVector<f64>) {
    let (q_dim, nu, m, big_n, dt) = (27, 3, 72, 10, 0.01);
    let nx = 2 * q_dim;
    let mut rng = Rng::new(54);
    let mut a = DMatrix::<f64>::identity(nx, nx);
    for i in 0..q_dim {
        a[(i, q_dim + i)] = dt;
    }
    let mut b = DMatrix::<f64>::zeros(nx, nu);
    for k in 0..nu {
        b[(q_dim + 24 + k, k)] = dt; // EE velocity (1 kg)
        b[(24 + k, k)] = dt * dt;
    }
    // Contact Jacobian-like map: 72 unknowns acting on the 27 velocities.
    let j = DMatrix::from_fn(q_dim, m, |_, _| rng.range(-1.0, 1.0));
    let minv = 1.0 / 0.018; // vertex mass 18 g
    let mut d = DMatrix::<f64>::zeros(nx, m);
    d.view_mut((0, 0), (q_dim, m))
        .copy_from(&(&j * (dt * dt * minv)));
    d.view_mut((q_dim, 0), (q_dim, m))
        .copy_from(&(&j * (dt * minv)));
    let mut e = DMatrix::<f64>::zeros(m, nx);
    e.view_mut((0, 0), (m, q_dim))
        .copy_from(&(j.transpose() / dt));
    e.view_mut((0, q_dim), (m, q_dim)).copy_from(&j.transpose());
    let f = j.transpose() * &j * (dt * minv) + DMatrix::identity(m, m) * 1e-3;
    let h = DMatrix::from_fn(m, nu, |_, _| rng.range(-0.01, 0.01));
    let c = DVector::from_fn(m, |_, _| rng.range(0.0, 1.0));
    let stage = Stage {
        a,
        b,
        d,
        d0: DVector::zeros(nx),
        e,
        f,
        h,
        c,
    };
    let lcs = Lcs::new(vec![stage; big_n], dt).expect("valid synthetic LCS");
    let q = DMatrix::from_diagonal(&DVector::from_fn(
        nx,
        |i, _| if i < q_dim { 10.0 } else { 1.0 },
    ));
    let cost = Cost {
        q: q.clone(),
        r: DMatrix::identity(nu, nu) * 0.1,
        qn: q,
        x_des: DVector::zeros(nx),
    };
    let nz = nx + 2 * m + nu;
    let g = consensus_g(nx, m, nu);
    let u = DVector::from_fn(nz, |i, _| if i >= nx + m + nu { 1e3 } else { 1.0 });
    let x0 = DVector::from_fn(nx, |_, _| rng.range(-0.01, 0.01));
    (lcs, cost, g, u, x0)
}

/// Runs the benchmark: `solves` warm-started solves per configuration.
pub fn run(solves: usize) -> Result<Value, String> {
    let (lcs, cost, g, u, x0) = dough_size_problem();
    let dough = Problem {
        lcs: lcs.clone(),
        cost,
        g,
        u,
    };
    let mut cases = Map::new();
    for admm_iter in [3, 10] {
        for (qp, name) in [(QpPath::Riccati, "riccati"), (QpPath::Clarabel, "clarabel")] {
            let settings = C3Settings {
                admm_iter,
                rho_scale: 2.0,
                warm_start: true,
                qp,
                ..C3Settings::default()
            };
            let mut c3 = dough.controller(settings);
            let mut times = Vec::with_capacity(solves);
            let mut x = x0.clone();
            for k in 0..solves {
                let t = Instant::now();
                let plan = c3.solve(&x).map_err(|e| e.to_string())?;
                times.push(t.elapsed().as_secs_f64() * 1e6);
                // A slowly moving start keeps the warm start honest.
                let i = k % x.len();
                x[i] += 1e-4;
                let _ = plan;
            }
            times.sort_by(f64::total_cmp);
            cases.insert(
                format!("dough_size_admm{admm_iter}_{name}"),
                json!({
                    "median_us": percentile(&times, 0.5),
                    "p99_us": percentile(&times, 0.99),
                    "qp": name,
                    "admm_iter": admm_iter,
                    "nx": lcs.nx(), "m": lcs.nlambda(), "nu": lcs.nu(), "N": lcs.horizon(),
                    "solves": solves,
                }),
            );
        }
    }
    let flatten = flatten_scene_cases(solves, &mut cases)?;
    let backends = backend_cases(&dough, &x0, &flatten, solves)?;
    let rollout = rollout_case(&flatten, solves)?;
    let versus = miqp_cases(&mut cases)?;
    Ok(json!({
        "cases": cases,
        "riccati_backends": backends,
        "rollout": rollout,
        "c3plus_vs_miqp": versus,
        "gemm_vs_matrixmultiply": gemm_versus_matrixmultiply(),
    }))
}

/// The plan's cost Σ (x_k − x_d)ᵀ Q (x_k − x_d) + u_kᵀ R u_k + terminal.
fn plan_cost(c3: &C3Plus, plan: &knead_c3::C3Plan) -> f64 {
    let (n, m) = (c3.lcs.nx(), c3.lcs.nlambda());
    let p = c3.lcs.nu();
    let mut total = 0.0;
    for z in &plan.z {
        let e = z.rows(0, n) - &c3.cost.x_des;
        let u = z.rows(n + m, p);
        total +=
            (e.transpose() * &c3.cost.q * &e)[(0, 0)] + (u.transpose() * &c3.cost.r * u)[(0, 0)];
    }
    let e = &plan.x_terminal - &c3.cost.x_des;
    total + (e.transpose() * &c3.cost.qn * &e)[(0, 0)]
}

/// C3+'s closed-form projection against original C3's exact one (branch and bound, m ≤ 16)
/// on 20 small random LCSs (n_x 4, m 4, n_u 1, N 5, admm_iter 10, rho 2) from random starts:
/// the ratio of the plans' costs (C3+ / MIQP) and of the solve times, median over problems.
fn miqp_cases(cases: &mut Map<String, Value>) -> Result<Value, String> {
    let mut rng = Rng::new(11);
    let (n, m, k, big_n) = (4, 4, 1, 5);
    let mut cost_ratio = Vec::new();
    let mut time_ratio = Vec::new();
    let mut times: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let mut both_finite = 0;
    for _ in 0..20 {
        let rm =
            |r: usize, c: usize, rng: &mut Rng| DMatrix::from_fn(r, c, |_, _| rng.range(-1.0, 1.0));
        let stage = Stage {
            a: DMatrix::identity(n, n) + rm(n, n, &mut rng) * 0.05,
            b: rm(n, k, &mut rng),
            d: rm(n, m, &mut rng) * 0.5,
            d0: DVector::zeros(n),
            e: rm(m, n, &mut rng),
            f: DMatrix::identity(m, m) * 2.0 + rm(m, m, &mut rng) * 0.3,
            h: rm(m, k, &mut rng),
            c: DVector::from_fn(m, |_, _| rng.range(-1.0, 1.0)),
        };
        let lcs = Lcs::new(vec![stage; big_n], 0.01).map_err(|e| e.to_string())?;
        let cost = Cost {
            q: DMatrix::identity(n, n),
            r: DMatrix::identity(k, k),
            qn: DMatrix::identity(n, n),
            x_des: DVector::zeros(n),
        };
        let problem = Problem {
            lcs,
            cost,
            g: consensus_g(n, m, k),
            u: DVector::from_element(n + 2 * m + k, 1.0),
        };
        let x0 = DVector::from_fn(n, |_, _| rng.range(-1.0, 1.0));
        let mut result = [(0.0, 0.0); 2];
        for (slot, projection) in [knead_c3::Projection::C3Plus, knead_c3::Projection::Miqp]
            .into_iter()
            .enumerate()
        {
            let settings = C3Settings {
                admm_iter: 10,
                rho_scale: 2.0,
                warm_start: false,
                projection,
                ..C3Settings::default()
            };
            let mut c3 = problem.controller(settings);
            let t = Instant::now();
            let plan = c3.solve(&x0).map_err(|e| e.to_string())?;
            let us = t.elapsed().as_secs_f64() * 1e6;
            times[slot].push(us);
            result[slot] = (plan_cost(&c3, &plan), us);
        }
        if result[0].0.is_finite() && result[1].0.is_finite() && result[1].0 > 0.0 {
            both_finite += 1;
            cost_ratio.push(result[0].0 / result[1].0);
            time_ratio.push(result[0].1 / result[1].1);
        }
    }
    for (slot, name) in [(0, "small_random_c3plus"), (1, "small_random_miqp")] {
        times[slot].sort_by(f64::total_cmp);
        cases.insert(
            name.to_string(),
            json!({
                "median_us": percentile(&times[slot], 0.5),
                "p99_us": percentile(&times[slot], 0.99),
                "qp": "riccati",
                "admm_iter": 10,
                "nx": n, "m": m, "nu": k, "N": big_n,
                "solves": times[slot].len(),
            }),
        );
    }
    cost_ratio.sort_by(f64::total_cmp);
    time_ratio.sort_by(f64::total_cmp);
    Ok(json!({
        "problems": both_finite,
        "cost_ratio_median": percentile(&cost_ratio, 0.5),
        "cost_ratio_max": cost_ratio.last().copied(),
        "time_ratio_median": percentile(&time_ratio, 0.5),
    }))
}

/// The real LCS of the default flatten scene as the planner builds it for one candidate:
/// the network re-based at rest, the EE just above the highest top vertex, the modelled
/// contacts and plastic joints selected and the rest frozen, the state layout and the
/// task's cost of the scene, the same stage at every knot.
/// The default flatten scene's C3+ problem (a candidate's LCS at rest) and its start.
struct FlattenProblem {
    problem: Problem,
    x0: DVector<f64>,
    rho_scale: f64,
}

/// Rounds the backend comparison interleaves (each backend runs ⌈solves / ROUNDS⌉ per round,
/// another one first each round, so a slow spell of the shared machine falls on all alike).
const ROUNDS: usize = 5;

/// The Riccati path on every back end of its dense kernels this CPU runs (knead's own on
/// each kernel, faer), each on the default stage solve (`StageSolve::Auto`: the low-rank
/// recursion where it pays; key: the back end's name) and on the dense one (key
/// `NAME_dense`), on the dough-size and the flatten scene's problems at admm_iter 3 and 10,
/// interleaved in rounds: per case each configuration's median, p99, median time in QPs and
/// QPs solved through B̄'s rank; per back end the default over the dense recursion, for the
/// whole solve (`low_rank_over_dense_NAME`) and its QPs alone (`low_rank_qp_over_dense_NAME`),
/// and how far apart their first plans are (`low_rank_plan_difference_NAME`, of 1 + the
/// plan's size); and faer's median over knead's on each of its kernels, both on the default.
fn backend_cases(
    dough: &Problem,
    dough_x0: &DVector<f64>,
    flatten: &FlattenProblem,
    solves: usize,
) -> Result<Value, String> {
    let backends = knead_c3::Linalg::available();
    // Each back end on both stage solves: the low-rank recursion (the default) and the dense
    // one (its baseline), interleaved with the rest.
    let configs: Vec<(knead_c3::Linalg, StageSolve)> = backends
        .iter()
        .flat_map(|&l| [(l, StageSolve::Auto), (l, StageSolve::Dense)])
        .collect();
    let mut out = Map::new();
    out.insert("auto".into(), json!(knead_c3::Linalg::Auto.name()));
    for (name, problem, x0, rho_scale) in [
        ("dough_size", dough, dough_x0, 2.0),
        (
            "flatten_scene",
            &flatten.problem,
            &flatten.x0,
            flatten.rho_scale,
        ),
    ] {
        for admm_iter in [3, 10] {
            let mut controllers: Vec<C3Plus> = configs
                .iter()
                .map(|&(linalg, stage_solve)| {
                    problem.controller(C3Settings {
                        admm_iter,
                        rho_scale,
                        warm_start: true,
                        linalg,
                        stage_solve,
                        ..C3Settings::default()
                    })
                })
                .collect();
            let mut times = vec![Vec::with_capacity(solves); configs.len()];
            let mut low_rank_qps = vec![0usize; configs.len()];
            let mut qp_times = vec![Vec::with_capacity(solves); configs.len()];
            // Each configuration's first plan from x0, to compare the stage solves' answers.
            let mut first_plans: Vec<Option<Vec<DVector<f64>>>> = vec![None; configs.len()];
            let per_round = solves.div_ceil(ROUNDS);
            for round in 0..ROUNDS {
                // A different configuration first in each round.
                for j in 0..configs.len() {
                    let b = (j + round) % configs.len();
                    let (c3, t) = (&mut controllers[b], &mut times[b]);
                    let mut x = x0.clone();
                    for k in 0..per_round {
                        let start = Instant::now();
                        let plan = c3.solve(&x).map_err(|e| e.to_string())?;
                        t.push(start.elapsed().as_secs_f64() * 1e6);
                        low_rank_qps[b] += plan.stats.low_rank_qps;
                        qp_times[b].push(plan.stats.qp_time.as_secs_f64() * 1e6);
                        if round == 0 && k == 0 {
                            first_plans[b] = Some(plan.z);
                        }
                        let i = k % x.len();
                        x[i] += 1e-4;
                    }
                }
            }
            let mut case = Map::new();
            let mut medians = Vec::new();
            let mut qp_medians = Vec::new();
            for ((((linalg, stage_solve), t), lr), qt) in configs
                .iter()
                .zip(&mut times)
                .zip(&low_rank_qps)
                .zip(&mut qp_times)
            {
                t.sort_by(f64::total_cmp);
                qt.sort_by(f64::total_cmp);
                let median = percentile(t, 0.5);
                medians.push(median);
                qp_medians.push(percentile(qt, 0.5));
                let key = match stage_solve {
                    StageSolve::Dense => format!("{}_dense", linalg.name()),
                    _ => linalg.name(),
                };
                case.insert(
                    key,
                    json!({"median_us": median, "p99_us": percentile(t, 0.99), "solves": t.len(),
                           "qp_median_us": percentile(qt, 0.5), "low_rank_qps": lr}),
                );
            }
            // configs: (backend, Auto), (backend, Dense) in backend order; faer last.
            let faer = medians[configs.len() - 2];
            for (i, linalg) in backends.iter().enumerate() {
                let (low, dense) = (medians[2 * i], medians[2 * i + 1]);
                case.insert(
                    format!("low_rank_over_dense_{}", linalg.name()),
                    json!(low / dense),
                );
                case.insert(
                    format!("low_rank_qp_over_dense_{}", linalg.name()),
                    json!(qp_medians[2 * i] / qp_medians[2 * i + 1]),
                );
                // max |z_low − z_dense| / (1 + max |z_dense|) over the first plan's stages.
                if let (Some(a), Some(b)) = (&first_plans[2 * i], &first_plans[2 * i + 1]) {
                    let diff = a
                        .iter()
                        .zip(b)
                        .map(|(x, y)| (x - y).amax())
                        .fold(0.0, f64::max);
                    let size = b.iter().map(|y| y.amax()).fold(0.0, f64::max);
                    case.insert(
                        format!("low_rank_plan_difference_{}", linalg.name()),
                        json!(diff / (1.0 + size)),
                    );
                }
                if *linalg != knead_c3::Linalg::Faer {
                    case.insert(format!("faer_over_{}", linalg.name()), json!(faer / low));
                }
            }
            let (nx, m, nu) = (problem.lcs.nx(), problem.lcs.nlambda(), problem.lcs.nu());
            case.insert(
                "size".into(),
                json!({"nx": nx, "m": m, "nu": nu, "N": problem.lcs.horizon()}),
            );
            out.insert(format!("{name}_admm{admm_iter}"), Value::Object(case));
        }
    }
    Ok(Value::Object(out))
}

/// The planner's rollout of a C3+ plan on the flatten scene's LCS (N steps, an LCP each):
/// `Lcs::simulate` (a solver allocated per step) against `LcsStepper` (one solver kept),
/// interleaved; and how far apart their end states are (0: the same pivots).
fn rollout_case(flatten: &FlattenProblem, solves: usize) -> Result<Value, String> {
    let p = &flatten.problem;
    let mut c3 = p.controller(C3Settings {
        admm_iter: 3,
        rho_scale: flatten.rho_scale,
        ..C3Settings::default()
    });
    let plan = c3.solve(&flatten.x0).map_err(|e| e.to_string())?;
    let (nx, m, nu) = (p.lcs.nx(), p.lcs.nlambda(), p.lcs.nu());
    let mut stepper = knead_c3::LcsStepper::new(m).ok_or("no LCP solver")?;
    let (mut cold, mut warm) = (Vec::new(), Vec::new());
    let mut apart: f64 = 0.0;
    for _ in 0..solves {
        let t = Instant::now();
        let mut xc = flatten.x0.clone();
        for k in 0..p.lcs.horizon() {
            let u = plan.z[k].rows(nx + m, nu).clone_owned();
            xc = p.lcs.simulate(k, &xc, &u).ok_or("cold rollout failed")?.0;
        }
        cold.push(t.elapsed().as_secs_f64() * 1e6);
        let t = Instant::now();
        let mut xw = flatten.x0.clone();
        for k in 0..p.lcs.horizon() {
            let u = plan.z[k].rows(nx + m, nu).clone_owned();
            xw = stepper
                .step(&p.lcs, k, &xw, &u)
                .ok_or("kept-solver rollout failed")?
                .0;
        }
        warm.push(t.elapsed().as_secs_f64() * 1e6);
        apart = apart.max((&xc - &xw).amax());
    }
    cold.sort_by(f64::total_cmp);
    warm.sort_by(f64::total_cmp);
    let (c, w) = (percentile(&cold, 0.5), percentile(&warm, 0.5));
    Ok(json!({
        "problem": "flatten_scene",
        "steps": p.lcs.horizon(),
        "m": m,
        "simulate_median_us": c,
        "stepper_median_us": w,
        "stepper_over_simulate": w / c,
        "end_state_max_difference": apart,
    }))
}

fn flatten_scene_cases(
    solves: usize,
    cases: &mut Map<String, Value>,
) -> Result<FlattenProblem, String> {
    let scene = knead_model::load_scene(&super::mpm::default_scene()).map_err(|e| e.to_string())?;
    let world = &scene.world;
    let n = world.vertices();
    let top = (0..n)
        .max_by(|&a, &b| {
            let s = |i: usize| world.network.vertices[i].iter().sum::<f64>();
            s(a).total_cmp(&s(b))
        })
        .expect("vertices");
    let v = world.network.vertices[top];
    let state = world.rest_state([v[0], v[1], v[2] + world.ee_radius + 0.002]);
    let planner = knead_planner::Planner::new(&scene).map_err(|e| e.to_string())?;
    let settings = planner_settings(&scene);
    let built = knead_planner::local::candidate_lcs(&knead_planner::local::Job {
        world,
        state: &state,
        cost: planner.task_cost(),
        settings: &settings,
        deadline: None,
        skippable: false,
        goal: None,
    })
    .map_err(|e| e.to_string())?;
    let p = &scene.spec.planner;
    let (lcs, cost, x0) = (built.lcs, built.cost, built.x0);
    let (nx, m, nu) = (lcs.nx(), lcs.nlambda(), lcs.nu());
    let horizon = lcs.horizon();
    let problem = Problem {
        lcs,
        cost,
        g: consensus_g(nx, m, nu),
        u: DVector::from_element(nx + 2 * m + nu, 1.0),
    };
    for admm_iter in [3, 10] {
        for (qp, name) in [(QpPath::Riccati, "riccati"), (QpPath::Clarabel, "clarabel")] {
            let settings = C3Settings {
                admm_iter,
                rho_scale: p.rho_scale,
                qp,
                ..C3Settings::default()
            };
            let mut c3 = problem.controller(settings);
            let reps = if qp == QpPath::Clarabel {
                solves.min(10)
            } else {
                solves
            };
            let mut times = Vec::with_capacity(reps);
            for _ in 0..reps {
                let t = Instant::now();
                c3.solve(&x0).map_err(|e| e.to_string())?;
                times.push(t.elapsed().as_secs_f64() * 1e6);
            }
            times.sort_by(f64::total_cmp);
            cases.insert(
                format!("flatten_scene_admm{admm_iter}_{name}"),
                json!({
                    "median_us": percentile(&times, 0.5),
                    "p99_us": percentile(&times, 0.99),
                    "qp": name,
                    "admm_iter": admm_iter,
                    "nx": nx, "m": m, "nu": nu, "N": horizon,
                    "solves": reps,
                }),
            );
        }
    }
    Ok(FlattenProblem {
        problem,
        x0,
        rho_scale: p.rho_scale,
    })
}

/// One point of the speed-against-error sweep.
#[derive(Debug, Clone)]
pub struct SweepPoint {
    /// Problem name.
    pub problem: &'static str,
    /// ADMM iterations.
    pub admm_iter: usize,
    /// Penalty growth.
    pub rho_scale: f64,
    /// Median solve time (µs).
    pub median_us: f64,
    /// Cost: closed loop (cart-pole, 1000 steps) or of the plan (dough size).
    pub cost: f64,
    /// Largest complementarity violation at the first knot over the solves.
    pub violation: f64,
}

fn cartpole_problem() -> Result<knead_c3::Problem, String> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/c3/problems/cartpole_softwalls.json");
    knead_c3::load_problem(&path).map_err(|e| e.to_string())
}

/// admm_iter 1…20 × rho_scale ∈ {1.2, 2, 3, 10}: solve time against cost and complementarity
/// violation, on the cart-pole (1000 closed-loop steps simulated with Lemke) and at dough
/// size (`dough_solves` warm-started solves from a fixed start).
pub fn sweep(dough_solves: usize) -> Result<Vec<SweepPoint>, String> {
    let mut out = Vec::new();
    let cp = cartpole_problem()?;
    let (lcs, cost, g, u, x0) = dough_size_problem();
    let dough = Problem {
        lcs: lcs.clone(),
        cost: cost.clone(),
        g,
        u,
    };
    for rho in [1.2, 2.0, 3.0, 10.0] {
        for admm_iter in [1, 2, 3, 5, 10, 15, 20] {
            let settings = C3Settings {
                admm_iter,
                rho_scale: rho,
                warm_start: true,
                qp: QpPath::Riccati,
                ..C3Settings::default()
            };
            // Cart-pole closed loop.
            let mut c3 = C3Plus::new(
                cp.lcs.clone(),
                cp.cost.clone(),
                cp.bounds.clone(),
                cp.g.clone(),
                cp.u_weight.clone(),
                settings.clone(),
            );
            let mut x = cp.x0.clone();
            let (mut times, mut total, mut violation) = (Vec::new(), 0.0, 0.0f64);
            for _ in 0..1000 {
                let t = Instant::now();
                let plan = c3.solve(&x).map_err(|e| e.to_string())?;
                times.push(t.elapsed().as_secs_f64() * 1e6);
                violation = violation.max(c3.complementarity_violation(0, &plan.z[0]));
                let dx = &x - &cp.cost.x_des;
                total += (dx.transpose() * &cp.cost.q * &dx)[(0, 0)]
                    + (plan.u0.transpose() * &cp.cost.r * &plan.u0)[(0, 0)];
                match cp.lcs.simulate(0, &x, &plan.u0) {
                    Some((next, _)) => x = next,
                    None => {
                        total = f64::INFINITY;
                        break;
                    }
                }
                if !x.iter().all(|v| v.is_finite()) || x.amax() > 1e3 {
                    total = f64::INFINITY;
                    break;
                }
            }
            times.sort_by(f64::total_cmp);
            out.push(SweepPoint {
                problem: "cartpole",
                admm_iter,
                rho_scale: rho,
                median_us: percentile(&times, 0.5),
                cost: total,
                violation,
            });
            // Dough size: the plan's own cost from a fixed start.
            let mut c3 = dough.controller(settings);
            let (mut times, mut plan_cost, mut violation) = (Vec::new(), 0.0, 0.0f64);
            for _ in 0..dough_solves {
                let t = Instant::now();
                let plan = c3.solve(&x0).map_err(|e| e.to_string())?;
                times.push(t.elapsed().as_secs_f64() * 1e6);
                violation = violation.max(c3.complementarity_violation(0, &plan.z[0]));
                let n = lcs.nx();
                plan_cost = plan
                    .z
                    .iter()
                    .map(|z| {
                        let xk = z.rows(0, n);
                        let uk = z.rows(n + lcs.nlambda(), lcs.nu());
                        (xk.transpose() * &cost.q * xk)[(0, 0)]
                            + (uk.transpose() * &cost.r * uk)[(0, 0)]
                    })
                    .sum::<f64>();
            }
            times.sort_by(f64::total_cmp);
            out.push(SweepPoint {
                problem: "dough_size",
                admm_iter,
                rho_scale: rho,
                median_us: percentile(&times, 0.5),
                cost: plan_cost,
                violation,
            });
        }
    }
    Ok(out)
}

/// The sweep as JSON.
pub fn sweep_json(points: &[SweepPoint]) -> Value {
    Value::Array(
        points
            .iter()
            .map(|p| {
                json!({
                    "problem": p.problem, "admm_iter": p.admm_iter, "rho_scale": p.rho_scale,
                    "median_us": p.median_us, "cost": if p.cost.is_finite() { json!(p.cost) } else { json!(null) },
                    "complementarity_violation": p.violation,
                })
            })
            .collect(),
    )
}

/// The Riccati recursion's GEMM shapes (m × n × k: the cart-pole's and the dough scene's):
/// knead's allocation-free GEMM against nalgebra's matrixmultiply, interleaved in one run; the
/// ratio of medians (< 1: knead's is faster); and each micro-kernel this CPU runs (`kernels`,
/// µs), so an AVX2-only machine's path is timed too.
fn gemm_versus_matrixmultiply() -> Value {
    use knead_c3::gemm::{Kernel, gemm, gemm_with};
    use nalgebra::DMatrix;
    let kernels = Kernel::available();
    let mut out = Map::new();
    for (m, n, k) in [
        (4, 4, 4),
        (3, 4, 3),
        (54, 54, 54),
        (75, 54, 54),
        (75, 75, 54),
        (27, 54, 27),
        (84, 84, 72),
    ] {
        let a = DMatrix::<f64>::from_fn(m, k, |i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
        let b = DMatrix::<f64>::from_fn(k, n, |i, j| ((i * 5 + j * 2) % 13) as f64 - 6.0);
        let mut c = DMatrix::<f64>::zeros(m, n);
        // Per repetition: knead's default, matrixmultiply, then each kernel (µs per product).
        let mut times = vec![Vec::new(); 2 + kernels.len()];
        let mut timed = |slot: usize, f: &mut dyn FnMut()| {
            let t = Instant::now();
            for _ in 0..20 {
                f();
            }
            times[slot].push(t.elapsed().as_secs_f64() * 1e6 / 20.0);
        };
        for _ in 0..200 {
            timed(0, &mut || gemm(&mut c, 1.0, &a, &b, 0.0));
            timed(1, &mut || c.gemm(1.0, &a, &b, 0.0));
            for (i, &kernel) in kernels.iter().enumerate() {
                timed(2 + i, &mut || gemm_with(kernel, &mut c, 1.0, &a, &b, 0.0));
            }
        }
        let medians: Vec<f64> = times
            .iter_mut()
            .map(|t| {
                t.sort_by(f64::total_cmp);
                percentile(t, 0.5)
            })
            .collect();
        let per_kernel: Map<String, Value> = kernels
            .iter()
            .enumerate()
            .map(|(i, kernel)| (format!("{kernel:?}"), json!(medians[2 + i])))
            .collect();
        out.insert(
            format!("{m}x{n}x{k}"),
            json!({ "knead_us": medians[0], "matrixmultiply_us": medians[1],
                    "ratio": medians[0] / medians[1],
                    "kernel": format!("{:?}", Kernel::detect()), "kernels": per_kernel }),
        );
    }
    Value::Object(out)
}

/// The planner's per-candidate settings of a scene.
fn planner_settings(scene: &knead_model::Scene) -> knead_planner::LocalSettings {
    let p = &scene.spec.planner;
    let net = &scene.world.network;
    let zmin = net.vertices.iter().map(|v| v[2]).fold(f64::MAX, f64::min);
    let bottom = net.vertices.iter().filter(|v| v[2] <= zmin + 1e-9).count();
    knead_planner::LocalSettings {
        horizon: p.horizon,
        admm_iter: p.admm_iter,
        rho_scale: p.rho_scale,
        admm_weight: p.admm_weight,
        projection_weight: p.projection_weight,
        prune: knead_planner::PruneSettings {
            ee_contacts: p.ee_contacts,
            table_contacts: p.table_contacts.unwrap_or(bottom),
            plastic_joints: p.plastic_joints,
        },
        dough_inertia: p.dough_inertia,
    }
}
