//! FR3 / Panda forward kinematics and the geometric Jacobian at the flange, from the modified
//! (Craig) Denavit–Hartenberg parameters Franka publishes. The torque law uses the robot's own
//! model (it knows the configured end effector); this is the independent check of it: at start
//! the bridge compares its flange with the robot's and warns of a gap.

use nalgebra::{Matrix4, SMatrix, Vector3};

/// (a_{i−1}, d_i, α_{i−1}) of joints 1 … 7, then the flange (m, rad).
const DH: [(f64, f64, f64); 8] = {
    use std::f64::consts::FRAC_PI_2 as H;
    [
        (0.0, 0.333, 0.0),
        (0.0, 0.0, -H),
        (0.0, 0.316, H),
        (0.0825, 0.0, H),
        (-0.0825, 0.384, -H),
        (0.0, 0.0, H),
        (0.088, 0.0, H),
        (0.0, 0.107, 0.0),
    ]
};

/// T = RotX(α) · TransX(a) · RotZ(θ) · TransZ(d).
fn link(a: f64, d: f64, alpha: f64, theta: f64) -> Matrix4<f64> {
    let (sa, ca) = alpha.sin_cos();
    let (st, ct) = theta.sin_cos();
    Matrix4::new(
        ct,
        -st,
        0.0,
        a,
        st * ca,
        ct * ca,
        -sa,
        -sa * d,
        st * sa,
        ct * sa,
        ca,
        ca * d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// The base-to-flange transform at joint angles `q`.
pub fn flange_pose(q: &[f64; 7]) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    for (i, &(a, d, alpha)) in DH.iter().enumerate() {
        t *= link(a, d, alpha, if i < 7 { q[i] } else { 0.0 });
    }
    t
}

/// The geometric Jacobian of the flange in the base frame (rows: v, ω).
pub fn flange_jacobian(q: &[f64; 7]) -> SMatrix<f64, 6, 7> {
    let mut frames = [Matrix4::identity(); 8];
    let mut t = Matrix4::identity();
    for (i, &(a, d, alpha)) in DH.iter().enumerate() {
        t *= link(a, d, alpha, if i < 7 { q[i] } else { 0.0 });
        frames[i] = t;
    }
    let p: Vector3<f64> = frames[7].fixed_view::<3, 1>(0, 3).into();
    let mut j = SMatrix::<f64, 6, 7>::zeros();
    for i in 0..7 {
        let z: Vector3<f64> = frames[i].fixed_view::<3, 1>(0, 2).into();
        let o: Vector3<f64> = frames[i].fixed_view::<3, 1>(0, 3).into();
        let v = z.cross(&(p - o));
        for r in 0..3 {
            j[(r, i)] = v[r];
            j[(3 + r, i)] = z[r];
        }
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_robot_model_of_franka_rs() {
        let model = franka::Model::native_fer();
        let mut rng = 0x9e37_79b9_u64;
        for _ in 0..200 {
            let mut q = [0.0; 7];
            for v in q.iter_mut() {
                rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1);
                *v = ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 3.0;
            }
            let state = franka::RobotState {
                q,
                ..Default::default()
            };
            let theirs = Matrix4::from_column_slice(&model.pose(franka::Frame::Flange, &state));
            let ours = flange_pose(&q);
            assert!((theirs - ours).norm() < 1e-9, "q {q:?}\n{theirs}\n{ours}");
            let jt = SMatrix::<f64, 6, 7>::from_column_slice(
                &model.zero_jacobian(franka::Frame::Flange, &state),
            );
            assert!((jt - flange_jacobian(&q)).norm() < 1e-9, "q {q:?}");
        }
    }
}
