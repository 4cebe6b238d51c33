//! `knead-bridge --scene FILE [--robot sim] [--rt-priority N] [--cpus LIST] [--mlockall]`

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use hdrhistogram::Histogram;
use knead_blocks::{BridgeStatus, Plan, RobotCommand, RobotState, status::hold_reason};
use knead_bridge::{BridgeCore, BridgeSettings};
use knead_bus::{BusNode, Flow, WaitLoop, Wake, clock::monotonic_ns};
use knead_rt::RtSettings;

/// The 1 kHz bridge: one tick per robot state, the newest plan interpolated, Cartesian
/// impedance with the planned force as feed-forward, and HOLD on any fault.
#[derive(Parser, Debug)]
#[command(name = "knead-bridge", version)]
struct Args {
    /// Scene file (TOML); its [bridge] section sets gains, limits and safety.
    #[arg(long)]
    scene: PathBuf,
    /// Robot backend: `sim` (knead-sim over shared memory).
    #[arg(long, default_value = "sim")]
    robot: String,
    /// SCHED_FIFO priority of the loop thread (1 ..= 99).
    #[arg(long)]
    rt_priority: Option<i32>,
    /// CPUs to pin the loop thread to, e.g. `1` or `1,3`.
    #[arg(long)]
    cpus: Option<String>,
    /// Lock the process's memory (mlockall).
    #[arg(long)]
    mlockall: bool,
    /// Spin this long after each wake-up for the next state (µs; 0: sleep in the WaitSet).
    #[arg(long, default_value_t = 0)]
    poll_us: u64,
    /// Write the run's counters and timing histograms as JSON to this file at exit.
    #[arg(long)]
    stats_json: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(&Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("knead-bridge: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Timing histograms of the loop (ns), allocated once.
struct Timing {
    compute: Histogram<u64>,
    lateness: Histogram<u64>,
}

impl Timing {
    fn new() -> Result<Self, String> {
        let h = || Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).map_err(|e| e.to_string());
        Ok(Self {
            compute: h()?,
            lateness: h()?,
        })
    }
}

fn quantiles_us(h: &Histogram<u64>) -> serde_json::Value {
    serde_json::json!({
        "p50": h.value_at_quantile(0.5) as f64 * 1e-3,
        "p99": h.value_at_quantile(0.99) as f64 * 1e-3,
        "p999": h.value_at_quantile(0.999) as f64 * 1e-3,
        "max": h.max() as f64 * 1e-3,
        "count": h.len(),
    })
}

fn run(args: &Args) -> Result<(), String> {
    if args.robot != "sim" {
        return Err(format!(
            "--robot `{}`: only `sim` is built (the FCI backend is not yet)",
            args.robot
        ));
    }
    let scene = knead_model::load_scene(&args.scene).map_err(|e| e.to_string())?;
    let rt = RtSettings {
        fifo_priority: args.rt_priority,
        cpus: match &args.cpus {
            Some(c) => RtSettings::parse_cpus(c).map_err(|e| format!("--cpus: {e}"))?,
            None => Vec::new(),
        },
        lock_memory: args.mlockall,
    };
    let report = rt.apply_to_current_thread();
    if !report.is_empty() {
        eprintln!("knead-bridge: real-time settings of the loop thread: {report}");
    }
    let node = BusNode::create("knead-bridge").map_err(|e| e.to_string())?;
    node.cleanup_dead_nodes();
    let e = |e: knead_bus::OpenError| e.to_string();
    let states = node.subscriber::<RobotState>().create().map_err(e)?;
    let plans = node.subscriber::<Plan>().create().map_err(e)?;
    let mut commands = node.publisher::<RobotCommand>().create().map_err(e)?;
    let mut status = node.publisher::<BridgeStatus>().create().map_err(e)?;
    let mut core = BridgeCore::new(BridgeSettings::from_spec(&scene.spec.bridge));
    let mut timing = Timing::new()?;
    let mut planner_alive = true;
    let mut last_check = Instant::now();
    let mut last_state_seq = 0u64;
    let mut skipped = 0u64;
    let mut failure = None;
    let mut last_state: Option<Box<RobotState>> = Some(knead_blocks::boxed_zeroed());
    let mut have_state = false;
    eprintln!("knead-bridge: ready (robot: sim)");

    let mut wait = WaitLoop::new();
    if args.poll_us > 0 {
        wait = wait.poll_after_wake(Duration::from_micros(args.poll_us));
    }
    let id = wait.attach(&states);
    let exit = wait.run(|wake| {
        if wake != Wake::Data(id) {
            return Flow::Continue;
        }
        // ---- the tick: no allocation, locking, I/O or logging from here …
        let state = match states.latest() {
            Ok(Some(s)) => s,
            Ok(None) => return Flow::Continue,
            Err(err) => {
                failure = Some(err.to_string());
                return Flow::Stop;
            }
        };
        let recv = state.recv_ns;
        if last_state_seq != 0 && state.header.seq > last_state_seq + 1 {
            skipped += state.header.seq - last_state_seq - 1;
        }
        last_state_seq = state.header.seq;
        let plan = plans.latest().ok().flatten();
        let out = core.tick(&state, plan.as_deref(), planner_alive);
        let published = commands.publish(|c| {
            core.fill_command(&out, &state, c);
            c.header.set_input(0, &state.header, recv);
            if let Some(p) = &plan {
                c.header.set_input(1, &p.header, p.recv_ns);
            }
        });
        let done = monotonic_ns();
        let compute = done.saturating_sub(recv);
        let lateness = recv as i64 - state.header.stamp_ns as i64;
        let _ = status.publish(|s| {
            core.fill_status(&state, s);
            s.compute_ns = compute;
            s.lateness_ns = lateness;
            s.header.set_input(0, &state.header, recv);
        });
        let _ = timing.compute.record(compute.max(1));
        let _ = timing.lateness.record(lateness.max(1) as u64);
        if let Some(last) = last_state.as_mut() {
            **last = *state;
            have_state = true;
        }
        // … to here. Housekeeping after the command is out:
        if let Err(err) = published {
            failure = Some(err.to_string());
            return Flow::Stop;
        }
        if last_check.elapsed() >= Duration::from_millis(100) {
            last_check = Instant::now();
            node.cleanup_dead_nodes();
            planner_alive = plans.publisher_count() > 0;
        }
        Flow::Continue
    });
    // Told to stop: hold where the robot is, and say so, before leaving.
    if have_state && let Some(state) = last_state.as_ref() {
        let t = state.header.scene_time_ns;
        core.enter_hold(hold_reason::SHUTDOWN, t);
        let out = core.tick(state, None, planner_alive);
        let _ = commands.publish(|c| core.fill_command(&out, state, c));
        let _ = status.publish(|s| core.fill_status(state, s));
    }
    let exit = exit.map_err(|e| e.to_string())?;
    eprintln!(
        "knead-bridge: stopped ({exit:?}); {} ticks, {} states skipped, compute p50 {:.1} µs p99.9 {:.1} µs",
        timing.compute.len(),
        skipped,
        timing.compute.value_at_quantile(0.5) as f64 * 1e-3,
        timing.compute.value_at_quantile(0.999) as f64 * 1e-3
    );
    if let Some(path) = &args.stats_json {
        let json = serde_json::json!({
            "ticks": timing.compute.len(),
            "skipped_states": skipped,
            "compute_us": quantiles_us(&timing.compute),
            "lateness_us": quantiles_us(&timing.lateness),
            "rt": report.to_string(),
        });
        std::fs::write(path, serde_json::to_string_pretty(&json).expect("JSON"))
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
