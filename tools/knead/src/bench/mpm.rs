//! `knead bench mpm`: particle·steps per second and real-time factor of the MPM dough with 1
//! and 2 threads on the default scene and its fine preset, the simulator process alone and
//! beside the other stages, taichi on the same scene in the same run (`--vs taichi`), and
//! speed against vertex error across resolutions (`--accuracy`).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use knead_model::Scene;
use knead_mpm::ImpedanceTarget;
use knead_sim::{PERIOD_S, Preset, SimWorld, block_box};
use nalgebra::Vector3;
use serde_json::{Value, json};

/// What `knead bench mpm` runs.
pub struct MpmBenchOptions {
    /// The scene (default: shared/scenes/flatten.toml).
    pub scene: PathBuf,
    /// Scene seconds timed per in-process case.
    pub seconds: f64,
    /// Python of a venv with taichi 1.7.4, for the peer.
    pub taichi: Option<PathBuf>,
    /// Also measure vertex error against resolution.
    pub accuracy: bool,
    /// With `accuracy`: the plot.
    pub png: Option<PathBuf>,
}

/// The default scene file of the workspace.
pub fn default_scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/flatten.toml")
}

fn world(scene: &Scene, preset: Preset, threads: usize) -> Result<SimWorld, String> {
    let mut w = SimWorld::new(scene, preset, Some(threads)).map_err(|e| e.to_string())?;
    w.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
    Ok(w)
}

/// Times `ticks` robot periods with the EE held where it starts (what the peer simulates).
fn time_hold(w: &mut SimWorld, ticks: u64) -> (f64, u64) {
    let steps0 = w.solver().total_particle_steps();
    let start = Instant::now();
    for _ in 0..ticks {
        w.step();
    }
    (
        start.elapsed().as_secs_f64(),
        w.solver().total_particle_steps() - steps0,
    )
}

/// The scene's script as an impedance target at time `t`.
fn scripted(scene: &Scene, t: f64) -> Option<ImpedanceTarget> {
    let s = scene.spec.script.as_ref()?;
    let (position, velocity) = s.target(t);
    let k = s.stiffness;
    let d = 2.0 * (k * scene.spec.end_effector.mass).sqrt();
    Some(ImpedanceTarget {
        position,
        velocity,
        stiffness: [k; 3],
        damping: [d; 3],
        feedforward: [0.0; 3],
    })
}

fn case(particles: usize, threads: usize, steps: u64, wall: f64, scene_s: f64) -> Value {
    json!({
        "particles": particles,
        "threads": threads,
        "particle_steps_per_s": steps as f64 / wall.max(1e-12),
        "realtime_factor": scene_s / wall.max(1e-12),
    })
}

