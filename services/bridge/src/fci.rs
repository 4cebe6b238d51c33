//! The FCI backend: the bridge as a Franka's 1 kHz torque controller through `franka-rs`
//! (FCI v10 for FR3, v5 for Panda). Each robot state is one tick: the same [`BridgeCore`] as
//! the sim backend gives the Cartesian target, and
//!
//! τ = Jᵀ [K(p_d − p) + D(v_d − v) + u_d + Λ a_d ; K_r e_R − D_r ω] + N (k_n (q_rest − q) − d_n q̇ + τ_lim)
//!     + coriolis,
//!
//! with J and coriolis from the robot's own model, N = I − Jᵀ J⁺ᵀ the nullspace projector of a
//! damped pseudo-inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (well-defined at singularities), τ_lim a
//! spring away from each joint limit inside a margin, plus Coulomb friction compensation along
//! the desired joint velocity J⁺ v_d when the scene gives the joints' friction (FR3 joints
//! stick below ≈ 1.1 N·m, which at 150 N/m is centimetres) and a bounded integral on the position
//! error while a plan is followed, then the torque limits and a torque-rate
//! limit (≤ 1 N·m per tick, from τ = 0). The robot adds gravity for the arm and the load set
//! with `set_load`. Positions travel in the scene's world frame, the base at
//! `robot.base_in_world`.

use franka::{Frame, RealtimeConfig, Robot, RobotState as FrankaState, Torques, motion_finished};
use knead_blocks::{
    BridgeStatus, Plan, RobotCommand, RobotState,
    robot::{backend, command_kind, robot_error, robot_mode},
    status::hold_reason,
};
use knead_bus::{BusNode, Publisher, Subscriber, clock::monotonic_ns};
use knead_model::scene_sim::RobotSpec;
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

use crate::core::{BridgeCore, TickOutput};

/// FR3 and Panda torque limits (N·m).
const TAU_MAX: [f64; 7] = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
/// FR3 joint limits (rad).
const FR3_Q_MIN: [f64; 7] = [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159];
const FR3_Q_MAX: [f64; 7] = [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159];
/// Panda (FER) joint limits (rad).
const FER_Q_MIN: [f64; 7] = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
];
const FER_Q_MAX: [f64; 7] = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// Joints closer to a limit than this are pushed back (rad), with this stiffness (N·m/rad).
const LIMIT_MARGIN: f64 = 0.15;
const LIMIT_STIFFNESS: f64 = 20.0;
/// Damping λ of the pseudo-inverse. The projector I − J⁺J has eigenvalues λ²/(σ² + λ²) ∈ (0, 1]
/// whatever λ, so it stays bounded at singularities; a small λ keeps it from leaking into the
/// task away from them (leak ≈ λ²/σ²).
const PINV_DAMPING: f64 = 0.001;

/// How the FCI backend connects and runs.
#[derive(Debug, Clone)]
pub struct FciOptions {
    /// Control box address.
    pub host: String,
    /// `enforce` on a PREEMPT_RT box; `ignore` elsewhere (e.g. against franka-sim).
    pub realtime: RealtimeConfig,
    /// Recover from robot errors automatically (else an error ends the run).
    pub auto_recover: bool,
}

/// Counters of an FCI run.
#[derive(Debug, Clone, Default)]
pub struct FciStats {
    /// Ticks run.
    pub ticks: u64,
    /// Robot states missed (the robot's period jumped over a millisecond).
    pub lost: u64,
    /// Largest |Δτ| between consecutive commands (N·m).
    pub max_torque_step: f64,
    /// Ticks on which a torque or rate limit clipped τ.
    pub torque_saturations: u64,
    /// Automatic error recoveries.
    pub recoveries: u64,
    /// The negotiated FCI version.
    pub version: String,
    /// Tick compute time, state received → torques written (ns).
    pub compute: Option<hdrhistogram::Histogram<u64>>,
    /// Its first part: state received → torques computed (the robot model's terms, the
    /// bridge's plan tick and the torque law, ns).
    pub law: Option<hdrhistogram::Histogram<u64>>,
    /// Its second part: the write of the torques to the robot (the UDP send, ns).
    pub send: Option<hdrhistogram::Histogram<u64>>,
    /// Arrival lateness of each robot state against the 1 ms period (ns).
    pub lateness: Option<hdrhistogram::Histogram<u64>>,
    /// Distance of the robot's flange from the DH kinematics at start (mm).
    pub kinematics_gap_mm: f64,
}

