//! `knead bench bridge`: the bridge's tick compute time (state received → command published)
//! and wake-up lateness at 1 kHz, against a baseline thread that sleeps to absolute 1 kHz
//! deadlines with `clock_nanosleep` in the same run. The bench is the robot: it publishes
//! `robot/state` on absolute deadlines and a plan every 20 ms, so the bridge interpolates.

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hdrhistogram::Histogram;
use knead_blocks::{Plan, RobotState};
use knead_bus::{BusNode, clock::monotonic_ns};
use serde_json::{Value, json};

const PERIOD_NS: u64 = 1_000_000;

fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

fn quantiles_us(h: &Histogram<u64>) -> Value {
    json!({
        "p50": h.value_at_quantile(0.5) as f64 * 1e-3,
        "p99": h.value_at_quantile(0.99) as f64 * 1e-3,
        "p999": h.value_at_quantile(0.999) as f64 * 1e-3,
        "max": h.max() as f64 * 1e-3,
    })
}

/// Timer slack of the calling thread to 1 ns (Linux defaults to 50 µs for SCHED_OTHER, which
/// would dominate every figure here; SCHED_FIFO threads get 0).
fn tight_timer() {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
}

/// The baseline: absolute-deadline sleeps at 1 kHz until `stop`; its lateness histogram.
fn baseline(stop: Arc<AtomicBool>) -> Histogram<u64> {
    tight_timer();
    let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("bounds");
    let mut deadline = monotonic_ns() + PERIOD_NS;
    while !stop.load(Ordering::Relaxed) {
        sleep_until(deadline);
        let late = monotonic_ns().saturating_sub(deadline);
        let _ = h.record(late.max(1));
        deadline += PERIOD_NS;
    }
    h
}

pub fn run(scene: &Path, seconds: f64) -> Result<Value, String> {
    let prefix = format!("kbbridge{}_", std::process::id());
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let stats = dir.path().join("bridge.json");
    let node = BusNode::create_on("knead-bench", &prefix).map_err(|e| e.to_string())?;
    let mut states = node
        .publisher::<RobotState>()
        .create()
        .map_err(|e| e.to_string())?;
    let mut plans = node
        .publisher::<Plan>()
        .create()
        .map_err(|e| e.to_string())?;
    let commands = node
        .subscriber::<knead_blocks::RobotCommand>()
        .create()
        .map_err(|e| e.to_string())?;
    let mut bridge = Command::new(super::sibling_exe("knead-bridge")?)
        .arg("--scene")
        .arg(scene)
        .arg("--stats-json")
        .arg(&stats)
        .env(knead_bus::PREFIX_ENV, &prefix)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start knead-bridge: {e}"))?;
    let started = std::time::Instant::now();
    while commands.publisher_count() == 0 {
        if started.elapsed() > Duration::from_secs(20) {
            let _ = bridge.kill();
            return Err("knead-bridge did not open robot/command".into());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let base = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || baseline(stop))
    };
    let ticks = (seconds * 1000.0).round() as u64;
    tight_timer();
    let mut deadline = monotonic_ns() + PERIOD_NS;
    for k in 0..ticks {
        sleep_until(deadline);
        deadline += PERIOD_NS;
        let t = k as i64 * PERIOD_NS as i64;
        if k % 20 == 0 {
            plans
                .publish(|p| {
                    p.header.scene_time_ns = t;
                    p.first_knot_time_ns = t;
                    p.knot_dt_ns = 50 * PERIOD_NS as i64;
                    p.knot_count = 10;
                    for j in 0..10 {
                        let z = 0.2 + 0.01 * ((t as f64 * 1e-9 + 0.05 * j as f64) * 3.0).sin();
                        p.ee_position[3 * j..3 * j + 3].copy_from_slice(&[0.1, 0.0, z]);
                    }
                })
                .map_err(|e| e.to_string())?;
        }
        states
            .publish(|s| {
                s.header.scene_time_ns = t;
                s.header.origin_stamp_ns = monotonic_ns();
                s.ee_position = [0.1, 0.0, 0.2];
                s.ee_orientation = [1.0, 0.0, 0.0, 0.0];
                s.backend = knead_blocks::robot::backend::SIM;
                s.mode = knead_blocks::robot::robot_mode::MOVE;
            })
            .map_err(|e| e.to_string())?;
    }
    stop.store(true, Ordering::Relaxed);
    let base = base.join().map_err(|_| "the baseline thread panicked")?;
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(bridge.id() as i32, libc::SIGINT) };
    let status = bridge.wait().map_err(|e| e.to_string())?;
    drop(states);
    drop(plans);
    drop(commands);
    drop(node);
    knead_bus::remove_bus_resources(&prefix);
    if !status.success() {
        return Err(format!("knead-bridge failed ({status})"));
    }
    let text = std::fs::read_to_string(&stats).map_err(|e| e.to_string())?;
    let b: Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let strip =
        |v: &Value| json!({ "p50": v["p50"], "p99": v["p99"], "p999": v["p999"], "max": v["max"] });
    let base_q = quantiles_us(&base);
    let ratio = b["lateness_us"]["p99"].as_f64().unwrap_or(f64::NAN)
        / base_q["p99"].as_f64().unwrap_or(f64::NAN);
    Ok(json!({
        "backends": { "sim": { "compute_us": strip(&b["compute_us"]), "lateness_us": strip(&b["lateness_us"]) } },
        "baseline_lateness_us": base_q,
        "lateness_p99_over_baseline": ratio,
        "ticks": b["ticks"],
        "published_states": ticks,
        "skipped_states": b["skipped_states"],
    }))
    .map(|mut out| {
        match fci_scenario(seconds, knead_rt::RtSettings::default()) {
            Ok(Some(fci)) => {
                out["backends"]["fci"] = json!({
                    "compute_us": fci["compute_us"],
                    "lateness_us": fci["lateness_us"],
                });
                out["fci"] = fci;
                // The same run with the bridge's loop as franka.toml deploys it: SCHED_FIFO 90
                // and mlockall (not its isolated CPU: this machine's CPUs are shared), so the
                // peer that the torques' UDP send wakes cannot preempt the send.
                let fifo = knead_rt::RtSettings {
                    fifo_priority: Some(90),
                    cpus: Vec::new(),
                    lock_memory: true,
                };
                out["fci_fifo"] = match fci_scenario(seconds, fifo) {
                    Ok(v) => v.unwrap_or(Value::Null),
                    Err(e) => json!({ "error": e }),
                };
            }
            Ok(None) => {
                out["fci"] = Value::Null;
                out["fci_note"] = json!(
                    "franka-sim is not in the xtask venv (target/venv): run `cargo xtask test` once"
                );
            }
            Err(e) => {
                out["fci"] = Value::Null;
                out["fci_note"] = json!(format!("the FCI run failed: {e}"));
            }
        }
        out
    })
}

