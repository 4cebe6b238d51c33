//! The FCI acceptance scenario, shared by the test (`tests/fci_sim.rs`) and `knead bench
//! bridge`: franka-sim (MuJoCo FR3, comm and motion limits enforced) in a network namespace of
//! its own with `knead-bridge --robot fci://127.0.0.1` beside it; the caller plays the planner —
//! hold the arm's pose for 2 s, then 5 cm along x at 2.5 cm/s — and measures.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use knead_blocks::{
    BridgeStatus, Plan, RobotCommand, RobotState, robot::robot_mode, status::bridge_mode,
};
use knead_bus::{BusNode, PREFIX_ENV};

const MS: i64 = 1_000_000;

/// Where the pieces are.
#[derive(Debug, Clone)]
pub struct ScenarioSetup {
    /// `knead-bridge`.
    pub bridge: PathBuf,
    /// franka-sim's `run-franka-sim-server`.
    pub server: PathBuf,
    /// The FR3 MJCF franka-sim loads (`FR3_MJCF`).
    pub fr3_mjcf: PathBuf,
    /// The scene (tests/data/fci_scene.toml).
    pub scene: PathBuf,
    /// A private bus prefix.
    pub prefix: String,
    /// A scratch folder (logs, statistics).
    pub dir: PathBuf,
    /// Robot time to run (s, at least 4.5: the hold and the line, then holding the end).
    pub seconds: f64,
    /// The bridge's real-time settings (SCHED_FIFO, CPUs, mlockall; default none), handed
    /// over as `knead launch` does, in the environment of the bridge alone.
    pub bridge_rt: knead_rt::RtSettings,
}

/// What the scenario measured.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioReport {
    /// Largest |p − path| while holding (0.2 … 2 s), mm.
    pub hold_error_mm: f64,
    /// Largest |p − path| along the line and after (from 2 s), mm.
    pub line_error_mm: f64,
    /// Largest change of any joint torque between consecutive commands as published on
    /// `robot/command` (N·m): the peer's view, not the bridge's own statistic.
    pub max_torque_step_nm: f64,
    /// Consecutive command pairs the torque step was measured over.
    pub command_pairs: usize,
    /// Robot states lost per 10⁴ (the robot's period skipped a millisecond).
    pub lost_per_10k: f64,
    /// Ticks the bridge ran.
    pub ticks: u64,
    /// Robot state packets per wall second.
    pub state_rate_hz: f64,
    /// A reflex fired or an error flag was raised.
    pub reflex: bool,
    /// The bridge held at some point.
    pub held: bool,
    /// The bridge's tick compute time (state → torques written), µs (p50, p99, p99.9, max).
    pub compute_us: [f64; 4],
    /// Its first part, state → torques computed, µs (same quantiles).
    pub law_us: [f64; 4],
    /// Its second part, the write of the torques, µs (same quantiles).
    pub send_us: [f64; 4],
    /// Arrival lateness of the robot states against the 1 ms period, µs (same quantiles).
    pub lateness_us: [f64; 4],
    /// What the bridge's real-time settings did, as it reported them.
    pub rt: String,
}

/// Hold `p0` until 2 s, then +x at 2.5 cm/s for 2 s, then hold.
pub fn line_path(p0: [f64; 3], t: f64) -> ([f64; 3], [f64; 3]) {
    let v = 0.025;
    let s = (t - 2.0).clamp(0.0, 2.0);
    let moving = (2.0..4.0).contains(&t);
    (
        [p0[0] + v * s, p0[1], p0[2]],
        [if moving { v } else { 0.0 }, 0.0, 0.0],
    )
}

/// The process group of the namespace (unshare → bash → bridge, and franka-sim).
struct Group(Child);

impl Drop for Group {
    fn drop(&mut self) {
        // SAFETY: a signal to our own child's process group.
        unsafe { libc::kill(-(self.0.id() as i32), libc::SIGKILL) };
        let _ = self.0.wait();
    }
}

