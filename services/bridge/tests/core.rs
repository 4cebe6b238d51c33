//! The bridge's tick on synthetic inputs: interpolation exact on cubic plans, HOLD for each
//! cause and latched, no NaN out whatever comes in, and nothing allocated per tick.

use knead_blocks::{
    Plan, RobotCommand, RobotState, boxed_zeroed,
    robot::robot_error,
    status::{bridge_mode, hold_reason},
};
use knead_bridge::{BridgeCore, BridgeSettings, sample};

#[global_allocator]
static GLOBAL: knead_alloc_count::CountingAllocator = knead_alloc_count::CountingAllocator;

const MS: i64 = 1_000_000;

fn state(t_ms: i64, p: [f64; 3]) -> Box<RobotState> {
    let mut s = boxed_zeroed::<RobotState>();
    s.header.seq = t_ms as u64 + 1;
    s.header.scene_time_ns = t_ms * MS;
    s.ee_position = p;
    s.ee_orientation = [1.0, 0.0, 0.0, 0.0];
    s
}

/// A plan from scene time `t0_ms`, `n` knots 50 ms apart, sampled from `f(t) → (p, v)`.
fn plan(seq: u64, t0_ms: i64, n: usize, f: impl Fn(f64) -> ([f64; 3], [f64; 3])) -> Box<Plan> {
    let mut p = boxed_zeroed::<Plan>();
    p.header.seq = seq;
    p.header.scene_time_ns = t0_ms * MS;
    p.first_knot_time_ns = t0_ms * MS;
    p.knot_dt_ns = 50 * MS;
    p.knot_count = n as u64;
    for k in 0..n {
        let (pos, vel) = f((t0_ms as f64 + 50.0 * k as f64) * 1e-3);
        p.ee_position[3 * k..3 * k + 3].copy_from_slice(&pos);
        p.ee_velocity[3 * k..3 * k + 3].copy_from_slice(&vel);
        p.ee_force[3 * k..3 * k + 3].copy_from_slice(&[0.0, 0.0, -(k as f64)]);
    }
    p
}

fn cubic(t: f64) -> ([f64; 3], [f64; 3]) {
    let c = [
        [0.1, 0.02, -0.3, 0.5],
        [0.0, -0.1, 0.2, 0.1],
        [0.2, 0.01, 0.0, -0.4],
    ];
    let p = std::array::from_fn(|i| c[i][0] + c[i][1] * t + c[i][2] * t * t + c[i][3] * t * t * t);
    let v = std::array::from_fn(|i| c[i][1] + 2.0 * c[i][2] * t + 3.0 * c[i][3] * t * t);
    (p, v)
}

#[test]
fn hermite_interpolation_is_exact_on_cubic_plans() {
    let p = plan(1, 100, 10, cubic);
    for step in 0..=450 {
        let t = 0.1 + step as f64 * 1e-3;
        let s = sample(&p, (t * 1e9).round() as i64);
        let (pos, vel) = cubic(t);
        for i in 0..3 {
            assert!(
                (s.position[i] - pos[i]).abs() < 1e-12,
                "t {t}: {:?} vs {pos:?}",
                s.position
            );
            assert!(
                (s.velocity[i] - vel[i]).abs() < 1e-10,
                "t {t}: {:?} vs {vel:?}",
                s.velocity
            );
        }
        // The force is linear between knots: −k at knot k.
        let expect = -((t - 0.1) / 0.05).min(9.0);
        assert!((s.force[2] - expect).abs() < 1e-9);
    }
}

fn hold_at(x: f64) -> impl Fn(f64) -> ([f64; 3], [f64; 3]) {
    move |_| ([x, 0.0, 0.1], [0.0; 3])
}

/// A bridge armed on a hold plan at 10 ms.
fn armed(settings: BridgeSettings) -> BridgeCore {
    let mut core = BridgeCore::new(settings);
    core.tick(&state(0, [0.0, 0.0, 0.1]), None, true);
    assert_eq!(core.mode(), bridge_mode::WAITING);
    core.tick(
        &state(10, [0.0, 0.0, 0.1]),
        Some(&plan(1, 10, 10, hold_at(0.0))),
        true,
    );
    assert_eq!(core.mode(), bridge_mode::ARMED);
    core
}

