//! `knead model identify SCENE [--depth M] [--out FILE.toml] [--json]`: fits the network's
//! stiffness and yield-force factors (`network.stiffness_scale`, `network.yield_scale`) so
//! that the model reproduces an MPM compression curve of the same scene.
//!
//! The experiment, the same in both: the EE sphere pressed into the top face over the top
//! vertex nearest +x+y (moved r/4 toward the face's centre, where the planner presses), under
//! a stiff Cartesian impedance (2000 N/m) whose target descends at 10 mm/s to `depth` below
//! the first contact, dwells 0.3 s and returns. Recorded: the dough's push-back force on the
//! EE against its indentation δ (from the first contact). The fit minimises
//! mean((F_model − F_mpm)²)/max F_mpm² over the loading branch plus ((set_model −
//! set_mpm)/depth)², the set being the indentation at which the force vanishes on unloading,
//! by a log-spaced grid search (7 × 7 over ×0.1 … ×10, then 7 × 7 around the best).

use std::path::PathBuf;

use knead_model::{Scene, Stepper, world::ContactSet};
use knead_mpm::ImpedanceTarget;
use knead_sim::{Preset, SimWorld};

use crate::CliError;

/// `knead model identify` arguments.
#[derive(clap::Args, Debug)]
pub struct IdentifyArgs {
    /// The scene.
    scene: PathBuf,
    /// Indentation beyond the first contact (m).
    #[arg(long, default_value_t = 0.01)]
    depth: f64,
    /// Write the scene with the identified factors to this file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

const K_PRESS: f64 = 2000.0;
const SPEED: f64 = 0.01;
const DWELL: f64 = 0.3;
const ONSET_N: f64 = 0.02;

/// A press curve: (indentation δ from the first contact, push-back force), loading then
/// unloading; and the set (δ where the force vanished on unloading).
#[derive(Debug, Clone, Default)]
pub struct Curve {
    loading: Vec<(f64, f64)>,
    set: f64,
    peak: f64,
}

/// The EE target height at time t (s) of the press from `start` down by `travel`.
fn target_z(t: f64, start: f64, travel: f64) -> (f64, f64) {
    let t_down = travel / SPEED;
    if t < t_down {
        (start - SPEED * t, -SPEED)
    } else if t < t_down + DWELL {
        (start - travel, 0.0)
    } else if t < 2.0 * t_down + DWELL {
        (start - travel + SPEED * (t - t_down - DWELL), SPEED)
    } else {
        (start, 0.0)
    }
}

fn curve_of(samples: &[(f64, f64, bool)]) -> Curve {
    // samples: (EE z, force, unloading?)
    let Some(onset) = samples.iter().find(|s| s.1 > ONSET_N).map(|s| s.0) else {
        return Curve::default();
    };
    let mut c = Curve::default();
    let mut set = None;
    for &(z, f, unloading) in samples {
        let d = onset - z;
        if !unloading {
            if d >= 0.0 {
                c.loading.push((d, f));
            }
        } else if set.is_none() && f < ONSET_N {
            set = Some(d.max(0.0));
        }
        c.peak = c.peak.max(f);
    }
    c.set = set.unwrap_or(0.0);
    c
}

fn press_point(vertices: &[[f64; 3]]) -> [f64; 3] {
    let zmax = vertices.iter().map(|v| v[2]).fold(f64::MIN, f64::max);
    let top: Vec<&[f64; 3]> = vertices.iter().filter(|v| v[2] > zmax - 0.005).collect();
    let n = top.len() as f64;
    let c = [
        top.iter().map(|v| v[0]).sum::<f64>() / n,
        top.iter().map(|v| v[1]).sum::<f64>() / n,
    ];
    let v = top
        .iter()
        .max_by(|a, b| (a[0] + a[1]).total_cmp(&(b[0] + b[1])))
        .expect("a top vertex");
    let (dx, dy) = (c[0] - v[0], c[1] - v[1]);
    let l = (dx * dx + dy * dy).sqrt().max(1e-9);
    [v[0] + dx / l * 0.005, v[1] + dy / l * 0.005, zmax]
}

/// The MPM curve of `scene`.
pub fn mpm_curve(scene: &Scene, depth: f64) -> Result<Curve, String> {
    let mut world = SimWorld::new(scene, Preset::Default, None).map_err(|e| e.to_string())?;
    world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
    let extremes: Vec<[f64; 3]> = world
        .truth_extremes()
        .iter()
        .map(|v| [v.x, v.y, v.z])
        .collect();
    let p = press_point(&extremes);
    let r = scene.world.ee_radius;
    let start = p[2] + r + 0.002;
    let travel = 0.002 + depth;
    let m = scene.spec.end_effector.mass;
    let d = 2.0 * (K_PRESS * m).sqrt();
    let total = 2.0 * travel / SPEED + DWELL + 0.2;
    let mut samples = Vec::new();
    // Bring the sphere over the press point first (held there, out of contact).
    let hold = |z: f64, vz: f64| ImpedanceTarget {
        position: [p[0], p[1], z],
        velocity: [0.0, 0.0, vz],
        stiffness: [K_PRESS; 3],
        damping: [d; 3],
        feedforward: [0.0; 3],
    };
    let ticks = (total / knead_sim::PERIOD_S).round() as usize;
    let mut state: Box<knead_blocks::RobotState> = knead_blocks::boxed_zeroed();
    world.fill_state(&mut state, 0);
    // Travel above the dough to the start point.
    for k in 0..400 {
        let s = k as f64 / 400.0;
        let e = state.ee_position;
        world.set_target(ImpedanceTarget {
            position: [
                e[0] + (p[0] - e[0]) * s,
                e[1] + (p[1] - e[1]) * s,
                e[2] + (start - e[2]) * s,
            ],
            ..hold(start, 0.0)
        });
        world.step();
    }
    for k in 0..ticks {
        let t = k as f64 * knead_sim::PERIOD_S;
        let (z, vz) = target_z(t, start, travel);
        world.set_target(hold(z, vz));
        let rep = world.step();
        world.fill_state(&mut state, 0);
        samples.push((
            state.ee_position[2],
            rep.contact_force[2],
            t > travel / SPEED + DWELL,
        ));
    }
    Ok(curve_of(&samples))
}

/// The model's step for the press: the scene's `dynamics.dt` (the planner's, up to 0.1 s)
/// is too coarse for the press's explicit 2000 N/m impedance (ω Δt must stay well under 2);
/// stiffness and yield factors do not depend on the step.
const PRESS_DT: f64 = 0.01;

/// The network model's curve of `scene` (its factors already applied).
pub fn model_curve(scene: &Scene, depth: f64) -> Result<Curve, String> {
    let mut fine = scene.world.clone();
    fine.dt = fine.dt.min(PRESS_DT);
    let world = &fine;
    let n = world.vertices();
    let mut stepper = Stepper::new();
    let far = [0.0, 0.0, 0.5];
    let mut state = world.rest_state(far);
    // Settle under gravity for 1 s (the EE far away: only the table).
    let settle = ContactSet {
        ee_vertex: Vec::new(),
        ee_face: Vec::new(),
        table: (0..n).collect(),
    };
    for _ in 0..(1.0 / world.dt).round() as usize {
        state = stepper
            .step(world, &state, &settle, [0.0; 3])
            .map_err(|e| e.to_string())?
            .0;
    }
    let vertices: Vec<[f64; 3]> = (0..n)
        .map(|i| [state.q[3 * i], state.q[3 * i + 1], state.q[3 * i + 2]])
        .collect();
    let p = press_point(&vertices);
    // The contacts the press can close: the sphere against the vertices nearest the press
    // point, the bottom layer on the table (the full set makes every step's LCP 2–3 times
    // larger for pairs that stay open).
    let zmin = vertices.iter().map(|v| v[2]).fold(f64::MAX, f64::min);
    let mut by_distance: Vec<usize> = (0..n).collect();
    let d2 = |i: usize| (0..2).map(|k| (vertices[i][k] - p[k]).powi(2)).sum::<f64>();
    by_distance.sort_by(|&a, &b| d2(a).total_cmp(&d2(b)));
    let mut ee_vertex: Vec<usize> = by_distance.into_iter().take(4).collect();
    ee_vertex.sort_unstable();
    let contacts = ContactSet {
        ee_vertex,
        ee_face: Vec::new(),
        table: (0..n).filter(|&i| vertices[i][2] <= zmin + 0.005).collect(),
    };
    let r = world.ee_radius;
    let start = p[2] + r + 0.002;
    let travel = 0.002 + depth;
    state.q[3 * n..3 * n + 3].copy_from_slice(&[p[0], p[1], start]);
    state.v[3 * n..3 * n + 3].fill(0.0);
    let m = world.ee_mass;
    let d = 2.0 * (K_PRESS * m).sqrt();
    let total = 2.0 * travel / SPEED + DWELL + 0.2;
    let mut samples = Vec::new();
    let steps = (total / world.dt).round() as usize;
    for k in 0..steps {
        let t = k as f64 * world.dt;
        let (zd, vzd) = target_z(t, start, travel);
        let ee = &state.q[3 * n..3 * n + 3];
        let v = &state.v[3 * n..3 * n + 3];
        let u = [
            K_PRESS * (p[0] - ee[0]) - d * v[0],
            K_PRESS * (p[1] - ee[1]) - d * v[1],
            K_PRESS * (zd - ee[2]) + d * (vzd - v[2]),
        ];
        let z_before = ee[2];
        let (next, _) = stepper
            .step(world, &state, &contacts, u)
            .map_err(|e| e.to_string())?;
        // Push-back force: what the impedance force did not turn into EE acceleration.
        let a = (next.v[3 * n + 2] - state.v[3 * n + 2]) / world.dt;
        let push = m * a - u[2];
        samples.push((z_before, push, t > travel / SPEED + DWELL));
        state = next;
    }
    Ok(curve_of(&samples))
}

fn interpolate(c: &[(f64, f64)], d: f64) -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    for w in c.windows(2) {
        let ((d0, f0), (d1, f1)) = (w[0], w[1]);
        if (d0 <= d && d <= d1) || (d1 <= d && d <= d0) {
            let s = if (d1 - d0).abs() > 1e-15 {
                (d - d0) / (d1 - d0)
            } else {
                0.0
            };
            return f0 + s * (f1 - f0);
        }
        if (d0 - d).abs() < best.0 {
            best = ((d0 - d).abs(), f0);
        }
    }
    best.1
}

