//! knead-bridge between knead-sim and a test planner, all real processes on real iceoryx2
//! services: the bridge arms on the first plan, holds a pose, follows a 2 cm press into the
//! dough, and holds (STALE_PLAN) when plans stop.
//!
//! The test stands in for estimator and planner under the sim's lockstep: one estimate and
//! one plan per camera frame, so the sim waits for each plan and a loaded machine cannot let
//! scene time run past them (plans every 33 ms of scene time, under the 60 ms staleness).

use std::process::{Command, Stdio};
use std::time::Duration;

use knead_blocks::{
    BridgeStatus, DeformableState, Header, Plan, PointCloud, RobotCommand, RobotState, SimTruth,
    status::{bridge_mode, hold_reason},
};
use knead_bus::{BusNode, PREFIX_ENV};
use knead_tests::{Guarded, TestBus, wait_until, workspace_bin, workspace_root};

const MS: i64 = 1_000_000;

/// The scripted EE path: hold at 8 cm for 0.5 s, then down at 5 cm/s to 3.7 cm (the sphere's
/// bottom 2 cm into the 3.7 cm settled top), then hold.
fn path(t: f64) -> ([f64; 3], [f64; 3]) {
    let (z0, z1, v) = (0.08, 0.037, 0.05);
    let t1 = 0.5 + (z0 - z1) / v;
    if t < 0.5 {
        ([0.0, 0.0, z0], [0.0; 3])
    } else if t < t1 {
        ([0.0, 0.0, z0 - v * (t - 0.5)], [0.0, 0.0, -v])
    } else {
        ([0.0, 0.0, z1], [0.0; 3])
    }
}

fn plan_at(p: &mut Plan, t_ns: i64) {
    p.header.scene_time_ns = t_ns;
    p.first_knot_time_ns = t_ns;
    p.knot_dt_ns = 50 * MS;
    p.knot_count = 10;
    for k in 0..10 {
        let (pos, vel) = path((t_ns + k as i64 * 50 * MS) as f64 * 1e-9);
        p.ee_position[3 * k..3 * k + 3].copy_from_slice(&pos);
        p.ee_velocity[3 * k..3 * k + 3].copy_from_slice(&vel);
    }
}

