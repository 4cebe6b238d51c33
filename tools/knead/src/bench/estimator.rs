//! `knead bench estimator`: vertex error against the simulator's truth (p50/p99 over vertices
//! and frames of the scripted press) and time per frame, on particle clouds and on depth clouds
//! of 8192 points with σ = 1 mm and 2 mm (and 1% flying pixels).

use std::path::Path;
use std::time::Instant;

use knead_blocks::{PointCloud, boxed_zeroed};
use knead_mpm::ImpedanceTarget;
use knead_perception::VertexEstimator;
use knead_sim::{PERIOD_S, Preset, SimWorld};
use serde_json::{Value, json};

/// Points per depth frame (the 8192).
const DEPTH_POINTS: usize = 8192;

pub fn run(scene_path: &Path) -> Result<Value, String> {
    let base = knead_model::load_scene(scene_path).map_err(|e| e.to_string())?;
    let mut cases = serde_json::Map::new();
    for (name, depth, sigma, outliers) in [
        ("particles", false, 0.0, 0.0),
        ("depth_sigma1mm", true, 0.001, 0.0),
        ("depth_sigma2mm", true, 0.002, 0.0),
        ("depth_sigma1mm_outliers1pct", true, 0.001, 0.01),
    ] {
        let mut scene = base.clone();
        let cam = &mut scene.spec.camera;
        cam.mode = if depth { "depth" } else { "particles" }.into();
        cam.noise_sigma = sigma;
        cam.outlier_fraction = outliers;
        // Enough pixels on the dough for 8192 points after dropout; the renderer thins evenly.
        cam.width = 640;
        cam.height = 480;
        cases.insert(name.into(), case(&scene, depth)?);
    }
    Ok(json!({ "scene": scene_path.display().to_string(), "cases": cases }))
}

fn case(scene: &knead_model::Scene, depth: bool) -> Result<Value, String> {
    let mut world = SimWorld::new(scene, Preset::Default, None).map_err(|e| e.to_string())?;
    world.settle(scene.spec.mpm.settle_seconds, scene.spec.mpm.settle_damping);
    let mut est: VertexEstimator = knead_estimator::estimator_for(scene)?;
    let script = scene
        .spec
        .script
        .clone()
        .ok_or("the scene needs a [script] section")?;
    let k = script.stiffness;
    let d = 2.0 * (k * scene.spec.end_effector.mass).sqrt();
    let mut cloud = boxed_zeroed::<PointCloud>();
    let ticks = ((script.duration() + 0.2) / PERIOD_S).round() as u64;
    let mut errors = Vec::new();
    let mut frame_ns = Vec::new();
    let mut points = 0;
    let mut refused = 0;
    for tick in 0..ticks {
        let (position, velocity) = script.target(tick as f64 * PERIOD_S);
        world.set_target(ImpedanceTarget {
            position,
            velocity,
            stiffness: [k; 3],
            damping: [d; 3],
            feedforward: [0.0; 3],
        });
        world.step();
        if !world.camera_due() {
            continue;
        }
        world.fill_cloud(&mut cloud, 0);
        let n = if depth {
            (cloud.count as usize).min(DEPTH_POINTS)
        } else {
            cloud.count as usize
        };
        points = n;
        let t = world.scene_time_ns() as f64 * 1e-9;
        let start = Instant::now();
        let e = est.update(&cloud.points[..3 * n], depth, t);
        frame_ns.push(start.elapsed().as_nanos() as f64);
        if e.too_few_points {
            refused += 1;
            continue;
        }
        let truth = world.truth_extremes().to_vec();
        for (p, q) in est.positions().iter().zip(&truth) {
            errors.push((p - q).norm() * 1e3);
        }
    }
    if errors.is_empty() {
        return Err("no frame could be estimated".into());
    }
    errors.sort_by(f64::total_cmp);
    frame_ns.sort_by(f64::total_cmp);
    let q = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    Ok(json!({
        "p50_mm": q(&errors, 0.5),
        "p99_mm": q(&errors, 0.99),
        "frame_us": q(&frame_ns, 0.5) * 1e-3,
        "frame_us_p99": q(&frame_ns, 0.99) * 1e-3,
        "points": points,
        "frames": frame_ns.len(),
        "refused": refused,
    }))
}

/// A table for people.
pub fn print(r: &Value) {
    println!(
        "{:<30} {:>7} {:>8} {:>8} {:>10} {:>10}",
        "case", "points", "p50 mm", "p99 mm", "frame µs", "p99 µs"
    );
    if let Some(cases) = r["cases"].as_object() {
        for (name, c) in cases {
            println!(
                "{:<30} {:>7} {:>8.2} {:>8.2} {:>10.1} {:>10.1}",
                name,
                c["points"],
                c["p50_mm"].as_f64().unwrap_or(f64::NAN),
                c["p99_mm"].as_f64().unwrap_or(f64::NAN),
                c["frame_us"].as_f64().unwrap_or(f64::NAN),
                c["frame_us_p99"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
}
