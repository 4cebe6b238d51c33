//! `knead-sim`'s bus loop: each millisecond of scene time it applies the newest valid command,
//! advances the world, publishes `robot/state`; each camera period `camera/points` and
//! `sim/truth`. Free-running by default (as fast as it can, its real-time factor reported);
//! `--realtime` paces it to the wall clock (`--pace` scene seconds per wall second); `--lockstep`
//! waits for each tick's command and each frame's estimate and plan, with a wall-clock timeout
//! after which scene time goes on and the silence counts (so the reflexes still fire).
//!
//! Paced, a robot period whose state (and camera frame) is published after the wall time it
//! stands for (start + scene time / pace) is an **overrun**: counted, its lateness kept, both
//! reported in `sim/truth` and the run's statistics; a period whose own work took longer than
//! its slot (period / pace) is counted as **slow** (one slow period can make several late). The loop never skips scene time to catch up — it runs
//! the late periods back to back, so the dough's physics stays the same at any speed and the
//! lag shows instead of hiding.

use std::time::{Duration, Instant};

use knead_blocks::{
    DeformableState, Plan, PointCloud, RobotCommand, RobotState, SIM_PARTICLES_SERVICE, SimTruth,
};
use knead_bus::{BusNode, Publisher, Subscriber, clock::monotonic_ns};

use crate::world::{PERIOD_S, Pacing, SimWorld};

/// How the loop runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopOptions {
    /// Stop after this much scene time (s); `None`: until SIGINT/SIGTERM.
    pub seconds: Option<f64>,
    /// Wait for each stage's output (see the module docs).
    pub lockstep: bool,
    /// Wall-clock budget of one lockstep wait.
    pub lockstep_timeout: Duration,
    /// Pace scene time to the wall clock at this many scene seconds per wall second (1: real
    /// time); `None`: unpaced.
    pub pace: Option<f64>,
    /// The planner's period (ns of scene time): under lockstep a frame waits for a plan only
    /// when the planner is due to plan from it (it plans one estimate per period, the first
    /// at or after half a frame before its due time — the planner's own rule).
    pub planner_period_ns: i64,
    /// Half a camera period (ns).
    pub half_frame_ns: i64,
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoopStats {
    /// Ticks (ms of scene time).
    pub ticks: u64,
    /// Camera frames.
    pub frames: u64,
    /// Commands applied.
    pub commands: u64,
    /// Commands rejected by validation (NaN, out of range).
    pub rejected_commands: u64,
    /// Communication reflexes.
    pub reflexes: u64,
    /// Lockstep waits that ran out (per stage).
    pub lockstep_timeouts_command: u64,
    /// See `lockstep_timeouts_command`.
    pub lockstep_timeouts_estimate: u64,
    /// See `lockstep_timeouts_command`.
    pub lockstep_timeouts_plan: u64,
    /// Scene time / wall time.
    pub realtime_factor: f64,
    /// Paced: robot periods published after their wall time (see the module docs).
    pub overruns: u64,
    /// Paced: camera frames among them.
    pub overrun_frames: u64,
    /// Paced: periods whose own work took longer than the period / pace (a late period is
    /// one that ends after its wall time; it may be late only because an earlier one was slow).
    pub slow_periods: u64,
    /// Paced: the largest lateness (s).
    pub max_lag_s: f64,
    /// MPM particle·substeps per wall second.
    pub particle_steps_per_s: f64,
    /// Particles retired for leaving the domain.
    pub lost_particles: u64,
    /// Wall time (s).
    pub wall_s: f64,
}

impl LoopStats {
    /// As JSON.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "ticks": self.ticks,
            "frames": self.frames,
            "commands": self.commands,
            "rejected_commands": self.rejected_commands,
            "reflexes": self.reflexes,
            "lockstep_timeouts": {
                "command": self.lockstep_timeouts_command,
                "estimate": self.lockstep_timeouts_estimate,
                "plan": self.lockstep_timeouts_plan,
            },
            "realtime_factor": self.realtime_factor,
            "overruns": self.overruns,
            "overrun_frames": self.overrun_frames,
            "slow_periods": self.slow_periods,
            "max_lag_ms": self.max_lag_s * 1e3,
            "particle_steps_per_s": self.particle_steps_per_s,
            "lost_particles": self.lost_particles,
            "wall_s": self.wall_s,
        })
    }
}

/// The sim's ports.
pub struct Ports {
    state: Publisher<RobotState>,
    /// `None` when an external camera service (knead-camera) feeds `camera/points`.
    cloud: Option<Publisher<PointCloud>>,
    /// Every particle, every camera frame, in every camera mode: the truth tasks are judged on.
    particles: Publisher<PointCloud>,
    truth: Publisher<SimTruth>,
    command: Subscriber<RobotCommand>,
    estimate: Subscriber<DeformableState>,
    plan: Subscriber<Plan>,
}