/// The bus ports of the bridge.
pub struct Ports {
    /// `plan`.
    pub plans: Subscriber<Plan>,
    /// `robot/command` (the sim backend's input; the FCI backend's record).
    pub commands: Publisher<RobotCommand>,
    /// `bridge/status`.
    pub status: Publisher<BridgeStatus>,
}

/// The torque law's fixed inputs.
struct Law {
    base: Vector3<f64>,
    rest: SVector<f64, 7>,
    k_null: f64,
    rate: f64,
    q_min: [f64; 7],
    q_max: [f64; 7],
    friction: [f64; 7],
    integral_gain: f64,
    integral_limit: f64,
}

/// Joint speed (rad/s) over which the friction compensation fades in: tanh(q̇_d / this).
const FRICTION_SPEED: f64 = 0.01;

/// The orientation of a rotation matrix the robot reports (orthonormal to rounding), in closed
/// form: nalgebra's `from_matrix` first projects onto the nearest rotation by iteration, which
/// took ≈ 2 µs of the 1 kHz tick for nothing.
fn orientation(r: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(*r));
    // A unit quaternion however far from orthonormal the matrix is (to rounding, for the arm).
    UnitQuaternion::new_normalize(q.into_inner())
}

/// Fills a `robot/state` block from the FCI state (world frame).
fn fill_state(
    fs: &FrankaState,
    j: &SMatrix<f64, 6, 7>,
    base: &Vector3<f64>,
    comm_index: Option<usize>,
    s: &mut RobotState,
) {
    let t = &fs.O_T_EE;
    let r = Matrix3::new(t[0], t[4], t[8], t[1], t[5], t[9], t[2], t[6], t[10]);
    let q = orientation(&r);
    let twist = j * SVector::<f64, 7>::from_column_slice(&fs.dq);
    s.ee_position = [t[12] + base.x, t[13] + base.y, t[14] + base.z];
    s.ee_orientation = [q.i, q.j, q.k, q.w];
    s.ee_linear_velocity = [twist[0], twist[1], twist[2]];
    s.ee_angular_velocity = [twist[3], twist[4], twist[5]];
    s.external_wrench = fs.O_F_ext_hat_K;
    s.q = fs.q;
    s.dq = fs.dq;
    s.tau = fs.tau_J;
    s.joints_valid = 1;
    s.backend = backend::FCI;
    s.mode = match fs.robot_mode {
        franka::RobotMode::Move => robot_mode::MOVE,
        franka::RobotMode::Reflex => robot_mode::REFLEX,
        franka::RobotMode::UserStopped => robot_mode::USER_STOPPED,
        _ => robot_mode::IDLE,
    };
    let mut flags = 0;
    if fs.current_errors.any() {
        flags |= robot_error::OTHER;
        if comm_index.is_some_and(|i| fs.current_errors.0[i]) {
            flags |= robot_error::COMMUNICATION;
        }
    }
    s.error_flags = flags;
}

/// The robot model's terms at one state.
struct ModelTerms {
    j: SMatrix<f64, 6, 7>,
    coriolis: [f64; 7],
    mass: [f64; 49],
}

/// What the torque law carries from tick to tick.
struct LawState {
    integral: Vector3<f64>,
    tau_prev: [f64; 7],
}

