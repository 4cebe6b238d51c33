//! Process faults on the simulated set under `knead launch` (sim in lockstep with wall-clock
//! timeouts, so a dead or stalled stage lets scene time go on and the reflexes fire):
//! `kill -9` of the bridge — the sim's 20 ms communication reflex freezes the EE, and the set
//! still stops cleanly with a complete MCAP (a *required* bridge's exit tears the set down at
//! once, before any reflex could show: that policy is tested in tests/launch.rs); `SIGSTOP`
//! of the estimator for 500 ms — no estimates, no plans, the bridge holds (STALE_PLAN) and
//! re-arms after SIGCONT. Detection and re-arm are asserted against their budgets in scene
//! time, which the machine's load cannot move: the reflex 20 ms after the last command, HOLD
//! within one tick past `bridge.stale_budget` of the last plan, re-arm on a plan stamped after
//! the hold and younger than that budget.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use knead_blocks::{
    BridgeStatus, RobotCommand, RobotState,
    robot::{robot_error, robot_mode},
    status::{bridge_mode, hold_reason},
};
use knead_bus::{BusNode, PREFIX_ENV};
use knead_tests::{Guarded, SimSet, TestBus, knead_ok, wait_until, workspace_bin, workspace_root};

/// The simulated set, every binary by absolute path, the run folder in `dir`.
fn launch_file(dir: &Path, bridge_required: bool) -> std::path::PathBuf {
    launch_file_with(dir, bridge_required, "never")
}

/// The set, with the recorder's restart policy.
fn launch_file_with(
    dir: &Path,
    bridge_required: bool,
    recorder_restart: &str,
) -> std::path::PathBuf {
    launch_file_full(dir, bridge_required, recorder_restart, "never", 50)
}

/// The set (on the push scene, with the C3+ planner), with the recorder's and the other
/// stages' (planner, sim) restart policy and the sim's lockstep wait (ms of wall clock, after
/// which scene time goes on without the missing input).
fn launch_file_full(
    dir: &Path,
    bridge_required: bool,
    recorder_restart: &str,
    stage_restart: &str,
    lockstep_timeout_ms: u64,
) -> std::path::PathBuf {
    let restart = format!("restart = \"{stage_restart}\"\nrestart_backoff = 0.2");
    SimSet {
        name: "faults",
        scene: &workspace_root().join("shared/scenes/push.toml"),
        run_dir: &dir.join("run"),
        recorder_args: r#""--out", "{run_dir}/run-{restart}.mcap", "--quiet", "--flush-ms", "100""#,
        recorder_policy: &format!("restart = \"{recorder_restart}\"\nrestart_backoff = 0.1"),
        planner_policy: &restart,
        bridge_policy: &format!("required = {bridge_required}"),
        sim_policy: &restart,
        sim_lockstep_timeout_ms: lockstep_timeout_ms,
    }
    .write(&dir.join("faults.toml"))
}