/// The FCI scenario of `tests/fci_sim.rs` (franka-sim in `unshare -n`), when franka-sim is
/// installed in the xtask venv.
fn fci_scenario(seconds: f64, bridge_rt: knead_rt::RtSettings) -> Result<Option<Value>, String> {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| workspace.join("target"));
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let mut setup = knead_bridge::scenario::default_setup(
        &workspace,
        &target,
        super::sibling_exe("knead-bridge")?,
        format!(
            "kbfci{}{}_",
            std::process::id(),
            if bridge_rt.fifo_priority.is_some() {
                "f"
            } else {
                ""
            }
        ),
        dir.path().to_path_buf(),
        seconds,
    );
    setup.bridge_rt = bridge_rt;
    if !setup.server.exists() || !setup.fr3_mjcf.exists() {
        return Ok(None);
    }
    let r = knead_bridge::scenario::run_line_scenario(&setup);
    knead_bus::remove_bus_resources(&setup.prefix);
    let r = r?;
    Ok(Some(json!({
        "tracking_error_mm": { "hold": r.hold_error_mm, "line": r.line_error_mm },
        "lost_per_10k": r.lost_per_10k,
        "max_torque_step_nm": r.max_torque_step_nm,
        "state_rate_hz": r.state_rate_hz,
        "ticks": r.ticks,
        "reflex": r.reflex,
        "compute_us": quantiles(r.compute_us),
        "law_us": quantiles(r.law_us),
        "send_us": quantiles(r.send_us),
        "lateness_us": quantiles(r.lateness_us),
        "rt": r.rt,
    })))
}

/// p50, p99, p99.9 and max as JSON.
fn quantiles(q: [f64; 4]) -> Value {
    json!({ "p50": q[0], "p99": q[1], "p999": q[2], "max": q[3] })
}

/// A table for people.
pub fn print(r: &Value) {
    let row = |name: &str, v: &Value| {
        println!(
            "{:<28} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            name,
            v["p50"].as_f64().unwrap_or(f64::NAN),
            v["p99"].as_f64().unwrap_or(f64::NAN),
            v["p999"].as_f64().unwrap_or(f64::NAN),
            v["max"].as_f64().unwrap_or(f64::NAN)
        )
    };
    println!(
        "{:<28} {:>9} {:>9} {:>9} {:>9}",
        "µs", "p50", "p99", "p99.9", "max"
    );
    row("sim: compute", &r["backends"]["sim"]["compute_us"]);
    row(
        "sim: wake-up lateness",
        &r["backends"]["sim"]["lateness_us"],
    );
    row("baseline clock_nanosleep", &r["baseline_lateness_us"]);
    if r["fci"].is_object() {
        row("fci: compute", &r["fci"]["compute_us"]);
        row("fci:   state → torques", &r["fci"]["law_us"]);
        row("fci:   torques sent", &r["fci"]["send_us"]);
        if r["fci_fifo"]["compute_us"].is_object() {
            row("fci, FIFO 90: compute", &r["fci_fifo"]["compute_us"]);
            row("fci, FIFO 90:   → torques", &r["fci_fifo"]["law_us"]);
            row("fci, FIFO 90:   sent", &r["fci_fifo"]["send_us"]);
            println!(
                "fci, FIFO 90: {}",
                r["fci_fifo"]["rt"].as_str().unwrap_or("")
            );
        }
        row("fci: state lateness vs 1 ms", &r["fci"]["lateness_us"]);
        println!(
            "fci (franka-sim): tracking error hold {:.3} mm, line {:.3} mm; lost {:.1} per 10⁴; max torque step {:.3} N·m; {:.0} state packets/s",
            r["fci"]["tracking_error_mm"]["hold"]
                .as_f64()
                .unwrap_or(f64::NAN),
            r["fci"]["tracking_error_mm"]["line"]
                .as_f64()
                .unwrap_or(f64::NAN),
            r["fci"]["lost_per_10k"].as_f64().unwrap_or(f64::NAN),
            r["fci"]["max_torque_step_nm"].as_f64().unwrap_or(f64::NAN),
            r["fci"]["state_rate_hz"].as_f64().unwrap_or(f64::NAN)
        );
    } else if let Some(note) = r["fci_note"].as_str() {
        println!("fci: {note}");
    }
    println!(
        "ticks {} of {} states ({} skipped); lateness p99 / baseline p99 = {:.2}",
        r["ticks"],
        r["published_states"],
        r["skipped_states"],
        r["lateness_p99_over_baseline"].as_f64().unwrap_or(f64::NAN)
    );
}