/// The fit's loss of `model` against `mpm`.
pub fn loss(model: &Curve, mpm: &Curve, depth: f64) -> f64 {
    let scale = mpm.peak.max(1e-6);
    let k = 10;
    let mut sum = 0.0;
    for i in 1..=k {
        let d = depth * i as f64 / (k + 1) as f64;
        let e = (interpolate(&model.loading, d) - interpolate(&mpm.loading, d)) / scale;
        sum += e * e;
    }
    sum / k as f64 + ((model.set - mpm.set) / depth).powi(2)
}

/// The scene text with `network.stiffness_scale` and `network.yield_scale` set.
fn with_scales(text: &str, ks: f64, ys: f64) -> String {
    let text = crate::scene_text::set_key(text, "network", "stiffness_scale", &format!("{ks:.6}"));
    crate::scene_text::set_key(&text, "network", "yield_scale", &format!("{ys:.6}"))
}

/// Fits the factors; returns (stiffness_scale, yield_scale, loss at 1×1, loss at the fit,
/// the MPM curve, the fitted model curve).
pub fn identify(scene: &Scene, depth: f64) -> Result<(f64, f64, f64, f64, Curve, Curve), String> {
    let mpm = mpm_curve(scene, depth)?;
    if mpm.loading.is_empty() {
        return Err("the MPM press never touched the dough".into());
    }
    let text = std::fs::read_to_string(&scene.path)
        .map_err(|e| format!("{}: {e}", scene.path.display()))?;
    let base_k = scene.spec.network.stiffness_scale;
    let base_y = scene.spec.network.yield_scale;
    let eval = |ks: f64, ys: f64| -> Result<(f64, Curve), String> {
        let s = knead_model::parse_scene(&with_scales(&text, ks, ys), &scene.path)
            .map_err(|e| e.to_string())?;
        let c = model_curve(&s, depth)?;
        Ok((loss(&c, &mpm, depth), c))
    };
    let (formula_loss, _) = eval(base_k, base_y)?;
    let mut best = (f64::INFINITY, base_k, base_y);
    let mut span = 10f64.ln();
    let (mut ck, mut cy) = (base_k, base_y);
    for _round in 0..2 {
        for i in 0..7 {
            for j in 0..7 {
                let ks = ck * (span * (i as f64 / 3.0 - 1.0)).exp();
                let ys = cy * (span * (j as f64 / 3.0 - 1.0)).exp();
                if let Ok((l, _)) = eval(ks, ys)
                    && l < best.0
                {
                    best = (l, ks, ys);
                }
            }
        }
        (ck, cy) = (best.1, best.2);
        span /= 3.0;
    }
    let (l, fitted) = eval(best.1, best.2)?;
    Ok((best.1, best.2, formula_loss, l, mpm, fitted))
}