/// The joint torques for `out` at state `fs`, into `st.tau_prev`; true when a limit clipped.
fn torques(
    law: &Law,
    out: &TickOutput,
    fs: &FrankaState,
    m: &ModelTerms,
    st: &mut LawState,
) -> bool {
    let (j, coriolis, mass) = (&m.j, &m.coriolis, &m.mass);
    let (integral, tau_prev) = (&mut st.integral, &mut st.tau_prev);
    let t = &fs.O_T_EE;
    let p = Vector3::new(t[12], t[13], t[14]) + law.base;
    let r = Matrix3::new(t[0], t[4], t[8], t[1], t[5], t[9], t[2], t[6], t[10]);
    let dq = SVector::<f64, 7>::from_column_slice(&fs.dq);
    let q = SVector::<f64, 7>::from_column_slice(&fs.q);
    let twist = j * dq;
    // Inertia feed-forward Λ a_d with Λ = (J_t M⁻¹ J_tᵀ)⁻¹ the arm's translational inertia at
    // the EE: without it the arm lags every change of the planned velocity.
    let m = SMatrix::<f64, 7, 7>::from_column_slice(mass);
    let jt = j.fixed_rows::<3>(0).into_owned();
    let inertia = m
        .cholesky()
        .and_then(|c| (jt * c.inverse() * jt.transpose()).try_inverse())
        .unwrap_or_else(SMatrix::<f64, 3, 3>::zeros);
    let inertial = inertia * Vector3::from(out.acceleration);
    // Integral action while following a plan, bounded, reset otherwise.
    if out.holding || law.integral_gain == 0.0 {
        *integral = Vector3::zeros();
    } else {
        for i in 0..3 {
            integral[i] += out.stiffness[i] * law.integral_gain * (out.position[i] - p[i]) * 1e-3;
        }
        let n = integral.norm();
        if n > law.integral_limit {
            *integral *= law.integral_limit / n;
        }
    }
    let mut wrench = SVector::<f64, 6>::zeros();
    for i in 0..3 {
        wrench[i] = out.stiffness[i] * (out.position[i] - p[i])
            + out.damping[i] * (out.velocity[i] - twist[i])
            + out.feedforward[i]
            + inertial[i]
            + integral[i];
    }
    // Orientation: the rotation vector from the current to the held orientation.
    let current = orientation(&r);
    let held = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        out.orientation[3],
        out.orientation[0],
        out.orientation[1],
        out.orientation[2],
    ));
    let e = (held * current.inverse()).scaled_axis();
    for i in 0..3 {
        wrench[3 + i] = out.stiffness[3 + i] * e[i] - out.damping[3 + i] * twist[3 + i];
    }
    let task = j.transpose() * wrench;
    let jjt = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * (PINV_DAMPING * PINV_DAMPING);
    let (null, dq_desired) = match jjt.try_inverse() {
        Some(inv) => {
            let pinv = j.transpose() * inv; // 7×6
            let mut twist_d = SVector::<f64, 6>::zeros();
            for i in 0..3 {
                twist_d[i] = out.velocity[i];
            }
            (
                SMatrix::<f64, 7, 7>::identity() - j.transpose() * pinv.transpose(),
                pinv * twist_d,
            )
        }
        None => (SMatrix::<f64, 7, 7>::zeros(), SVector::<f64, 7>::zeros()),
    };
    let mut posture = (law.rest - q) * law.k_null - dq * (2.0 * law.k_null.sqrt());
    for i in 0..7 {
        let lo = law.q_min[i] + LIMIT_MARGIN;
        let hi = law.q_max[i] - LIMIT_MARGIN;
        if q[i] < lo {
            posture[i] += LIMIT_STIFFNESS * (lo - q[i]);
        } else if q[i] > hi {
            posture[i] -= LIMIT_STIFFNESS * (q[i] - hi);
        }
    }
    let mut tau = task + null * posture;
    // Coulomb friction along the motion the plan asks for (not the measured one: no feedback
    // through the friction model, so it cannot chatter at rest).
    for i in 0..7 {
        tau[i] += law.friction[i] * (dq_desired[i] / FRICTION_SPEED).tanh();
    }
    let mut clipped = false;
    for i in 0..7 {
        let (limited, c) = limit_torque(tau[i] + coriolis[i], tau_prev[i], law.rate, TAU_MAX[i]);
        clipped |= c;
        tau_prev[i] = limited;
    }
    clipped
}

/// The torque a joint is sent: `wanted` within ±`max` and within `rate` of the previous command
/// (the FCI's torque-rate limit, N·m per 1 ms tick); a non-finite `wanted` sends 0 (then rate
/// limited). Returns the torque and whether it differs from `wanted`.
fn limit_torque(wanted: f64, prev: f64, rate: f64, max: f64) -> (f64, bool) {
    let v = if wanted.is_finite() { wanted } else { 0.0 };
    let limited = v.clamp(-max, max).clamp(prev - rate, prev + rate);
    (limited, !wanted.is_finite() || limited != wanted)
}