impl Ports {
    /// Opens every service the sim uses; with `camera` false it leaves `camera/points` to an
    /// external camera service and publishes only the truth each frame.
    pub fn open(node: &BusNode, camera: bool) -> Result<Self, String> {
        let e = |e: knead_bus::OpenError| e.to_string();
        Ok(Self {
            state: node.publisher::<RobotState>().create().map_err(e)?,
            cloud: if camera {
                Some(node.publisher::<PointCloud>().create().map_err(e)?)
            } else {
                None
            },
            particles: node
                .publisher::<PointCloud>()
                .on_service(SIM_PARTICLES_SERVICE)
                .create()
                .map_err(e)?,
            truth: node.publisher::<SimTruth>().create().map_err(e)?,
            command: node.subscriber::<RobotCommand>().create().map_err(e)?,
            estimate: node.subscriber::<DeformableState>().create().map_err(e)?,
            plan: node.subscriber::<Plan>().create().map_err(e)?,
        })
    }
}

/// How often a lockstep wait looks for dead nodes.
const DEAD_NODE_CHECK: Duration = Duration::from_millis(100);

/// One look of a lockstep wait.
enum Look {
    /// The awaited sample arrived.
    Done,
    /// Not yet.
    Pending,
    /// Its producer is gone.
    Gone,
}

/// Waits (wall clock, bounded) until `look` says done; false on timeout, on termination, or
/// when the producer is gone. `look(true)` is asked after each dead-node cleanup, and should
/// then also check that the producer still exists.
fn wait_for(node: &BusNode, timeout: Duration, mut look: impl FnMut(bool) -> Look) -> bool {
    let start = Instant::now();
    let mut checked = start;
    loop {
        let now = Instant::now();
        let check = now >= checked + DEAD_NODE_CHECK;
        if check {
            checked = now;
            node.cleanup_dead_nodes();
        }
        match look(check) {
            Look::Done => return true,
            Look::Gone => return false,
            Look::Pending => {}
        }
        if node.termination_requested() || now >= start + timeout {
            return false;
        }
        std::thread::sleep(Duration::from_micros(50));
    }
}

/// Runs the loop until the scene time is up or termination is requested.
pub fn run_loop(
    node: &BusNode,
    ports: &mut Ports,
    world: &mut SimWorld,
    options: &LoopOptions,
) -> Result<LoopStats, String> {
    let start = Instant::now();
    let steps0 = world.solver().total_particle_steps();
    let mut stats = LoopStats::default();
    let end_tick = options.seconds.map(|s| (s / PERIOD_S).round() as u64);
    // The first state, at scene time 0.
    let mut state_seq = publish_state(ports, world)?;
    let mut next_plan_ns: Option<i64> = None;
    let mut notifier = knead_rt::SystemdNotifier::from_env();
    let mut pacing = Pacing {
        pace: options.pace.unwrap_or(0.0),
        ..Pacing::default()
    };
    world.set_pacing(pacing);
    // The wall time that scene time `tick` stands for.
    let due = |tick: u64, pace: f64| start + Duration::from_secs_f64(tick as f64 * PERIOD_S / pace);
    loop {
        notifier.keep_alive();
        if node.termination_requested() || end_tick.is_some_and(|t| world.tick() >= t) {
            break;
        }
        let work_start = Instant::now();
        if options.lockstep && ports.command.publisher_count() > 0 {
            let mut matched = false;
            let ok = wait_for(node, options.lockstep_timeout, |check| {
                take_commands(ports, world, Some(state_seq), &mut matched);
                if matched {
                    Look::Done
                } else if check && ports.command.publisher_count() == 0 {
                    Look::Gone
                } else {
                    Look::Pending
                }
            });
            if !ok {
                stats.lockstep_timeouts_command += 1;
                if node.termination_requested() {
                    break;
                }
            }
        } else {
            take_commands(ports, world, None, &mut false);
        }
        world.step();
        if world.watchdog().tripped && world.watchdog().trips > stats.reflexes {
            stats.reflexes = world.watchdog().trips;
            eprintln!(
                "knead-sim: communication reflex at scene time {:.3} s: no command for {} ms; EE target frozen",
                world.scene_time_ns() as f64 * 1e-9,
                world.watchdog().timeout_ticks
            );
        }
        state_seq = publish_state(ports, world)?;
        let frame = world.camera_due();
        let mut cloud_seq = None;
        if frame {
            let elapsed = start.elapsed().as_secs_f64();
            world.set_realtime_factor(world.tick() as f64 * PERIOD_S / elapsed.max(1e-9));
            cloud_seq = Some(publish_frame(ports, world)?);
            stats.frames += 1;
        }
        // Paced: the period's state (and frame) is out; was it late, and did its own work
        // (commands, MPM, camera, publishing) overrun its slot?
        if let Some(pace) = options.pace {
            let now = Instant::now();
            let lag = now.saturating_duration_since(due(world.tick(), pace));
            if !lag.is_zero() {
                pacing.overruns += 1;
                pacing.max_lag_ns = pacing.max_lag_ns.max(lag.as_nanos() as i64);
                stats.overrun_frames += u64::from(frame);
            }
            if now.saturating_duration_since(work_start).as_secs_f64() > PERIOD_S / pace {
                pacing.slow_periods += 1;
            }
            world.set_pacing(pacing);
        }
        if let Some(cloud_seq) = cloud_seq
            && options.lockstep
        {
            lockstep_frame(
                node,
                ports,
                options,
                cloud_seq,
                world.scene_time_ns(),
                &mut next_plan_ns,
                &mut stats,
            );
        }
        stats.ticks = world.tick();
        if let Some(pace) = options.pace
            && let Some(wait) = due(world.tick(), pace).checked_duration_since(Instant::now())
        {
            std::thread::sleep(wait);
        }
    }
    let wall = start.elapsed().as_secs_f64();
    stats.wall_s = wall;
    stats.commands = world.commands();
    stats.rejected_commands = ports.command.rejected();
    stats.realtime_factor = world.tick() as f64 * PERIOD_S / wall.max(1e-9);
    stats.overruns = pacing.overruns;
    stats.slow_periods = pacing.slow_periods;
    stats.max_lag_s = pacing.max_lag_ns as f64 * 1e-9;
    stats.particle_steps_per_s =
        (world.solver().total_particle_steps() - steps0) as f64 / wall.max(1e-9);
    stats.lost_particles = world.solver().lost_particles() as u64;
    Ok(stats)
}

