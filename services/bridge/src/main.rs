//! `knead-bridge --scene FILE [--robot sim] [--rt-priority N] [--cpus LIST] [--mlockall]`

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use hdrhistogram::Histogram;
use knead_blocks::{BridgeStatus, Plan, RobotCommand, RobotState, status::hold_reason};
use knead_bridge::fci::{FciOptions, Ports};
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
    /// Robot backend: `sim` (knead-sim over shared memory) or `fci://HOST` (a Franka).
    #[arg(long, default_value = "sim")]
    robot: String,
    /// FCI: `enforce` (a PREEMPT_RT box) or `ignore` (any kernel, e.g. against franka-sim).
    #[arg(long, default_value = "enforce")]
    fci_realtime: String,
    /// FCI: recover from robot errors (reflexes) automatically and go on.
    #[arg(long)]
    auto_recover: bool,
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
        let h =
            || Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).map_err(|e| e.to_string());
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
    let fci_host = match args.robot.as_str() {
        "sim" => None,
        r => match r.strip_prefix("fci://") {
            Some(host) if !host.is_empty() => Some(host.to_string()),
            _ => {
                return Err(format!(
                    "--robot `{r}`: expected `sim` or `fci://HOST` (e.g. fci://172.16.0.2)"
                ));
            }
        },
    };
    let realtime = match args.fci_realtime.as_str() {
        "enforce" => franka::RealtimeConfig::Enforce,
        "ignore" => franka::RealtimeConfig::Ignore,
        other => {
            return Err(format!(
                "--fci-realtime `{other}`: expected `enforce` or `ignore`"
            ));
        }
    };
    let scene = knead_model::load_scene(&args.scene).map_err(|e| e.to_string())?;
    let rt = RtSettings {
        fifo_priority: args.rt_priority,
        cpus: match &args.cpus {
            Some(c) => RtSettings::parse_cpus(c).map_err(|e| format!("--cpus: {e}"))?,
            None => Vec::new(),
        },
        lock_memory: args.mlockall,
    };
    // The loop runs on this thread: named so `knead launch` can find and check it.
    let report = if rt == RtSettings::default() {
        knead_rt::apply_from_env("knead-bridge", "bridge-loop")
    } else {
        knead_rt::name_current_thread("bridge-loop");
        let r = rt.apply_to_current_thread();
        eprintln!("knead-bridge: real-time settings of the loop thread: {r}");
        r
    };
    let mut notifier = knead_rt::SystemdNotifier::from_env();
    let node = BusNode::create("knead-bridge").map_err(|e| e.to_string())?;
    node.cleanup_dead_nodes();
    let e = |e: knead_bus::OpenError| e.to_string();
    let mut ports = Ports {
        plans: node.subscriber::<Plan>().create().map_err(e)?,
        commands: node.publisher::<RobotCommand>().create().map_err(e)?,
        status: node.publisher::<BridgeStatus>().create().map_err(e)?,
    };
    let mut core = BridgeCore::new(BridgeSettings {
        ee_mass: scene.spec.end_effector.mass,
        ..BridgeSettings::from_spec(&scene.spec.bridge)
    });
    if let Some(host) = fci_host {
        let mut states = node.publisher::<RobotState>().create().map_err(e)?;
        let options = FciOptions {
            host,
            realtime,
            auto_recover: args.auto_recover,
        };
        let stats = knead_bridge::fci::run(
            &node,
            &mut core,
            &mut ports,
            &mut states,
            &scene.spec.robot,
            &options,
        )?;
        eprintln!(
            "knead-bridge: FCI {} stopped: {} ticks, {} states lost, max torque step {:.3} N·m, {} torque saturations, {} recoveries",
            stats.version,
            stats.ticks,
            stats.lost,
            stats.max_torque_step,
            stats.torque_saturations,
            stats.recoveries
        );
        if let Some(path) = &args.stats_json {
            let json = serde_json::json!({
                "backend": "fci",
                "fci_version": stats.version,
                "ticks": stats.ticks,
                "lost": stats.lost,
                "lost_per_10k": stats.lost as f64 * 1e4 / stats.ticks.max(1) as f64,
                "max_torque_step_nm": stats.max_torque_step,
                "torque_saturations": stats.torque_saturations,
                "recoveries": stats.recoveries,
                "compute_us": stats.compute.as_ref().map(quantiles_us),
                "law_us": stats.law.as_ref().map(quantiles_us),
                "send_us": stats.send.as_ref().map(quantiles_us),
                "lateness_us": stats.lateness.as_ref().map(quantiles_us),
                "kinematics_gap_mm": stats.kinematics_gap_mm,
                "rt": report.to_string(),
            });
            std::fs::write(path, serde_json::to_string_pretty(&json).expect("JSON"))
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
        return Ok(());
    }
    let states = node.subscriber::<RobotState>().create().map_err(e)?;
    let Ports {
        plans,
        mut commands,
        mut status,
    } = ports;
    let mut timing = Timing::new()?;
    let mut planner_alive = true;
    let mut last_check = Instant::now();
    let mut last_state_seq = 0u64;
    let mut skipped = 0u64;
    let mut failure = None;
    let mut last_state: Option<Box<RobotState>> = Some(knead_blocks::boxed_zeroed());
    let mut have_state = false;
    eprintln!("knead-bridge: ready (robot: sim)");
    notifier.ready();

    // The interval keeps systemd's watchdog fed while no robot states come.
    let mut wait = WaitLoop::new().interval(Duration::from_millis(500));
    if args.poll_us > 0 {
        wait = wait.poll_after_wake(Duration::from_micros(args.poll_us));
    }
    let id = wait.attach(&states);
    let exit = wait.run(|wake| {
        if wake != Wake::Data(id) {
            notifier.keep_alive();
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
            notifier.keep_alive();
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
