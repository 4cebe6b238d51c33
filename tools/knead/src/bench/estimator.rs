//! `knead bench estimator`: vertex error against the simulator's truth (p50/p99 over vertices
//! and frames of the scripted press) and time per frame, on particle clouds and on depth clouds
//! of 8192 points with σ = 1 mm and 2 mm (and 1% flying pixels). The depth camera sees the EE
//! sphere and the estimator masks it by the EE's pose, as the service does; the error is also
//! given separately for frames at rest and frames while the sphere presses (any contact
//! force), where the published vertices include the ones the sphere hides (held, flagged)
//! and `seen` the others alone.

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
        cases.insert(name.into(), case(&scene, depth, true)?);
        if name == "depth_sigma1mm" {
            // The baseline in the same run: the earlier pipeline, whose camera did not see
            // the tool and whose estimator masked nothing.
            cases.insert(
                "depth_sigma1mm_ee_not_drawn".into(),
                case(&scene, depth, false)?,
            );
        }
    }
    Ok(json!({ "scene": scene_path.display().to_string(), "cases": cases }))
}

fn case(scene: &knead_model::Scene, depth: bool, ee_in_view: bool) -> Result<Value, String> {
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
    let (mut rest, mut pressing, mut pressing_seen) = (Vec::new(), Vec::new(), Vec::new());
    let (mut pressing_frames, mut occluded_vertices, mut vertex_frames) = (0, 0, 0);
    let ee_radius = scene.world.ee_radius;
    let splat = est.settings().splat_radius;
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
        world.fill_cloud_seeing(&mut cloud, 0, ee_in_view);
        // Thinned evenly over the image to at most 8192 points, as the renderer thins (a
        // prefix would keep only the image's top rows).
        let n = if depth {
            thin_evenly(&mut cloud.points, cloud.count as usize, DEPTH_POINTS)
        } else {
            cloud.count as usize
        };
        points = n;
        let t = world.scene_time_ns() as f64 * 1e-9;
        let pose = ee_in_view.then(|| world.ee_position());
        let mask = knead_estimator::ee_mask(&cloud, pose, ee_radius, splat);
        let points = &cloud.points[..3 * n];
        let start = Instant::now();
        let e = match &mask {
            Some(m) => est.update_masked(points, depth, t, m),
            None => est.update(points, depth, t),
        };
        frame_ns.push(start.elapsed().as_nanos() as f64);
        if e.too_few_points {
            refused += 1;
            continue;
        }
        let in_contact = world.last_tick().contact_force.iter().any(|f| *f != 0.0);
        pressing_frames += usize::from(in_contact);
        let truth = world.truth_extremes().to_vec();
        for ((p, q), hidden) in est.positions().iter().zip(&truth).zip(est.occluded()) {
            let err = (p - q).norm() * 1e3;
            errors.push(err);
            if in_contact {
                pressing.push(err);
                vertex_frames += 1;
                occluded_vertices += usize::from(*hidden);
                if !hidden {
                    pressing_seen.push(err);
                }
            } else {
                rest.push(err);
            }
        }
    }
    if errors.is_empty() {
        return Err("no frame could be estimated".into());
    }
    for v in [
        &mut errors,
        &mut rest,
        &mut pressing,
        &mut pressing_seen,
        &mut frame_ns,
    ] {
        v.sort_by(f64::total_cmp);
    }
    let q = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    // Quantiles of a set that may be empty (no frame in contact, none at rest): null.
    let qn = |v: &[f64], p: f64| (!v.is_empty()).then(|| q(v, p));
    Ok(json!({
        "p50_mm": q(&errors, 0.5),
        "p99_mm": q(&errors, 0.99),
        "at_rest": { "p50_mm": qn(&rest, 0.5), "p99_mm": qn(&rest, 0.99) },
        "pressing": {
            "frames": pressing_frames,
            "p50_mm": qn(&pressing, 0.5),
            "p99_mm": qn(&pressing, 0.99),
            "seen_p50_mm": qn(&pressing_seen, 0.5),
            "seen_p99_mm": qn(&pressing_seen, 0.99),
            "occluded_fraction": occluded_vertices as f64 / vertex_frames.max(1) as f64,
        },
        "frame_us": q(&frame_ns, 0.5) * 1e-3,
        "frame_us_p99": q(&frame_ns, 0.99) * 1e-3,
        "points": points,
        "frames": frame_ns.len(),
        "refused": refused,
    }))
}

/// Keeps every k-th of the first `count` points (interleaved x y z), the smallest k that
/// leaves at most `max`, in place; returns how many are kept.
fn thin_evenly(points: &mut [f64], count: usize, max: usize) -> usize {
    let stride = count.div_ceil(max.max(1)).max(1);
    let mut kept = 0;
    for i in (0..count).step_by(stride) {
        points.copy_within(3 * i..3 * i + 3, 3 * kept);
        kept += 1;
    }
    kept
}

/// A table for people.
pub fn print(r: &Value) {
    println!(
        "{:<30} {:>7} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10}",
        "case",
        "points",
        "p50 mm",
        "p99 mm",
        "rest p99",
        "press p50",
        "press p99",
        "seen p99",
        "occluded",
        "frame µs",
        "p99 µs"
    );
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    if let Some(cases) = r["cases"].as_object() {
        for (name, c) in cases {
            let p = &c["pressing"];
            println!(
                "{:<30} {:>7} {:>8.2} {:>8.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>8.1}% {:>10.1} {:>10.1}",
                name,
                c["points"],
                f(&c["p50_mm"]),
                f(&c["p99_mm"]),
                f(&c["at_rest"]["p99_mm"]),
                f(&p["p50_mm"]),
                f(&p["p99_mm"]),
                f(&p["seen_p99_mm"]),
                100.0 * f(&p["occluded_fraction"]),
                f(&c["frame_us"]),
                f(&c["frame_us_p99"])
            );
        }
    }
}