#[test]
fn every_cause_enters_hold_and_hold_latches_until_a_fresh_plan() {
    type Fault = fn(&mut RobotState, &mut Plan, &mut bool, &mut i64);
    let causes: [(u64, Fault); 7] = [
        (hold_reason::STALE_PLAN, |_, _, _, t| *t = 85),
        (hold_reason::PLANNER_DEAD, |_, _, alive, _| *alive = false),
        (hold_reason::BAD_PLAN, |_, p, _, _| {
            p.ee_position[4] = f64::NAN
        }),
        (hold_reason::BAD_STATE, |s, _, _, _| {
            s.ee_position[2] = f64::INFINITY
        }),
        (hold_reason::WORKSPACE, |_, p, _, _| {
            for k in 0..10 {
                p.ee_position[3 * k] = 5.0;
            }
        }),
        (hold_reason::EXTERNAL_FORCE, |s, _, _, _| {
            s.external_wrench[2] = -45.0
        }),
        (hold_reason::ROBOT_ERROR, |s, _, _, _| {
            s.error_flags = robot_error::COMMUNICATION
        }),
    ];
    for (reason, fault) in causes {
        for rearm_auto in [true, false] {
            let mut core = armed(BridgeSettings {
                rearm_auto,
                ..BridgeSettings::default()
            });
            let mut t = 20;
            let mut s = state(t, [0.0, 0.0, 0.1]);
            let mut p = plan(2, 20, 10, hold_at(0.0));
            let mut alive = true;
            fault(&mut s, &mut p, &mut alive, &mut t);
            s.header.scene_time_ns = t * MS;
            let out = core.tick(&s, Some(&p), alive);
            assert_eq!(core.mode(), bridge_mode::HOLD, "cause {reason}");
            assert_eq!(core.hold_reason(), reason);
            assert!(out.holding && out.position.iter().all(|x| x.is_finite()));
            // The fault is gone but no new plan came: still holding.
            let t2 = t + 5;
            core.tick(&state(t2, [0.0, 0.0, 0.1]), None, true);
            assert_eq!(core.mode(), bridge_mode::HOLD, "latched, cause {reason}");
            // A fresh plan within budget re-arms only under `rearm = auto`.
            core.tick(
                &state(t2 + 1, [0.0, 0.0, 0.1]),
                Some(&plan(3, t2 + 1, 10, hold_at(0.0))),
                true,
            );
            let want = if rearm_auto {
                bridge_mode::ARMED
            } else {
                bridge_mode::HOLD
            };
            assert_eq!(core.mode(), want, "cause {reason}, rearm_auto {rearm_auto}");
        }
    }
}

#[test]
fn hold_blends_to_the_measured_pose_and_drops_the_feed_forward() {
    let mut core = armed(BridgeSettings::default());
    // Follow a plan with 3 N feed-forward, then let it go stale.
    let mut p = plan(2, 20, 10, hold_at(0.0));
    for k in 0..10 {
        p.ee_force[3 * k + 2] = -3.0;
    }
    let out = core.tick(&state(20, [0.0, 0.0, 0.1]), Some(&p), true);
    assert_eq!(out.feedforward[2], -3.0);
    let measured = [0.01, 0.0, 0.1];
    let first = core.tick(&state(81, measured), None, true);
    assert_eq!(core.hold_reason(), hold_reason::STALE_PLAN);
    assert!(
        first.feedforward[2] < -2.9,
        "ramped, not dropped: {:?}",
        first.feedforward
    );
    let later = core.tick(&state(81 + 200, measured), None, true);
    assert_eq!(later.feedforward, [0.0; 3]);
    assert_eq!(later.position, measured);
    assert_eq!(later.velocity, [0.0; 3]);
}