/// The launcher, with its stderr lines on a channel.
fn start(bus: &TestBus, file: &Path) -> (Guarded, mpsc::Receiver<String>) {
    let mut g = Guarded::spawn(
        Command::new(workspace_bin("knead"))
            .arg("launch")
            .arg(file)
            // A cap against a hung set, not a pace: a loaded machine's lockstep set may need
            // several times the 16 s an idle one takes to reach the tests' scene times.
            .args(["--duration", "wall:600s"])
            .env(PREFIX_ENV, &bus.prefix)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    let (tx, rx) = mpsc::channel();
    let err = g.0.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    (g, rx)
}

fn pid_of(lines: &[String], name: &str) -> Option<i32> {
    let tag = format!("knead launch: started {name} (pid ");
    lines
        .iter()
        .rev()
        .find_map(|l| l.strip_prefix(&tag)?.trim_end_matches(')').parse().ok())
}

#[test]
fn bridge_kill_9_trips_the_sims_reflex_and_the_set_goes_down_cleanly() {
    let bus = TestBus::new("fbridge");
    let dir = tempfile::tempdir().unwrap();
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let states = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .unwrap();
    let commands = node
        .subscriber::<RobotCommand>()
        .every_sample()
        .create()
        .unwrap();
    let (mut launcher, lines) = start(&bus, &launch_file(dir.path(), false));
    let mut log: Vec<String> = Vec::new();
    let mut last_t = 0i64;
    let mut last_command_t = 0i64;
    assert!(
        wait_until(Duration::from_secs(60), || {
            log.extend(lines.try_iter());
            while let Some(s) = states.receive().unwrap() {
                last_t = s.header.scene_time_ns;
            }
            last_t > 1_000_000_000
        }),
        "the set did not run 1 s: {log:?}"
    );
    let bridge = pid_of(&log, "bridge").expect("bridge pid");
    // SAFETY: a signal to a process of our own launch.
    unsafe { libc::kill(bridge, libc::SIGKILL) };
    let mut reflex = None;
    let mut reflex_t = 0i64;
    let killed_t = last_t;
    assert!(
        wait_until(Duration::from_secs(30), || {
            while let Some(c) = commands.receive().unwrap() {
                last_command_t = last_command_t.max(c.header.scene_time_ns);
            }
            while let Some(s) = states.receive().unwrap() {
                if reflex.is_none() && s.mode == robot_mode::REFLEX {
                    reflex = Some(s.error_flags);
                    reflex_t = s.header.scene_time_ns;
                }
            }
            reflex.is_some()
        }),
        "the sim's communication reflex fired"
    );
    assert_eq!(reflex, Some(robot_error::COMMUNICATION));
    let detection = reflex_t - last_command_t;
    eprintln!(
        "bridge kill -9 at ≈ {:.3} s of scene time: the sim's reflex {:.1} ms after the last command",
        killed_t as f64 * 1e-9,
        detection as f64 * 1e-6
    );
    // The budget in scene time: the reflex fires on the first tick more than 20 ticks after the
    // last command it applied, which answered the state before it: 22 ms measured. A command
    // that reached the sim after a lockstep timeout (50 ms of wall clock each) is applied a few
    // ticks late, so up to 10 ticks of slack; a watchdog that waits longer fails.
    assert!(
        detection > REFLEX_BUDGET_NS && detection <= REFLEX_BUDGET_NS + 10 * TICK_NS,
        "the reflex fired {:.1} ms after the last command (budget 20 ms)",
        detection as f64 * 1e-6
    );
    log.extend(lines.try_iter());
    assert!(
        log.iter()
            .any(|l| l.contains("bridge ended (signal 9); not restarted")),
        "{log:#?}"
    );
    launcher.signal(libc::SIGINT);
    let status = launcher
        .wait_timeout(Duration::from_secs(30))
        .expect("the launcher stops");
    assert!(status.success(), "the rest of the set stopped cleanly");
    let report = knead_log::check(&dir.path().join("run/run-0.mcap")).unwrap();
    assert!(report.end.is_complete(), "the recorder finished the MCAP");
    knead_tests::assert_plans_complementary(&dir.path().join("run/run-0.mcap"));
}

#[test]
fn a_stalled_estimator_makes_the_bridge_hold_and_it_recovers() {
    let bus = TestBus::new("fstall");
    let dir = tempfile::tempdir().unwrap();
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let statuses = node
        .subscriber::<BridgeStatus>()
        .every_sample()
        .create()
        .unwrap();
    let (mut launcher, lines) = start(&bus, &launch_file(dir.path(), true));
    let mut log: Vec<String> = Vec::new();
    let mut seen: Vec<(i64, u64, u64)> = Vec::new();
    let drain = |seen: &mut Vec<(i64, u64, u64)>| {
        while let Some(s) = statuses.receive().unwrap() {
            seen.push((s.header.scene_time_ns, s.mode, s.hold_reason));
        }
    };
    assert!(
        wait_until(Duration::from_secs(60), || {
            log.extend(lines.try_iter());
            drain(&mut seen);
            seen.last()
                .is_some_and(|s| s.0 > 500_000_000 && s.1 == bridge_mode::ARMED)
        }),
        "the bridge never armed: {log:?}"
    );
    let estimator = pid_of(&log, "estimator").expect("estimator pid");
    // SAFETY: signals to a process of our own launch.
    unsafe { libc::kill(estimator, libc::SIGSTOP) };
    let stalled_from = seen.len();
    let held = |seen: &[(i64, u64, u64)]| {
        seen[stalled_from..]
            .iter()
            .position(|s| s.1 == bridge_mode::HOLD && s.2 == hold_reason::STALE_PLAN)
    };
    // Stopped until the bridge holds (scene time goes on through the sim's lockstep timeouts,
    // at whatever pace the machine's load allows), at least 500 ms.
    let t_stop = std::time::Instant::now();
    while t_stop.elapsed() < Duration::from_millis(500)
        || (held(&seen).is_none() && t_stop.elapsed() < Duration::from_secs(30))
    {
        drain(&mut seen);
        std::thread::sleep(Duration::from_millis(5));
    }
    unsafe { libc::kill(estimator, libc::SIGCONT) };
    assert!(
        wait_until(Duration::from_secs(30), || {
            drain(&mut seen);
            held(&seen).is_some_and(|h| {
                seen[stalled_from + h..]
                    .iter()
                    .any(|s| s.1 == bridge_mode::ARMED)
            })
        }),
        "HOLD for a stale plan, then re-armed: {:?}",
        {
            let mut m = std::collections::BTreeMap::new();
            for s in &seen[stalled_from..] {
                *m.entry((s.1, s.2)).or_insert(0) += 1;
            }
            (
                m,
                seen.get(stalled_from).map(|s| s.0),
                seen.last().map(|s| s.0),
            )
        }
    );
    let stalled_t = seen[stalled_from].0;
    let h = stalled_from + held(&seen).unwrap();
    let rearm = seen[h..]
        .iter()
        .find(|s| s.1 == bridge_mode::ARMED)
        .unwrap();
    eprintln!(
        "estimator SIGSTOP (≥ 500 ms, until the bridge holds) at {:.3} s of scene time: HOLD (stale plan) after {:.1} ms, re-armed after {:.1} ms",
        stalled_t as f64 * 1e-9,
        (seen[h].0 - stalled_t) as f64 * 1e-6,
        (rearm.0 - stalled_t) as f64 * 1e-6
    );
    let (hold_t, rearm_t) = (seen[h].0, rearm.0);
    launcher.signal(libc::SIGINT);
    let status = launcher
        .wait_timeout(Duration::from_secs(30))
        .expect("the launcher stops");
    assert!(status.success(), "SIGINT ends the run cleanly");
    knead_tests::assert_plans_complementary(&dir.path().join("run/run-0.mcap"));
    assert_hold_and_rearm_budgets(&dir.path().join("run/run-0.mcap"), hold_t, rearm_t);
}

/// One bridge tick, and the sim's communication reflex budget (scene time, ns).
const TICK_NS: i64 = 1_000_000;
const REFLEX_BUDGET_NS: i64 = 20_000_000;

/// A fault's detection and re-arm against the bridge's budgets in scene time (the push
/// scene's `bridge.stale_budget`), whatever the machine's pace. Read from the run's MCAP in
/// log order: each bridge status names the plan it follows (`plan_seq`), each plan its scene
/// time, so a plan's age at a tick is exact:
/// - at the HOLD (scene time `hold_t`) the plan in use was older than the stale budget and by
///   at most one tick more (STALE_PLAN), or no older than that (PLANNER_DEAD holds earlier);
/// - at the re-arm (`rearm_t`) the plan in use is a different one, younger than the budget.
fn assert_hold_and_rearm_budgets(mcap: &Path, hold_t: i64, rearm_t: i64) {
    use knead_blocks::{BlockKind, Header, from_bytes};
    let scene = knead_model::load_scene(&workspace_root().join("shared/scenes/push.toml")).unwrap();
    let budget = (scene.spec.bridge.stale_budget * 1e9) as i64;
    // Plans by (seq, publish stamp, scene time); a status's plan is the newest plan with its
    // `plan_seq` published before the status (a restarted planner starts its seq again).
    let mut plans: Vec<(u64, u64, i64)> = Vec::new();
    let mut at_hold: Option<(u64, u64, u64)> = None; // (reason, plan seq, status stamp)
    let mut at_rearm: Option<(u64, u64)> = None; // (plan seq, status stamp)
    knead_log::read_blocks(mcap, |s| match s.kind {
        BlockKind::Plan => {
            if let Some(h) = Header::read_from(s.body) {
                plans.push((h.seq, h.stamp_ns, h.scene_time_ns));
            }
        }
        BlockKind::BridgeStatus => {
            if let Some(st) = from_bytes::<BridgeStatus>(s.body) {
                let t = st.header.scene_time_ns;
                if t == hold_t && st.mode == bridge_mode::HOLD && at_hold.is_none() {
                    at_hold = Some((st.hold_reason, st.plan_seq, st.header.stamp_ns));
                }
                if t == rearm_t && st.mode == bridge_mode::ARMED && at_rearm.is_none() {
                    at_rearm = Some((st.plan_seq, st.header.stamp_ns));
                }
            }
        }
        _ => {}
    })
    .unwrap();
    let age = |seq: u64, stamp: u64, t: i64| {
        plans
            .iter()
            .filter(|p| p.0 == seq && p.1 <= stamp)
            .max_by_key(|p| p.1)
            .map_or(i64::MAX, |p| t - p.2)
    };
    let at_hold = at_hold.map(|(r, seq, stamp)| (r, seq, age(seq, stamp, hold_t)));
    let at_rearm = at_rearm.map(|(seq, stamp)| (seq, age(seq, stamp, rearm_t)));
    let (reason, held_seq, held_age) = at_hold.expect("the HOLD status is in the log");
    let (rearm_seq, rearm_age) = at_rearm.expect("the re-arm status is in the log");
    eprintln!(
        "budgets: HOLD (reason {reason}) with its plan {:.1} ms old, re-armed on a plan {:.1} ms old (stale budget {:.0} ms)",
        held_age as f64 * 1e-6,
        rearm_age as f64 * 1e-6,
        budget as f64 * 1e-6
    );
    assert!(
        held_age <= budget + TICK_NS,
        "HOLD with a plan {:.1} ms old: past the {:.0} ms stale budget by more than a tick",
        held_age as f64 * 1e-6,
        budget as f64 * 1e-6
    );
    if reason == hold_reason::STALE_PLAN {
        assert!(
            held_age > budget,
            "HOLD for a stale plan only {:.1} ms old",
            held_age as f64 * 1e-6
        );
    }
    assert_ne!(rearm_seq, held_seq, "re-armed on a fresh plan");
    assert!(
        (0..=budget).contains(&rearm_age),
        "re-armed on a plan {:.1} ms old (stale budget {:.0} ms)",
        rearm_age as f64 * 1e-6,
        budget as f64 * 1e-6
    );
}

#[test]
fn a_killed_recorder_is_restarted_and_its_file_recovers() {
    let bus = TestBus::new("frec");
    let dir = tempfile::tempdir().unwrap();
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let states = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .unwrap();
    let (mut launcher, lines) = start(&bus, &launch_file_with(dir.path(), true, "on-failure"));
    let mut log: Vec<String> = Vec::new();
    let last_t = std::cell::Cell::new(0i64);
    let run_until = |log: &mut Vec<String>, t: i64| {
        assert!(
            wait_until(Duration::from_secs(60), || {
                log.extend(lines.try_iter());
                while let Some(s) = states.receive().unwrap() {
                    last_t.set(s.header.scene_time_ns);
                }
                last_t.get() > t
            }),
            "the set stalled: {log:?}"
        );
    };
    run_until(&mut log, 1_000_000_000);
    let recorder = pid_of(&log, "recorder").expect("recorder pid");
    // SAFETY: a signal to a process of our own launch.
    unsafe { libc::kill(recorder, libc::SIGKILL) };
    assert!(
        wait_until(Duration::from_secs(20), || {
            log.extend(lines.try_iter());
            pid_of(&log, "recorder").is_some_and(|p| p != recorder)
        }),
        "restarted: {log:?}"
    );
    let now = last_t.get();
    run_until(&mut log, now + 500_000_000);
    launcher.signal(libc::SIGINT);
    let status = launcher
        .wait_timeout(Duration::from_secs(30))
        .expect("the launcher stops");
    assert!(status.success());
    let mut summary = String::new();
    std::io::Read::read_to_string(&mut launcher.0.stdout.take().unwrap(), &mut summary).unwrap();
    let line = summary
        .lines()
        .find(|l| l.starts_with("recorder restarted: 2 files;"))
        .unwrap_or_else(|| panic!("the summary counts the gap: {summary}"));
    eprintln!("{line}");
    let first = dir.path().join("run/run-0.mcap");
    let second = dir.path().join("run/run-1.mcap");
    assert!(
        !knead_log::check(&first).unwrap().end.is_complete(),
        "the killed recorder's file is cut"
    );
    let recovered = dir.path().join("recovered.mcap");
    knead_ok(&[
        "log".as_ref(),
        "recover".as_ref(),
        first.as_os_str(),
        recovered.as_os_str(),
    ]);
    let a = knead_log::check(&recovered).unwrap();
    let b = knead_log::check(&second).unwrap();
    assert!(a.end.is_complete() && b.end.is_complete());
    let topic = "/knead/robot/state";
    let (ra, rb) = (&a.topics[topic], &b.topics[topic]);
    assert!(
        ra.count > 500,
        "the recovered file keeps what was flushed: {}",
        ra.count
    );
    assert!(rb.count > 200, "the new file goes on: {}", rb.count);
    knead_tests::assert_plans_complementary(&recovered);
    knead_tests::assert_plans_complementary(&second);
    eprintln!(
        "recorder kill -9: {} robot states recovered from the first file, {} in the second",
        ra.count, rb.count
    );
}

/// Runs until the bridge's status shows `cond`, collecting statuses.
fn statuses_until(
    statuses: &knead_bus::Subscriber<BridgeStatus>,
    seen: &mut Vec<(i64, u64, u64)>,
    what: &str,
    cond: impl Fn(&[(i64, u64, u64)]) -> bool,
) {
    assert!(
        wait_until(Duration::from_secs(540), || {
            while let Some(s) = statuses.receive().unwrap() {
                seen.push((s.header.scene_time_ns, s.mode, s.hold_reason));
            }
            cond(seen)
        }),
        "{what}: {:?}",
        seen.iter().rev().take(5).collect::<Vec<_>>()
    );
}

/// Kills `process` (restarted `on-failure`) once the bridge has been armed past `armed_after`
/// ns of scene time, waits until the statuses after the kill satisfy `recovered`, stops the set
/// and checks the launcher restarted it. Returns the statuses after the kill and the run folder.
fn kill_and_recover(
    name: &str,
    process: &str,
    lockstep_timeout_ms: u64,
    armed_after: i64,
    recovered: impl Fn(&[(i64, u64, u64)]) -> bool,
) -> (Vec<(i64, u64, u64)>, tempfile::TempDir) {
    let bus = TestBus::new(name);
    let dir = tempfile::tempdir().unwrap();
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let statuses = node
        .subscriber::<BridgeStatus>()
        .every_sample()
        .create()
        .unwrap();
    let (mut launcher, lines) = start(
        &bus,
        &launch_file_full(dir.path(), true, "never", "on-failure", lockstep_timeout_ms),
    );
    let mut seen = Vec::new();
    statuses_until(&statuses, &mut seen, "armed", |s| {
        s.last()
            .is_some_and(|l| l.0 > armed_after && l.1 == bridge_mode::ARMED)
    });
    let log: Vec<String> = lines.try_iter().collect();
    let pid = pid_of(&log, process).expect("pid");
    // SAFETY: a signal to a process of our own launch.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let from = seen.len();
    statuses_until(&statuses, &mut seen, "recovered", |s| recovered(&s[from..]));
    launcher.signal(libc::SIGINT);
    let status = launcher
        .wait_timeout(Duration::from_secs(30))
        .expect("stops");
    assert!(status.success());
    let log: Vec<String> = log.into_iter().chain(lines.try_iter()).collect();
    let restarted = format!("{process} ended (signal 9); restarting");
    assert!(log.iter().any(|l| l.contains(&restarted)), "{log:#?}");
    (seen.split_off(from), dir)
}

#[test]
fn a_planner_killed_mid_push_is_restarted_the_bridge_holds_rearms_and_the_push_goes_on() {
    // Killed at 1.9 s of scene time, while the sampling planner pushes (measured: the centroid
    // error 31 mm at the re-arm, 25 mm at 7 s); the run goes on to 7 s of scene time.
    // The sim waits up to 1 s of wall clock for each plan: how far the push gets is then the
    // planner's doing, not the machine's pace (with a short wait, a loaded machine's slow
    // solves let scene time run on without plans). A dead planner costs a few seconds of wall
    // clock until the bridge holds and the restarted planner takes over.
    let (after, dir) = kill_and_recover("fplan", "planner", 1000, 1_900_000_000, |tail| {
        tail.iter()
            .position(|x| x.1 == bridge_mode::HOLD)
            .and_then(|h| {
                tail[h..]
                    .iter()
                    .position(|x| x.1 == bridge_mode::ARMED)
                    .map(|a| h + a)
            })
            .is_some_and(|a| tail[a..].iter().any(|x| x.0 > 7_000_000_000))
    });
    let hold = after.iter().find(|x| x.1 == bridge_mode::HOLD).unwrap();
    assert!(
        hold.2 == hold_reason::STALE_PLAN || hold.2 == hold_reason::PLANNER_DEAD,
        "held for {}",
        hold.2
    );
    let killed = after[0].0;
    let rearmed = after
        .iter()
        .skip_while(|x| x.1 != bridge_mode::HOLD)
        .find(|x| x.1 == bridge_mode::ARMED)
        .unwrap();
    eprintln!(
        "planner kill -9 at {:.3} s of scene time: HOLD (reason {}) after {:.1} ms, re-armed after {:.1} ms",
        killed as f64 * 1e-9,
        hold.2,
        (hold.0 - killed) as f64 * 1e-6,
        (rearmed.0 - killed) as f64 * 1e-6
    );
    // The MCAP shows the gap in `plan` and none elsewhere.
    let mcap = dir.path().join("run/run-0.mcap");
    assert_hold_and_rearm_budgets(&mcap, hold.0, rearmed.0);
    knead_tests::assert_plans_complementary(&mcap);
    let report = knead_log::check(&mcap).unwrap();
    assert!(report.end.is_complete());
    assert!(
        report.topics["/knead/plan"].restarts >= 1,
        "the new planner's sequence restarts"
    );
    for topic in [
        "/knead/robot/state",
        "/knead/robot/command",
        "/knead/camera/points",
        "/knead/estimate/deformable",
        "/knead/sim/truth",
    ] {
        assert_eq!(report.topics[topic].gaps, 0, "{topic} lost nothing");
    }
    // The push goes on after the restart: the truth's centroid ends nearer the target than it
    // was when the planner was killed.
    let mut truth = Vec::new();
    knead_log::read_blocks(&mcap, |s| {
        if s.kind == knead_blocks::BlockKind::SimTruth {
            let t = knead_blocks::from_bytes::<knead_blocks::SimTruth>(s.body).unwrap();
            truth.push((t.header.scene_time_ns, t.centroid));
        }
    })
    .unwrap();
    let scene = knead_model::load_scene(&workspace_root().join("shared/scenes/push.toml")).unwrap();
    let target = scene.task.as_ref().unwrap().target;
    let error = |c: &[f64; 3]| ((c[0] - target[0]).powi(2) + (c[1] - target[1]).powi(2)).sqrt();
    // From the re-arm on, the restarted planner alone pushes.
    let at_kill = truth
        .iter()
        .find(|t| t.0 >= rearmed.0)
        .map(|t| error(&t.1))
        .expect("truth at the re-arm");
    let end = error(&truth.last().expect("truth recorded").1);
    eprintln!(
        "planner kill -9 mid-push: centroid error {:.2} mm at the re-arm, {:.2} mm at the end",
        at_kill * 1e3,
        end * 1e3
    );
    assert!(
        end < at_kill - 0.003,
        "the restarted planner pushed on: {:.2} → {:.2} mm",
        at_kill * 1e3,
        end * 1e3
    );
}

#[test]
fn a_restarted_sim_is_noticed_and_the_bridge_starts_over() {
    // Scene time starts again near 0; the bridge goes back to WAITING, then arms again.
    let (after, dir) = kill_and_recover("fsim", "sim", 50, 500_000_000, |tail| {
        tail.iter()
            .position(|x| x.0 < 100_000_000)
            .is_some_and(|r| {
                tail[r..]
                    .iter()
                    .any(|x| x.1 == bridge_mode::ARMED && x.0 > 100_000_000)
            })
    });
    let reset = after.iter().find(|x| x.0 < 100_000_000).unwrap();
    let rearmed = after
        .iter()
        .skip_while(|x| x.0 >= 100_000_000)
        .find(|x| x.1 == bridge_mode::ARMED)
        .unwrap();
    eprintln!(
        "sim kill -9 and restart: the bridge saw scene time go back (mode {} at {:.3} s), re-armed at {:.3} s of the new run",
        reset.1,
        reset.0 as f64 * 1e-9,
        rearmed.0 as f64 * 1e-9
    );
    assert_ne!(
        reset.1,
        bridge_mode::HOLD,
        "no plan of the old run is followed or held: {reset:?}"
    );
    knead_tests::assert_plans_complementary(&dir.path().join("run/run-0.mcap"));
}