pub fn run(o: &MpmBenchOptions) -> Result<Value, String> {
    let scene = knead_model::load_scene(&o.scene).map_err(|e| e.to_string())?;
    let ticks = (o.seconds / PERIOD_S).round() as u64;
    let mut cases = serde_json::Map::new();
    let mut substeps = 1;
    for (preset, pname) in [(Preset::Default, "default"), (Preset::Fine, "fine")] {
        for threads in [1, 2] {
            let mut w = world(&scene, preset, threads)?;
            if preset == Preset::Default {
                substeps = w.solver().substeps_for(PERIOD_S);
            }
            let t = if preset == Preset::Fine {
                ticks / 2
            } else {
                ticks
            };
            let (wall, steps) = time_hold(&mut w, t.max(1));
            cases.insert(
                format!("{pname}_{threads}t"),
                case(
                    w.solver().particles().len(),
                    threads,
                    steps,
                    wall,
                    t as f64 * PERIOD_S,
                ),
            );
        }
    }
    if scene.spec.script.is_some() {
        let mut w = world(&scene, Preset::Default, 2)?;
        let steps0 = w.solver().total_particle_steps();
        let n = ((scene.spec.script.as_ref().map_or(0.0, |s| s.duration())) / PERIOD_S) as u64;
        let start = Instant::now();
        for tick in 0..n {
            if let Some(target) = scripted(&scene, tick as f64 * PERIOD_S) {
                w.set_target(target);
            }
            w.step();
        }
        let wall = start.elapsed().as_secs_f64();
        let steps = w.solver().total_particle_steps() - steps0;
        cases.insert(
            "default_press_2t".into(),
            case(
                w.solver().particles().len(),
                2,
                steps,
                wall,
                n as f64 * PERIOD_S,
            ),
        );
    }
    let particles = cases["default_2t"]["particles"].as_u64().unwrap_or(0) as usize;
    for (name, with_others) in [
        ("sim_process", false),
        ("sim_process_with_estimator_recorder", true),
    ] {
        let stats = sim_process(&o.scene, 3.0, with_others)?;
        cases.insert(
            name.into(),
            json!({
                "particles": particles,
                "threads": scene.spec.mpm.threads,
                "particle_steps_per_s": stats["particle_steps_per_s"],
                "realtime_factor": stats["realtime_factor"],
            }),
        );
    }
    let mut out = json!({
        "scene": o.scene.display().to_string(),
        "seconds": o.seconds,
        "cases": cases,
    });
    if let Some(python) = &o.taichi {
        let mut peer = serde_json::Map::new();
        let mut ratios = serde_json::Map::new();
        for threads in [1, 2] {
            let r = taichi(python, &scene, substeps, ticks, threads, None)?;
            let name = format!("default_{threads}t");
            let ours = out["cases"][&name]["particle_steps_per_s"]
                .as_f64()
                .unwrap_or(0.0);
            let theirs = r["particle_steps_per_s"].as_f64().unwrap_or(f64::NAN);
            ratios.insert(name.clone(), json!(ours / theirs));
            peer.insert(name, r);
        }
        // The scripted press, the sphere moving and two-way coupled, on both (2 threads).
        if scene.spec.script.is_some() && out["cases"]["default_press_2t"].is_object() {
            let n = (scene.spec.script.as_ref().map_or(0.0, |s| s.duration()) / PERIOD_S) as u64;
            let (mut targets, mut velocities) = (Vec::new(), Vec::new());
            let mut drive = (0.0, 0.0);
            for tick in 0..n {
                if let Some(t) = scripted(&scene, tick as f64 * PERIOD_S) {
                    targets.push(t.position);
                    velocities.push(t.velocity);
                    drive = (t.stiffness[0], t.damping[0]);
                }
            }
            let press = json!({
                "targets": targets,
                "velocities": velocities,
                "stiffness": drive.0,
                "damping": drive.1,
                "mass": scene.spec.end_effector.mass,
            });
            let r = taichi(python, &scene, substeps, n, 2, Some(press))?;
            let ours = out["cases"]["default_press_2t"]["particle_steps_per_s"]
                .as_f64()
                .unwrap_or(0.0);
            let theirs = r["particle_steps_per_s"].as_f64().unwrap_or(f64::NAN);
            ratios.insert("default_press_2t".into(), json!(ours / theirs));
            peer.insert("default_press_2t".into(), r);
        }
        out["peer"] = Value::Object(peer);
        out["knead_over_taichi"] = Value::Object(ratios);
    }
    if o.accuracy {
        out["accuracy"] = accuracy(&scene, o.png.as_deref())?;
    }
    Ok(out)
}

/// Runs knead-sim (optionally beside knead-estimator and knead-recorder) for `seconds` of
/// scene time on a private bus; returns its statistics.
fn sim_process(scene: &Path, seconds: f64, with_others: bool) -> Result<Value, String> {
    let prefix = format!("kbench{}_", std::process::id());
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let stats = dir.path().join("sim.json");
    let mut others = Vec::new();
    if with_others {
        for (bin, args) in [
            (
                "knead-estimator",
                vec!["--scene".to_string(), scene.display().to_string()],
            ),
            (
                "knead-recorder",
                vec![
                    "--out".to_string(),
                    dir.path().join("run.mcap").display().to_string(),
                    "--quiet".into(),
                ],
            ),
        ] {
            let child = Command::new(super::sibling_exe(bin)?)
                .args(&args)
                .env(knead_bus::PREFIX_ENV, &prefix)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .map_err(|e| format!("cannot start {bin}: {e}"))?;
            others.push(child);
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    let status = Command::new(super::sibling_exe("knead-sim")?)
        .arg("--scene")
        .arg(scene)
        .args(["--seconds", &seconds.to_string(), "--stats-json"])
        .arg(&stats)
        .env(knead_bus::PREFIX_ENV, &prefix)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map_err(|e| format!("cannot start knead-sim: {e}"))?;
    for mut c in others {
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(c.id() as i32, libc::SIGINT) };
        let _ = c.wait();
    }
    knead_bus::remove_bus_resources(&prefix);
    if !status.success() {
        return Err(format!("knead-sim failed ({status})"));
    }
    let text = std::fs::read_to_string(&stats).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| e.to_string())
}