/// Runs the scenario for 4.5 s of robot time.
pub fn run_line_scenario(s: &ScenarioSetup) -> Result<ScenarioReport, String> {
    let e = |e: knead_bus::OpenError| e.to_string();
    let node = BusNode::create_on("knead-fci-scenario", &s.prefix).map_err(|e| e.to_string())?;
    let states = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .map_err(e)?;
    let commands = node
        .subscriber::<RobotCommand>()
        .every_sample()
        .create()
        .map_err(e)?;
    let statuses = node
        .subscriber::<BridgeStatus>()
        .every_sample()
        .create()
        .map_err(e)?;
    let mut plans = node.publisher::<Plan>().create().map_err(e)?;
    let stats = s.dir.join("bridge.json");
    let script = format!(
        "ip link set lo up || exit 1; \
         {server} --physics mujoco --no-gripper --enforce-comm-constraints --enforce-motion-limits \
           > {log} 2>&1 & \
         for i in $(seq 1 300); do ss -ltn 2>/dev/null | grep -q ':1337 ' && break; sleep 0.1; done; \
         exec env -u {p} -u {c} -u {l} {rt} {bridge} --scene {scene} --robot fci://127.0.0.1 --fci-realtime ignore --stats-json {stats}",
        p = knead_rt::env::PRIORITY,
        c = knead_rt::env::CPUS,
        l = knead_rt::env::MLOCKALL,
        rt = s
            .bridge_rt
            .to_env()
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(" "),
        server = s.server.display(),
        log = s.dir.join("franka-sim.log").display(),
        bridge = s.bridge.display(),
        scene = s.scene.display(),
        stats = stats.display(),
    );
    let child = Command::new("unshare")
        .args(["-n", "bash", "-c", &script])
        .env("FR3_MJCF", &s.fr3_mjcf)
        .env(PREFIX_ENV, &s.prefix)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .map_err(|e| format!("cannot run unshare -n (needs root or user namespaces): {e}"))?;
    let group = Group(child);
    let mut p0 = None;
    let mut next_plan = 0i64;
    let mut log: Vec<(i64, [f64; 3], u64, u64)> = Vec::new();
    let mut taus: Vec<(u64, [f64; 7])> = Vec::new();
    let mut held = false;
    let mut first_state = None;
    let end = (s.seconds.max(4.5) * 1e3) as i64 * MS;
    let deadline = Instant::now() + Duration::from_secs(120);
    while log.last().is_none_or(|l| l.0 < end) {
        if Instant::now() > deadline {
            return Err(format!(
                "the bridge did not run 4.5 s against franka-sim ({} states; see {})",
                log.len(),
                s.dir.join("franka-sim.log").display()
            ));
        }
        while let Some(st) = states.receive().map_err(|e| e.to_string())? {
            let t = st.header.scene_time_ns;
            first_state.get_or_insert_with(Instant::now);
            let start = *p0.get_or_insert(st.ee_position);
            log.push((t, st.ee_position, st.mode, st.error_flags));
            if t >= next_plan {
                plans
                    .publish(|p| {
                        p.header.scene_time_ns = t;
                        p.first_knot_time_ns = t;
                        p.knot_dt_ns = 50 * MS;
                        p.knot_count = 12;
                        for k in 0..12 {
                            let (pos, vel) =
                                line_path(start, (t + k as i64 * 50 * MS) as f64 * 1e-9);
                            p.ee_position[3 * k..3 * k + 3].copy_from_slice(&pos);
                            p.ee_velocity[3 * k..3 * k + 3].copy_from_slice(&vel);
                        }
                    })
                    .map_err(|e| e.to_string())?;
                next_plan = t + 20 * MS;
            }
        }
        while let Some(st) = statuses.receive().map_err(|e| e.to_string())? {
            held |= st.mode == bridge_mode::HOLD;
        }
        while let Some(c) = commands.receive().map_err(|e| e.to_string())? {
            taus.push((c.header.seq, c.tau_joint));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let wall = first_state.map_or(1.0, |t| t.elapsed().as_secs_f64());
    // SIGINT to the bridge (the namespace's bash exec'd it): it ends the motion cleanly and
    // writes its statistics.
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(group.0.id() as i32, libc::SIGINT) };
    let until = Instant::now() + Duration::from_secs(10);
    while !stats.exists() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    let text = std::fs::read_to_string(&stats).map_err(|e| format!("{}: {e}", stats.display()))?;
    let report: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let p0 = p0.unwrap_or([0.0; 3]);
    let err = |from: f64, to: f64| {
        log.iter()
            .filter(|(t, ..)| (from..to).contains(&(*t as f64 * 1e-9)))
            .map(|(t, p, ..)| {
                let (want, _) = line_path(p0, *t as f64 * 1e-9);
                (0..3).map(|i| (p[i] - want[i]).powi(2)).sum::<f64>().sqrt()
            })
            .fold(0.0, f64::max)
    };
    // Only consecutive commands: a step across a gap in the sequence is not one tick's.
    let step = taus
        .windows(2)
        .filter(|w| w[1].0 == w[0].0 + 1)
        .map(|w| (w[0].1, w[1].1))
        .map(|w| (0..7).map(|i| (w.1[i] - w.0[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    let quantiles = |key: &str| {
        ["p50", "p99", "p999", "max"].map(|k| report[key][k].as_f64().unwrap_or(f64::NAN))
    };
    Ok(ScenarioReport {
        hold_error_mm: err(0.2, 2.0) * 1e3,
        line_error_mm: err(2.0, f64::INFINITY) * 1e3,
        max_torque_step_nm: step,
        command_pairs: taus.windows(2).filter(|w| w[1].0 == w[0].0 + 1).count(),
        lost_per_10k: report["lost_per_10k"].as_f64().unwrap_or(f64::NAN),
        ticks: report["ticks"].as_u64().unwrap_or(0),
        state_rate_hz: log.len() as f64 / wall,
        reflex: log.iter().any(|l| l.2 == robot_mode::REFLEX || l.3 != 0),
        held,
        compute_us: quantiles("compute_us"),
        law_us: quantiles("law_us"),
        send_us: quantiles("send_us"),
        lateness_us: quantiles("lateness_us"),
        rt: report["rt"].as_str().unwrap_or_default().to_string(),
    })
}

/// The default paths inside a workspace (`target_dir` holding the xtask venv and MJCF).
pub fn default_setup(
    workspace: &Path,
    target_dir: &Path,
    bridge: PathBuf,
    prefix: String,
    dir: PathBuf,
    seconds: f64,
) -> ScenarioSetup {
    ScenarioSetup {
        seconds,
        bridge,
        server: target_dir.join("venv/bin/run-franka-sim-server"),
        fr3_mjcf: target_dir.join("franka-sim/fr3.xml"),
        scene: workspace.join("tests/data/fci_scene.toml"),
        prefix,
        dir,
        bridge_rt: knead_rt::RtSettings::default(),
    }
}