pub fn run(args: IdentifyArgs) -> Result<(), CliError> {
    if !(args.depth.is_finite() && args.depth > 0.0 && args.depth < 0.05) {
        return Err(CliError::input(format!(
            "--depth: expected a depth in (0, 0.05) m, got {}",
            args.depth
        )));
    }
    let scene = knead_model::load_scene(&args.scene).map_err(|e| CliError::input(e.to_string()))?;
    let (ks, ys, before, after, mpm, fitted) =
        identify(&scene, args.depth).map_err(CliError::input)?;
    if let Some(out) = &args.out {
        let text = std::fs::read_to_string(&args.scene)
            .map_err(|e| CliError::input(format!("{}: {e}", args.scene.display())))?;
        std::fs::write(out, with_scales(&text, ks, ys))
            .map_err(|e| CliError::input(format!("{}: {e}", out.display())))?;
    }
    let json = serde_json::json!({
        "stiffness_scale": ks,
        "yield_scale": ys,
        "loss_formula": before,
        "loss_identified": after,
        "mpm": { "peak_n": mpm.peak, "set_mm": mpm.set * 1e3 },
        "model_formula_scales": [scene.spec.network.stiffness_scale, scene.spec.network.yield_scale],
        "model_identified": { "peak_n": fitted.peak, "set_mm": fitted.set * 1e3 },
        "out": args.out.as_ref().map(|p| p.display().to_string()),
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json).expect("JSON"));
    } else {
        println!(
            "identified: stiffness_scale {ks:.3}, yield_scale {ys:.3}; loss {before:.4} (formulas) -> {after:.4}\n\
             MPM press: peak {:.3} N, set {:.2} mm; model: peak {:.3} N, set {:.2} mm",
            mpm.peak,
            mpm.set * 1e3,
            fitted.peak,
            fitted.set * 1e3
        );
        if let Some(out) = &args.out {
            println!("wrote {}", out.display());
        }
    }
    Ok(())
}
