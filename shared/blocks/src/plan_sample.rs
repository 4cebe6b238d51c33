//! Plan interpolation: cubic Hermite on knot positions and velocities (exact for cubic
//! trajectories sampled with their velocities), linear on the planned force, both in the
//! plan's scene time. Before the first knot the plan's start is held; after the last, its end.
//! What a plan commands at an instant: the bridge follows it at 1 kHz, and the planner
//! predicts its start state along it.

use crate::Plan;

/// The plan at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanSample {
    /// p_d (m).
    pub position: [f64; 3],
    /// v_d (m/s).
    pub velocity: [f64; 3],
    /// u_d, the planned EE force (N).
    pub force: [f64; 3],
    /// a_d (m/s²), for the inertia feed-forward.
    pub acceleration: [f64; 3],
}

fn knot(v: &[f64], k: usize) -> [f64; 3] {
    [v[3 * k], v[3 * k + 1], v[3 * k + 2]]
}

/// Samples `plan` (validated, `knot_count ≥ 1`) at scene time `t_ns`.
pub fn sample(plan: &Plan, t_ns: i64) -> PlanSample {
    let n = plan.knot_count as usize;
    let dt = plan.knot_dt_ns.max(1) as f64 * 1e-9;
    let s = (t_ns - plan.first_knot_time_ns) as f64 * 1e-9 / dt;
    if n == 1 || s <= 0.0 {
        return PlanSample {
            position: knot(&plan.ee_position, 0),
            velocity: if n == 1 || s < 0.0 {
                [0.0; 3]
            } else {
                knot(&plan.ee_velocity, 0)
            },
            force: knot(&plan.ee_force, 0),
            acceleration: [0.0; 3],
        };
    }
    let last = (n - 1) as f64;
    if s >= last {
        return PlanSample {
            position: knot(&plan.ee_position, n - 1),
            velocity: if s > last {
                [0.0; 3]
            } else {
                knot(&plan.ee_velocity, n - 1)
            },
            force: knot(&plan.ee_force, n - 1),
            acceleration: [0.0; 3],
        };
    }
    let k = (s.floor() as usize).min(n - 2);
    let u = s - k as f64;
    let (p0, p1) = (knot(&plan.ee_position, k), knot(&plan.ee_position, k + 1));
    let (v0, v1) = (knot(&plan.ee_velocity, k), knot(&plan.ee_velocity, k + 1));
    let (f0, f1) = (knot(&plan.ee_force, k), knot(&plan.ee_force, k + 1));
    // Hermite basis and its derivative (per unit u; velocities scale by dt).
    let (u2, u3) = (u * u, u * u * u);
    let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
    let h10 = u3 - 2.0 * u2 + u;
    let h01 = -2.0 * u3 + 3.0 * u2;
    let h11 = u3 - u2;
    let d00 = 6.0 * u2 - 6.0 * u;
    let d10 = 3.0 * u2 - 4.0 * u + 1.0;
    let d01 = -6.0 * u2 + 6.0 * u;
    let d11 = 3.0 * u2 - 2.0 * u;
    let (a00, a10, a01, a11) = (12.0 * u - 6.0, 6.0 * u - 4.0, 6.0 - 12.0 * u, 6.0 * u - 2.0);
    let mut out = PlanSample {
        position: [0.0; 3],
        velocity: [0.0; 3],
        force: [0.0; 3],
        acceleration: [0.0; 3],
    };
    for i in 0..3 {
        out.position[i] = h00 * p0[i] + h10 * dt * v0[i] + h01 * p1[i] + h11 * dt * v1[i];
        out.velocity[i] = (d00 * p0[i] + d01 * p1[i]) / dt + d10 * v0[i] + d11 * v1[i];
        out.acceleration[i] =
            (a00 * p0[i] + a01 * p1[i]) / (dt * dt) + (a10 * v0[i] + a11 * v1[i]) / dt;
        out.force[i] = (1.0 - u) * f0[i] + u * f1[i];
    }
    out
}