/// tools/peers/taichi_mpm.py on the same scene.
fn taichi(
    python: &Path,
    scene: &Scene,
    substeps: usize,
    ticks: u64,
    threads: usize,
    press: Option<Value>,
) -> Result<Value, String> {
    let (lo, size) = block_box(scene);
    let spec = &scene.spec;
    let cfg = json!({
        "dx": spec.mpm.dx,
        "ppc": spec.mpm.particles_per_cell_axis,
        "size": size,
        "min_corner": lo,
        "substeps_per_tick": substeps,
        "E": spec.material.youngs_modulus,
        "nu": spec.material.poisson_ratio,
        "yield_stress": spec.material.yield_stress,
        "density": spec.material.density,
        "table_friction": spec.table.friction,
        "sphere_center": spec.end_effector.position,
        "sphere_radius": spec.end_effector.radius,
        "gravity": spec.dynamics.gravity,
        "ticks": ticks,
        "threads": threads,
        "press": press,
    });
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../peers/taichi_mpm.py");
    // The configuration through stdin: a press's per-tick targets outgrow an argument.
    let mut child = Command::new(python)
        .arg(&script)
        .arg("-")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().expect("piped");
        stdin
            .write_all(cfg.to_string().as_bytes())
            .map_err(|e| format!("taichi peer stdin: {e}"))?;
    }
    let out = child
        .wait_with_output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(format!(
            "taichi peer failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ));
    }
    let line = String::from_utf8_lossy(&out.stdout);
    let line = line.lines().last().unwrap_or("");
    serde_json::from_str(line).map_err(|e| format!("taichi peer output {line:?}: {e}"))
}

