//! `knead task judge RUN.mcap [--json] [--png OUT.png] [--scene FILE]`: the task's result
//! from the log alone — every MPM particle of every camera frame (`/knead/sim/particles`)
//! and the scene stored in the file's metadata — by [`knead_judge`]: flatten by the top
//! surface's height map (5 mm columns, each its highest particle; reached iff p90 ≤
//! target + tolerance and max ≤ target + 2·tolerance on every frame of the last second or longer),
//! push by the centroid and the footprint's principal axis.
//!
//! `--json` prints one object with the keys `task`, `reached`, `reached_at_s` and `metrics`
//! (the last frame's measures), and beside them `first_held_s`, `start` (the first frame's
//! measures), `frames`, `missing_frames` (sequence gaps of `sim/particles`, undecodable
//! frames, and one for a corrupt tail) and
//! `lost_particles`. Exit 0 when the log was judged, whatever the verdict; 2 when it could
//! not be (no scene, no particle frames, not an MCAP).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use knead_blocks::{BlockKind, PointCloud, from_bytes};
use knead_judge::{Frame, Judge, Verdict};
use knead_model::Scene;
use serde_json::{Value, json};

use crate::CliError;

/// `knead task …`.
#[derive(clap::Subcommand, Debug)]
pub enum TaskCommand {
    /// Judge a recorded run on the simulator's truth in its log.
    Judge(JudgeArgs),
}