#[test]
fn bridge_arms_holds_presses_and_holds_again_when_plans_stop() {
    let bus = TestBus::new("bridge");
    let node = BusNode::create_on("knead-test", &bus.prefix).unwrap();
    let states = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .unwrap();
    let statuses = node
        .subscriber::<BridgeStatus>()
        .every_sample()
        .create()
        .unwrap();
    let truths = node
        .subscriber::<SimTruth>()
        .every_sample()
        .create()
        .unwrap();
    let clouds = node
        .subscriber::<PointCloud>()
        .every_sample()
        .create()
        .unwrap();
    let commands = node.subscriber::<RobotCommand>().create().unwrap();
    let mut estimates = Some(node.publisher::<DeformableState>().create().unwrap());
    let mut plans = node.publisher::<Plan>().create().unwrap();
    let scene = workspace_root().join("shared/scenes/flatten.toml");
    let _bridge = Guarded::spawn(
        Command::new(workspace_bin("knead-bridge"))
            .arg("--scene")
            .arg(&scene)
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::null()),
    );
    assert!(wait_until(Duration::from_secs(20), || commands
        .publisher_count()
        > 0));
    let mut sim = Guarded::spawn(
        Command::new(workspace_bin("knead-sim"))
            .arg("--scene")
            .arg(&scene)
            .args(["--seconds", "2.6", "--lockstep"])
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(Stdio::null()),
    );
    let stop_planning_at = 2_400 * MS;
    let mut first_plan_time = None;
    let mut last_plan_time = 0i64;
    let mut last_state: Option<(Header, u64)> = None;
    let mut status_log: Vec<(i64, u64, u64, [f64; 3])> = Vec::new();
    let mut ee: Vec<(i64, [f64; 3])> = Vec::new();
    let mut last_truth = None;
    let finished = wait_until(Duration::from_secs(120), || {
        while let Some(s) = states.receive().unwrap() {
            ee.push((s.header.scene_time_ns, s.ee_position));
            last_state = Some((s.header, s.recv_ns));
        }
        while let Some(c) = clouds.receive().unwrap() {
            let t = c.header.scene_time_ns;
            if t >= stop_planning_at {
                // No estimator any more: the sim stops waiting for estimates and plans, while
                // the plan publisher stays (the planner is alive, its plans only go stale).
                estimates = None;
            }
            let Some(est) = estimates.as_mut() else {
                continue;
            };
            let e = est
                .publish(|e| {
                    e.header.scene_time_ns = t;
                    e.header.set_input(0, &c.header, c.recv_ns);
                })
                .unwrap();
            let estimate = Header {
                seq: e.seq,
                stamp_ns: e.stamp_ns,
                scene_time_ns: t,
                ..Header::ZERO
            };
            plans
                .publish(|p| {
                    plan_at(p, t);
                    p.header.set_input(0, &estimate, e.stamp_ns);
                    if let Some((h, recv)) = &last_state {
                        p.header.set_input(1, h, *recv);
                    }
                })
                .unwrap();
            first_plan_time.get_or_insert(t);
            last_plan_time = t;
        }
        while let Some(st) = statuses.receive().unwrap() {
            status_log.push((
                st.header.scene_time_ns,
                st.mode,
                st.hold_reason,
                st.tracking_error,
            ));
        }
        while let Some(tr) = truths.receive().unwrap() {
            last_truth = Some(*tr);
        }
        matches!(sim.0.try_wait(), Ok(Some(_)))
    });
    assert!(finished, "the sim did not finish");
    assert!(sim.wait_timeout(Duration::from_secs(5)).unwrap().success());
    while let Some(st) = statuses.receive().unwrap() {
        status_log.push((
            st.header.scene_time_ns,
            st.mode,
            st.hold_reason,
            st.tracking_error,
        ));
    }
    // One status per state: every tick answered (lockstep).
    assert!(status_log.len() >= 2600, "{} statuses", status_log.len());
    // Armed on the first plan (the first camera frame's) and never held while plans came.
    let first_plan_time = first_plan_time.expect("plans were sent");
    assert!(
        first_plan_time < 100 * MS,
        "first frame at {first_plan_time} ns"
    );
    let armed: Vec<_> = status_log
        .iter()
        .filter(|s| s.0 > first_plan_time + 5 * MS && s.0 < stop_planning_at)
        .collect();
    assert!(
        armed.iter().all(|s| s.1 == bridge_mode::ARMED),
        "held while planning: {:?}",
        armed
            .iter()
            .filter(|s| s.1 != bridge_mode::ARMED)
            .take(5)
            .collect::<Vec<_>>()
    );
    // Holding the start pose: the EE stays within 1 mm of it.
    let held = ee.iter().filter(|(t, _)| *t > 200 * MS && *t < 500 * MS);
    for (t, p) in held {
        assert!(
            (p[2] - 0.08).abs() < 1e-3 && p[0].abs() < 1e-3,
            "at {t}: {p:?}"
        );
    }
    // The press: the dough pushes back and the EE stops above its target.
    let truth = last_truth.expect("ground truth frames");
    let z_end = ee
        .iter()
        .rev()
        .find(|(t, _)| *t < stop_planning_at)
        .unwrap()
        .1[2];
    assert!(z_end < 0.055, "the sphere went into the dough: {z_end}");
    assert!(
        truth.ee_contact_force[2] > 0.1,
        "contact force {:?}",
        truth.ee_contact_force
    );
    eprintln!(
        "press: EE z {z_end:.4} m, contact force {:.2} N",
        truth.ee_contact_force[2]
    );
    // Plans stopped at 2.4 s: HOLD for STALE_PLAN once the last is 60 ms old.
    let hold = status_log
        .iter()
        .find(|s| s.1 == bridge_mode::HOLD)
        .expect("the bridge held");
    assert_eq!(hold.2, hold_reason::STALE_PLAN);
    let age_ms = (hold.0 - last_plan_time) as f64 * 1e-6;
    assert!(
        (60.0..=62.0).contains(&age_ms),
        "held {age_ms} ms after the last plan"
    );
}