/// Vertex (extreme-point) error of coarser resolutions against the finest, on the scripted
/// press, against their speed.
fn accuracy(scene: &Scene, png: Option<&Path>) -> Result<Value, String> {
    let script = scene
        .spec
        .script
        .as_ref()
        .ok_or("--accuracy needs a [script] section in the scene")?;
    let duration = script.duration() + 0.2;
    let ticks = (duration / PERIOD_S).round() as u64;
    let every = 100; // sample the vertices every 100 ms
    let dxs = [0.015, 0.01, 0.0075, 0.005, 0.00375];
    let mut runs = Vec::new();
    for &dx in &dxs {
        let mut s = scene.clone();
        s.spec.mpm.dx = dx;
        let mut w = world(&s, Preset::Default, 2)?;
        let steps0 = w.solver().total_particle_steps();
        let mut samples: Vec<Vec<Vector3<f64>>> = Vec::new();
        let mut busy = 0.0;
        for tick in 0..ticks {
            if let Some(target) = scripted(&s, tick as f64 * PERIOD_S) {
                w.set_target(target);
            }
            let t0 = Instant::now();
            w.step();
            busy += t0.elapsed().as_secs_f64();
            if tick % every == every - 1 {
                // The outermost particles sit half a particle spacing inside the surface they
                // sample: move each extreme out by that along its direction's signs, so
                // resolutions are compared on the dough's surface, not on their sampling.
                let half = 0.5 * dx / s.spec.mpm.particles_per_cell_axis as f64;
                let dirs = w.layout().directions.clone();
                let surface: Vec<Vector3<f64>> = w
                    .truth_extremes()
                    .iter()
                    .zip(&dirs)
                    .map(|(p, d)| {
                        p + d.map(|c| {
                            if c.abs() < 1e-9 {
                                0.0
                            } else {
                                half * c.signum()
                            }
                        })
                    })
                    .collect();
                samples.push(surface);
            }
        }
        let steps = w.solver().total_particle_steps() - steps0;
        runs.push((
            dx,
            w.solver().particles().len(),
            steps as f64 / busy,
            duration / busy,
            samples,
        ));
    }
    let reference = runs.last().expect("runs").4.clone();
    let mut rows = Vec::new();
    let mut p50s = Vec::new();
    let mut maxes = Vec::new();
    for (dx, particles, pst, rtf, samples) in &runs {
        let mut errs: Vec<f64> = samples
            .iter()
            .zip(&reference)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).norm()))
            .collect();
        errs.sort_by(f64::total_cmp);
        let pick = |q: f64| errs[((errs.len() - 1) as f64 * q).round() as usize] * 1e3;
        let (p50, max) = (pick(0.5), pick(1.0));
        if *dx != dxs[dxs.len() - 1] {
            p50s.push((*rtf, p50));
            maxes.push((*rtf, max));
        }
        rows.push(json!({
            "dx_mm": dx * 1e3,
            "particles": particles,
            "particle_steps_per_s": pst,
            "realtime_factor": rtf,
            "vertex_error_p50_mm": p50,
            "vertex_error_max_mm": max,
        }));
    }
    if let Some(path) = png {
        crate::plot::panels(
            path,
            "MPM resolution: speed against vertex error (scripted press, vs Δx 3.75 mm)",
            "real-time factor (2 threads; Δx 15, 10, 7.5, 5 mm)",
            "vertex error (mm)",
            &[
                crate::plot::Series {
                    label: "p50 over vertices and frames",
                    points: &p50s,
                },
                crate::plot::Series {
                    label: "max",
                    points: &maxes,
                },
            ],
        )?;
    }
    Ok(json!({ "reference_dx_mm": dxs[dxs.len() - 1] * 1e3, "rows": rows }))
}

/// A table for people.
pub fn print(r: &Value) {
    println!(
        "{:<40} {:>9} {:>7} {:>16} {:>10}",
        "case", "particles", "threads", "particle·steps/s", "RT factor"
    );
    let row = |name: &str, c: &Value| {
        println!(
            "{:<40} {:>9} {:>7} {:>16.3e} {:>10.2}",
            name,
            c["particles"],
            c["threads"],
            c["particle_steps_per_s"].as_f64().unwrap_or(f64::NAN),
            c["realtime_factor"].as_f64().unwrap_or(f64::NAN)
        )
    };
    if let Some(cases) = r["cases"].as_object() {
        for (name, c) in cases {
            row(name, c);
        }
    }
    if let Some(peer) = r["peer"].as_object() {
        for (name, c) in peer {
            row(&format!("taichi {name}"), c);
        }
        if let Some(ratios) = r["knead_over_taichi"].as_object() {
            for (name, v) in ratios {
                println!(
                    "knead / taichi particle·steps/s, {name}: {:.2}×",
                    v.as_f64().unwrap_or(f64::NAN)
                );
            }
        }
    }
    if let Some(rows) = r["accuracy"]["rows"].as_array() {
        println!(
            "\nspeed against error (vs Δx {} mm):",
            r["accuracy"]["reference_dx_mm"]
        );
        println!(
            "{:>7} {:>9} {:>16} {:>10} {:>10} {:>10}",
            "Δx mm", "particles", "particle·steps/s", "RT factor", "p50 mm", "max mm"
        );
        for row in rows {
            println!(
                "{:>7.2} {:>9} {:>16.3e} {:>10.2} {:>10.2} {:>10.2}",
                row["dx_mm"].as_f64().unwrap_or(0.0),
                row["particles"],
                row["particle_steps_per_s"].as_f64().unwrap_or(0.0),
                row["realtime_factor"].as_f64().unwrap_or(0.0),
                row["vertex_error_p50_mm"].as_f64().unwrap_or(0.0),
                row["vertex_error_max_mm"].as_f64().unwrap_or(0.0)
            );
        }
    }
}