/// Applies every valid buffered command (newest last); `matched` becomes true when one answers
/// the state `want`.
fn take_commands(ports: &mut Ports, world: &mut SimWorld, want: Option<u64>, matched: &mut bool) {
    let (newest, rejection) = match ports.command.latest_valid() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("knead-sim: {e}");
            return;
        }
    };
    // Every rejection is counted (stats); only the first and every 1000th is printed, so a
    // flood of bad commands does not turn into a flood of I/O in the tick loop.
    if let Some(r) = rejection {
        let n = ports.command.rejected();
        if n == 1 || n.is_multiple_of(1000) {
            eprintln!("knead-sim: rejected robot/command ({n} so far): {r}");
        }
    }
    if let Some(c) = newest {
        if want.is_some_and(|seq| c.header.inputs[0].seq >= seq) {
            *matched = true;
        }
        world.apply_command(&c);
    }
}

fn publish_state(ports: &mut Ports, world: &SimWorld) -> Result<u64, String> {
    let now = monotonic_ns();
    ports
        .state
        .publish(|s| world.fill_state(s, now))
        .map(|p| p.seq)
        .map_err(|e| e.to_string())
}

fn publish_frame(ports: &mut Ports, world: &mut SimWorld) -> Result<u64, String> {
    let now = monotonic_ns();
    let seq = match ports.cloud.as_mut() {
        Some(cloud) => cloud
            .publish(|c| world.fill_cloud(c, now))
            .map(|p| p.seq)
            .map_err(|e| e.to_string())?,
        None => 0,
    };
    ports
        .particles
        .publish(|c| world.fill_particles(c, now))
        .map_err(|e| e.to_string())?;
    ports
        .truth
        .publish(|t| {
            world.fill_truth(t);
            t.header.origin_stamp_ns = now;
        })
        .map_err(|e| e.to_string())?;
    Ok(seq)
}

/// Under lockstep: waits for the estimate of cloud `cloud_seq` and, when the planner is due
/// (`next_plan_ns`, advanced here), a plan computed from it, each only while its producer
/// exists.
#[allow(clippy::too_many_arguments)]
fn lockstep_frame(
    node: &BusNode,
    ports: &mut Ports,
    options: &LoopOptions,
    cloud_seq: u64,
    frame_ns: i64,
    next_plan_ns: &mut Option<i64>,
    stats: &mut LoopStats,
) {
    if ports.estimate.publisher_count() == 0 {
        return;
    }
    let mut estimate_seq = None;
    let ok = wait_for(node, options.lockstep_timeout, |check| {
        while let Ok(Some(e)) = ports.estimate.receive() {
            if e.header.inputs[0].seq >= cloud_seq {
                estimate_seq = Some(e.header.seq);
            }
        }
        if estimate_seq.is_some() {
            Look::Done
        } else if check && ports.estimate.publisher_count() == 0 {
            Look::Gone
        } else {
            Look::Pending
        }
    });
    if !ok {
        stats.lockstep_timeouts_estimate += 1;
        return;
    }
    let Some(estimate_seq) = estimate_seq else {
        return;
    };
    if ports.plan.publisher_count() == 0 {
        return;
    }
    if next_plan_ns.is_some_and(|n| frame_ns < n - options.half_frame_ns) {
        return;
    }
    *next_plan_ns = Some(frame_ns + options.planner_period_ns);
    let mut planned = false;
    let ok = wait_for(node, options.lockstep_timeout, |check| {
        while let Ok(Some(p)) = ports.plan.receive() {
            if p.header.inputs[0].seq >= estimate_seq {
                planned = true;
            }
        }
        if planned {
            Look::Done
        } else if check && ports.plan.publisher_count() == 0 {
            Look::Gone
        } else {
            Look::Pending
        }
    });
    if !ok {
        stats.lockstep_timeouts_plan += 1;
    }
}