/// Runs the FCI backend until termination (or a robot error without `auto_recover`).
pub fn run(
    node: &BusNode,
    core: &mut BridgeCore,
    ports: &mut Ports,
    states: &mut Publisher<RobotState>,
    robot_spec: &RobotSpec,
    options: &FciOptions,
) -> Result<FciStats, String> {
    let host = &options.host;
    let robot = Robot::new(host, options.realtime).map_err(|e| match e {
        franka::FrankaError::IncompatibleVersion { .. } => {
            format!("fci://{host}: FCI version mismatch: {e}")
        }
        franka::FrankaError::Network(_) => format!("fci://{host}: cannot connect: {e}"),
        other => format!("fci://{host}: {other}"),
    })?;
    let version = robot.fci_version();
    let (q_min, q_max) = match version {
        franka::FciVersion::V10 => (FR3_Q_MIN, FR3_Q_MAX),
        franka::FciVersion::V5 => (FER_Q_MIN, FER_Q_MAX),
    };
    let cmd_err = |what: &str, e: franka::FrankaError| format!("fci://{host}: {what}: {e}");
    // The robot's own reflexes well above the bridge's force threshold: the bridge holds first.
    robot
        .set_collision_behavior_simple([40.0; 7], [40.0; 7], [60.0; 6], [60.0; 6])
        .map_err(|e| cmd_err("set_collision_behavior", e))?;
    let m = robot_spec.tool_mass;
    let inertia = 0.4 * m * 0.02 * 0.02; // a solid 2 cm sphere about its centre
    robot
        .set_load(
            m,
            robot_spec.tool_com,
            [inertia, 0.0, 0.0, 0.0, inertia, 0.0, 0.0, 0.0, inertia],
        )
        .map_err(|e| cmd_err("set_load", e))?;
    let model = robot.load_model().map_err(|e| cmd_err("load_model", e))?;
    let mut law = Law {
        base: Vector3::from(robot_spec.base_in_world),
        rest: SVector::<f64, 7>::zeros(),
        k_null: robot_spec.nullspace_stiffness,
        rate: robot_spec.torque_rate_limit,
        q_min,
        q_max,
        friction: robot_spec.friction_compensation,
        integral_gain: robot_spec.position_integral_gain,
        integral_limit: robot_spec.position_integral_limit,
    };
    let start = robot.read_once().map_err(|e| cmd_err("read_once", e))?;
    // Our modified-DH flange against the robot's (O_T_EE · F_T_EE⁻¹): a different arm, or a
    // wrong end-effector frame in Desk, shows here rather than as a strange motion. franka-sim
    // 1.1.7 reports O_T_EE at the joint-7 frame, 107 mm short of the flange (the DH table's
    // last row), so a gap is reported loudly rather than refused.
    let o_t_ee = nalgebra::Matrix4::from_column_slice(&start.O_T_EE);
    let f_t_ee = nalgebra::Matrix4::from_column_slice(&start.F_T_EE);
    let kinematics_gap = f_t_ee.try_inverse().map_or(f64::NAN, |inv| {
        let theirs = o_t_ee * inv;
        let ours = crate::kinematics::flange_pose(&start.q);
        (theirs.fixed_view::<3, 1>(0, 3) - ours.fixed_view::<3, 1>(0, 3)).norm()
    });
    if kinematics_gap.is_nan() || kinematics_gap > 1e-3 {
        eprintln!(
            "knead-bridge: WARNING: fci://{host}: the robot reports its flange {:.1} mm from the FR3/Panda kinematics at q = {:?} (franka-sim: 107 mm, its O_T_EE is the joint-7 frame); check the end-effector frame in Desk on a real arm",
            kinematics_gap * 1e3,
            start.q
        );
    }
    law.rest = SVector::<f64, 7>::from_column_slice(&robot_spec.rest_posture.unwrap_or(start.q));
    let comm_index = franka::Errors::index_of("communication_constraints_violation");
    let mut stats = FciStats {
        version: format!("{version:?}"),
        kinematics_gap_mm: kinematics_gap * 1e3,
        compute: hdrhistogram::Histogram::new_with_bounds(1, 10_000_000_000, 3).ok(),
        law: hdrhistogram::Histogram::new_with_bounds(1, 10_000_000_000, 3).ok(),
        send: hdrhistogram::Histogram::new_with_bounds(1, 10_000_000_000, 3).ok(),
        lateness: hdrhistogram::Histogram::new_with_bounds(1, 10_000_000_000, 3).ok(),
        ..FciStats::default()
    };
    eprintln!("knead-bridge: ready (robot: fci://{host}, FCI {version:?})");
    let mut state = knead_blocks::boxed_zeroed::<RobotState>();
    let mut seq = 0u64;
    let mut scene_time_ns = 0i64;
    let mut planner_alive = true;
    let mut stop_requested = false;
    let mut last_recv = 0u64;
    'session: loop {
        let mut law_state = LawState {
            integral: Vector3::zeros(),
            tau_prev: [0.0; 7],
        };
        let mut control = robot
            .start_torque_control()
            .map_err(|e| cmd_err("start_torque_control", e))?;
        loop {
            let (fs, period) = match control.read_once() {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("knead-bridge: fci://{host}: the robot stopped the motion: {e}");
                    if options.auto_recover {
                        robot
                            .automatic_error_recovery()
                            .map_err(|e| cmd_err("automatic_error_recovery", e))?;
                        stats.recoveries += 1;
                        continue 'session;
                    }
                    return Err(format!(
                        "fci://{host}: robot error: {e} (not recovering: --auto-recover is off)"
                    ));
                }
            };
            // ---- the tick: no allocation, locking, I/O or logging from here …
            let recv = monotonic_ns();
            if last_recv != 0
                && let Some(h) = stats.lateness.as_mut()
            {
                let _ = h.record(recv.saturating_sub(last_recv + 1_000_000).max(1));
            }
            last_recv = recv;
            let period_ms = (period.as_secs_f64() * 1000.0).round() as i64;
            if stats.ticks > 0 && period_ms > 1 {
                stats.lost += (period_ms - 1) as u64;
            }
            scene_time_ns += period_ms.max(if stats.ticks == 0 { 0 } else { 1 }) * 1_000_000;
            let terms = ModelTerms {
                j: SMatrix::<f64, 6, 7>::from_column_slice(
                    &model.zero_jacobian(Frame::EndEffector, &fs),
                ),
                coriolis: model.coriolis(&fs),
                mass: model.mass(&fs),
            };
            seq += 1;
            state.header.seq = seq;
            state.header.stamp_ns = recv;
            state.header.scene_time_ns = scene_time_ns;
            state.header.origin_stamp_ns = recv;
            fill_state(&fs, &terms.j, &law.base, comm_index, &mut state);
            let plan = ports.plans.latest().ok().flatten();
            let out = core.tick(&state, plan.as_deref(), planner_alive);
            let before = law_state.tau_prev;
            if torques(&law, &out, &fs, &terms, &mut law_state) {
                stats.torque_saturations += 1;
            }
            let computed = monotonic_ns();
            let tau_prev = law_state.tau_prev;
            let step = (0..7)
                .map(|i| (tau_prev[i] - before[i]).abs())
                .fold(0.0, f64::max);
            stats.max_torque_step = stats.max_torque_step.max(step);
            // The stop asked for on an earlier tick (the check itself runs after the send).
            let stop = stop_requested;
            let written = if stop {
                control.write_once(&motion_finished(Torques::new([0.0; 7])))
            } else {
                control.write_once(&Torques::new(tau_prev))
            };
            stats.ticks += 1;
            let sent = monotonic_ns();
            for (h, ns) in [
                (&mut stats.compute, sent.saturating_sub(recv)),
                (&mut stats.law, computed.saturating_sub(recv)),
                (&mut stats.send, sent.saturating_sub(computed)),
            ] {
                if let Some(h) = h.as_mut() {
                    let _ = h.record(ns.max(1));
                }
            }
            // … to here. The records, after the torques are out:
            let _ = states.publish(|s| {
                *s = *state;
            });
            let done = monotonic_ns();
            let _ = ports.commands.publish(|c| {
                core.fill_command(&out, &state, c);
                c.kind = command_kind::JOINT_TORQUE;
                c.tau_joint = tau_prev;
                c.header.set_input(0, &state.header, recv);
            });
            let _ = ports.status.publish(|s| {
                core.fill_status(&state, s);
                s.compute_ns = done - recv;
                s.lateness_ns = 0;
            });
            if let Err(e) = written {
                return Err(format!("fci://{host}: sending torques: {e}"));
            }
            if stop {
                core.enter_hold(hold_reason::SHUTDOWN, scene_time_ns);
                return Ok(stats);
            }
            if stats.ticks.is_multiple_of(100) {
                stop_requested = node.termination_requested();
                node.cleanup_dead_nodes();
                planner_alive = ports.plans.publisher_count() > 0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    //! The FCI tick's arithmetic — the robot model's terms, the torque law and the state record —
    //! allocates nothing (a thread-local counting allocator), on franka-rs's native FER model.

    use super::*;
    use crate::core::BridgeSettings;

    #[global_allocator]
    static GLOBAL: knead_alloc_count::CountingAllocator = knead_alloc_count::CountingAllocator;

    /// The rate law on data it must not clamp, and on data it must: a torque within the rate
    /// and the joint limit passes unchanged, a larger step is cut to exactly ±rate, the joint
    /// limit binds, and NaN is sent as a rate-limited step toward 0.
    #[test]
    fn the_rate_law_passes_small_steps_and_cuts_large_ones_to_the_rate() {
        let (rate, max) = (1.0, 87.0);
        let mut prev = 0.0;
        for k in 0..200 {
            let wanted = 30.0 * (k as f64 * 0.02).sin(); // steps ≤ 0.6 N·m
            let (sent, clipped) = limit_torque(wanted, prev, rate, max);
            assert_eq!(
                sent, wanted,
                "tick {k}: an unclamped torque must pass unchanged"
            );
            assert!(!clipped, "tick {k}");
            prev = sent;
        }
        assert_eq!(limit_torque(5.0, 2.0, rate, max), (3.0, true));
        assert_eq!(limit_torque(-5.0, 2.0, rate, max), (1.0, true));
        assert_eq!(limit_torque(90.0, 86.5, rate, max), (87.0, true));
        assert_eq!(limit_torque(f64::NAN, 2.0, rate, max), (1.0, true));
        assert_eq!(limit_torque(f64::INFINITY, 0.5, rate, max), (0.0, true));
    }

    /// The closed-form orientation of the arm's flange equals nalgebra's iterative nearest
    /// rotation (to the quaternion's sign) over the joint space.
    #[test]
    fn the_closed_form_orientation_equals_the_nearest_rotation() {
        let mut seed = 0x2545_f491_u64;
        let mut worst: f64 = 0.0;
        for _ in 0..2000 {
            let mut q = [0.0; 7];
            for v in q.iter_mut() {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
                *v = ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 6.0;
            }
            let t = crate::kinematics::flange_pose(&q);
            let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into();
            let ours = orientation(&r);
            let nearest = UnitQuaternion::from_matrix(&r);
            let d = (ours.coords - nearest.coords)
                .norm()
                .min((ours.coords + nearest.coords).norm());
            worst = worst.max(d);
        }
        assert!(worst < 1e-12, "{worst:e}");
    }

    #[test]
    fn the_torque_law_allocates_nothing_and_respects_the_rate_limit() {
        let model = franka::Model::native_fer();
        let mut fs = franka::RobotState {
            q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            ..Default::default()
        };
        let flange = crate::kinematics::flange_pose(&fs.q);
        fs.O_T_EE.copy_from_slice(flange.as_slice());
        let law = Law {
            base: Vector3::zeros(),
            rest: SVector::<f64, 7>::from_column_slice(&fs.q),
            k_null: 10.0,
            rate: 1.0,
            q_min: FR3_Q_MIN,
            q_max: FR3_Q_MAX,
            friction: [1.0; 7],
            integral_gain: 1.0,
            integral_limit: 5.0,
        };
        let mut core = BridgeCore::new(BridgeSettings::default());
        let mut state = knead_blocks::boxed_zeroed::<RobotState>();
        let mut st = LawState {
            integral: Vector3::zeros(),
            tau_prev: [0.0; 7],
        };
        let mut max_step: f64 = 0.0;
        let ((), n) = knead_alloc_count::on_this_thread(|| {
            for k in 0..500 {
                let terms = ModelTerms {
                    j: SMatrix::<f64, 6, 7>::from_column_slice(
                        &model.zero_jacobian(Frame::EndEffector, &fs),
                    ),
                    coriolis: model.coriolis(&fs),
                    mass: model.mass(&fs),
                };
                state.header.scene_time_ns = k * 1_000_000;
                fill_state(&fs, &terms.j, &law.base, None, &mut state);
                let mut out = core.tick(&state, None, true);
                // A far target: the law wants large torques, the rate limit allows 1 N·m a tick.
                out.position[0] += 0.2;
                out.holding = false;
                let before = st.tau_prev;
                torques(&law, &out, &fs, &terms, &mut st);
                max_step = (0..7)
                    .map(|i| (st.tau_prev[i] - before[i]).abs())
                    .fold(max_step, f64::max);
            }
        });
        assert_eq!(n, 0, "allocations in the FCI tick");
        assert!(max_step <= 1.0 + 1e-12, "{max_step}");
        assert!(st.tau_prev.iter().all(|t| t.is_finite()));
    }
}