#[test]
fn the_target_respects_speed_limits() {
    let settings = BridgeSettings::default();
    let mut core = armed(settings);
    // A plan 10 cm away: the target walks there at max_velocity.
    let far = plan(2, 20, 10, hold_at(0.1));
    let mut last = core
        .tick(&state(20, [0.0, 0.0, 0.1]), Some(&far), true)
        .position;
    for t in 21..60 {
        let out = core.tick(&state(t, [0.0, 0.0, 0.1]), None, true);
        let step = ((out.position[0] - last[0]).powi(2)).sqrt();
        assert!(step <= settings.max_velocity * 1e-3 + 1e-12, "{step}");
        last = out.position;
    }
}

#[test]
fn nothing_non_finite_ever_leaves_whatever_comes_in() {
    let mut core = armed(BridgeSettings::default());
    let mut rng = 0x1234_5678_u64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let specials = [
        f64::NAN,
        f64::INFINITY,
        -f64::INFINITY,
        1e300,
        -1e300,
        0.0,
        0.1,
    ];
    let mut cmd = boxed_zeroed::<RobotCommand>();
    for t in 20..5000 {
        let mut s = state(t, [0.0, 0.0, 0.1]);
        let mut p = plan(t as u64, t, 1 + (next() % 32) as usize, hold_at(0.0));
        for _ in 0..3 {
            let v = specials[(next() % specials.len() as u64) as usize];
            match next() % 5 {
                0 => s.ee_position[(next() % 3) as usize] = v,
                1 => s.external_wrench[(next() % 6) as usize] = v,
                2 => p.ee_position[(next() % 96) as usize] = v,
                3 => p.ee_force[(next() % 96) as usize] = v,
                _ => p.knot_dt_ns = (next() % 3) as i64 * 50 * MS,
            }
        }
        let out = core.tick(&s, (next() % 3 != 0).then_some(&*p), next() % 7 != 0);
        core.fill_command(&out, &s, &mut cmd);
        let all = cmd
            .target_position
            .iter()
            .chain(&cmd.target_linear_velocity)
            .chain(&cmd.feedforward_wrench)
            .chain(&cmd.stiffness)
            .chain(&cmd.damping);
        for x in all {
            assert!(x.is_finite(), "tick {t}: {cmd:?}");
        }
    }
}

#[test]
fn a_tick_allocates_nothing() {
    let mut core = armed(BridgeSettings::default());
    let p = plan(2, 20, 32, cubic);
    let states: Vec<Box<RobotState>> = (20..2020).map(|t| state(t, [0.1, 0.0, 0.2])).collect();
    let mut cmd = boxed_zeroed::<RobotCommand>();
    let mut status = boxed_zeroed::<knead_blocks::BridgeStatus>();
    // Only this thread: the other tests of the binary allocate in parallel.
    let ((), n) = knead_alloc_count::on_this_thread(|| {
        for (i, s) in states.iter().enumerate() {
            let out = core.tick(s, (i % 20 == 0).then_some(&*p), true);
            core.fill_command(&out, s, &mut cmd);
            core.fill_status(s, &mut status);
        }
    });
    assert_eq!(n, 0);
}

#[test]
fn a_scene_time_reset_starts_over_on_the_new_pose() {
    let mut core = armed(BridgeSettings::default());
    core.tick(
        &state(20, [0.0, 0.0, 0.1]),
        Some(&plan(2, 20, 10, hold_at(0.05))),
        true,
    );
    assert_eq!(core.mode(), bridge_mode::ARMED);
    // The sim restarted: scene time 0 again, the EE somewhere else.
    let out = core.tick(&state(0, [0.02, 0.0, 0.2]), None, true);
    assert_eq!(core.mode(), bridge_mode::WAITING);
    assert_eq!(
        out.position,
        [0.02, 0.0, 0.2],
        "holds the new pose, not the old plan"
    );
    core.tick(
        &state(5, [0.02, 0.0, 0.2]),
        Some(&plan(3, 5, 10, hold_at(0.02))),
        true,
    );
    assert_eq!(core.mode(), bridge_mode::ARMED);
}