/// `knead task judge` arguments.
#[derive(clap::Args, Debug)]
pub struct JudgeArgs {
    /// The recorded run (MCAP).
    pub file: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Draw the height maps at start and end and p90 / max over time into this PNG.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// The scene, when the log's metadata has none (it always has, when a knead recorder
    /// or `knead sim run` wrote it).
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

/// A judged log.
pub struct JudgedLog {
    /// The judge, every frame pushed.
    pub judge: Judge,
    /// Sequence gaps in `sim/particles` (frames the recorder lost).
    pub missing_frames: u64,
}

/// Judges `path`; `scene` overrides the scene of its metadata.
pub fn judge_log(path: &Path, scene: Option<&Path>) -> Result<JudgedLog, String> {
    // Both callbacks below fill these: the metadata the scene, the samples the judge.
    let scene: RefCell<Option<Scene>> = RefCell::new(match scene {
        Some(p) => Some(knead_model::load_scene(p).map_err(|e| e.to_string())?),
        None => None,
    });
    let mut judge: Option<Judge> = None;
    let problem: RefCell<Option<String>> = RefCell::new(None);
    let mut last_seq: Option<u64> = None;
    let mut missing = 0u64;
    let on_metadata = |m: &BTreeMap<String, String>| {
        if scene.borrow().is_some() {
            return;
        }
        let Some(text) = m.get("scene") else {
            return;
        };
        let name = m.get("scene_file").map_or_else(
            || format!("{} (metadata: scene)", path.display()),
            |f| f.clone(),
        );
        match knead_model::parse_scene(text, Path::new(&name)) {
            Ok(s) => *scene.borrow_mut() = Some(s),
            Err(e) => {
                *problem.borrow_mut() =
                    Some(format!("the scene in {}'s metadata: {e}", path.display()))
            }
        }
    };
    let scan = knead_log::read_blocks_with_metadata(
        path,
        |m| on_metadata(m),
        |s| {
            if s.kind != BlockKind::SimParticles || problem.borrow().is_some() {
                return;
            }
            let Some(cloud) = from_bytes::<PointCloud>(s.body) else {
                // Undecodable: a frame the judge did not see.
                missing += 1;
                return;
            };
            if judge.is_none() {
                let sc = scene.borrow();
                let Some(sc) = sc.as_ref() else {
                    *problem.borrow_mut() = Some(format!(
                        "{}: no scene before the first sim/particles frame (give --scene)",
                        path.display()
                    ));
                    return;
                };
                match crate::judge_task::judge_task(sc) {
                    Some(t) => judge = Some(Judge::new(t)),
                    None => {
                        *problem.borrow_mut() = Some(format!(
                            "{}: task: the run's scene has no [task] to judge",
                            sc.path.display()
                        ));
                        return;
                    }
                }
            }
            if let Some(prev) = last_seq
                && cloud.header.seq > prev + 1
            {
                missing += cloud.header.seq - prev - 1;
            }
            last_seq = Some(cloud.header.seq);
            let n = (cloud.count as usize).min(knead_blocks::capacity::MAX_POINTS);
            let t = cloud.header.scene_time_ns as f64 * 1e-9;
            judge
                .as_mut()
                .expect("set above")
                .push_frame(t, &cloud.points[..3 * n]);
        },
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(p) = problem.into_inner() {
        return Err(p);
    }
    if let knead_log::StreamEnd::Corrupt { at_byte, detail } = &scan.end
        && judge.is_none()
    {
        return Err(format!(
            "{}: not a readable MCAP file (at byte {at_byte}: {detail})",
            path.display()
        ));
    }
    if matches!(scan.end, knead_log::StreamEnd::Corrupt { .. }) {
        // A corrupt tail (a recorder that died mid-write) may hide frames: never "reached".
        missing += 1;
    }
    if scene.into_inner().is_none() {
        return Err(format!(
            "{}: the log's metadata has no scene (give --scene)",
            path.display()
        ));
    }
    let judge = judge.ok_or_else(|| {
        format!(
            "{}: no /knead/sim/particles frames: the run was recorded without the simulator's particles, so there is no truth to judge",
            path.display()
        )
    })?;
    Ok(JudgedLog {
        judge,
        missing_frames: missing,
    })
}

/// A frame's measures as JSON (mm, cm², degrees).
pub fn frame_json(f: &Frame) -> Value {
    match (f.flatten, f.push) {
        (Some(m), _) => json!({
            "time_s": f.time,
            "p50_mm": m.p50 * 1e3,
            "p90_mm": m.p90 * 1e3,
            "max_mm": m.max * 1e3,
            "footprint_cm2": m.footprint * 1e4,
            "columns": m.columns,
            "particles": m.particles,
            "holds": f.holds,
        }),
        (_, Some(m)) => json!({
            "time_s": f.time,
            "centroid_mm": [m.centroid[0] * 1e3, m.centroid[1] * 1e3, m.centroid[2] * 1e3],
            "centroid_error_mm": m.error * 1e3,
            "yaw_deg": m.yaw.to_degrees(),
            "anisotropy": m.anisotropy,
            "particles": m.particles,
            "holds": f.holds,
        }),
        _ => Value::Null,
    }
}

/// The verdict as the contract's JSON: `task`, `reached`, `reached_at_s`, `metrics`, and
/// the details beside them.
pub fn verdict_json(v: &Verdict, missing_frames: u64) -> Value {
    let mut metrics = frame_json(&v.end);
    if let (Some(s), Some(e), Value::Object(m)) = (v.start.push, v.end.push, &mut metrics) {
        m.insert("yaw_change_deg".into(), json!((e.yaw - s.yaw).to_degrees()));
    }
    json!({
        "task": v.task,
        "reached": v.reached && missing_frames == 0,
        "reached_at_s": v.reached_at_s,
        "metrics": metrics,
        "first_held_s": v.first_held_s,
        "start": frame_json(&v.start),
        "frames": v.frames,
        "missing_frames": missing_frames,
        "lost_particles": v.lost_particles,
    })
}

/// Prints the verdict for a person.
pub fn print(v: &Value) {
    let m = &v["metrics"];
    let s = &v["start"];
    let reached = if v["reached"].as_bool() == Some(true) {
        format!(
            "reached at {:.2} s",
            v["reached_at_s"].as_f64().unwrap_or(f64::NAN)
        )
    } else {
        "NOT reached".to_string()
    };
    let f = |x: &Value, k: &str| x[k].as_f64().unwrap_or(f64::NAN);
    match v["task"].as_str() {
        Some("flatten") => println!(
            "task flatten: {reached} — top surface p50 {:.1} / p90 {:.1} / max {:.1} mm (start {:.1} / {:.1} / {:.1}), footprint {:.0} cm², {} particles, {} frames",
            f(m, "p50_mm"),
            f(m, "p90_mm"),
            f(m, "max_mm"),
            f(s, "p50_mm"),
            f(s, "p90_mm"),
            f(s, "max_mm"),
            f(m, "footprint_cm2"),
            m["particles"],
            v["frames"]
        ),
        _ => println!(
            "task push: {reached} — centroid error {:.1} mm (start {:.1} mm), footprint yaw {:.1}° ({:+.1}°), {} frames",
            f(m, "centroid_error_mm"),
            f(s, "centroid_error_mm"),
            f(m, "yaw_deg"),
            f(m, "yaw_change_deg"),
            v["frames"]
        ),
    }
    let lost = v["lost_particles"].as_u64().unwrap_or(0);
    let missing = v["missing_frames"].as_u64().unwrap_or(0);
    if lost > 0 || missing > 0 {
        println!("  the log lost {missing} particle frames; the simulator lost {lost} particles");
    }
}

/// `knead task judge`.
pub fn run(command: TaskCommand) -> Result<ExitCode, CliError> {
    let TaskCommand::Judge(args) = command;
    let judged = judge_log(&args.file, args.scene.as_deref()).map_err(CliError::input)?;
    let verdict = judged
        .judge
        .verdict()
        .ok_or_else(|| CliError::input("no frame was judged"))?;
    let v = verdict_json(&verdict, judged.missing_frames);
    if let Some(png) = &args.png {
        crate::judge_plot::draw(png, &args.file.display().to_string(), &judged.judge)
            .map_err(CliError::input)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&v).expect("JSON"));
    } else {
        print(&v);
    }
    Ok(ExitCode::SUCCESS)
}
