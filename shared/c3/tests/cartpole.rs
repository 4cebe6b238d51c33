//! The reference's end-to-end test (DAIRLab/c3, `c3_cartpole_problem.hpp`): a cart-pole
//! between soft walls, from x₀ = [0.1, −0.5, 0.5, −0.4], 1000 closed-loop steps of C3+
//! (admm_iter 10, rho_scale 2) simulated with Lemke. The reference asserts every |x_i| ≤ 0.1;
//! here both QP paths must end within 5·10⁻⁵ (measured 1.6·10⁻⁵: the README's figure) and
//! agree with each other to 10⁻⁸.

use knead_c3::{Bounds, C3Plus, C3Settings, Cost, Lcs, QpPath, Stage, dare};
use nalgebra::{DMatrix, DVector};

pub fn cartpole() -> (Lcs, Cost) {
    let (mp, mc, len_p, len_com, ks, g, dt) = (0.411, 0.978, 0.6, 0.4267, 100.0, 9.81, 0.01);
    let ac = DMatrix::from_row_slice(
        4,
        4,
        &[
            0.0,
            0.0,
            1.0,
            0.0, //
            0.0,
            0.0,
            0.0,
            1.0, //
            0.0,
            g * mp / mc,
            0.0,
            0.0, //
            0.0,
            g * (mc + mp) / (len_com * mc),
            0.0,
            0.0,
        ],
    );
    let bc = DMatrix::from_column_slice(4, 1, &[0.0, 0.0, 1.0 / mc, 1.0 / (len_com * mc)]);
    let a_coef = -1.0 / mc + len_p / (mc * len_com);
    let b_coef = -1.0 / (mc * len_com) + len_p * (mc + mp) / (mc * mp * len_com * len_com);
    let dc = DMatrix::from_row_slice(
        4,
        2,
        &[0.0, 0.0, 0.0, 0.0, a_coef, -a_coef, b_coef, -b_coef],
    );
    let stage = Stage {
        a: DMatrix::identity(4, 4) + ac * dt,
        b: bc * dt,
        d: dc * dt,
        d0: DVector::zeros(4),
        e: DMatrix::from_row_slice(2, 4, &[-1.0, len_p, 0.0, 0.0, 1.0, -len_p, 0.0, 0.0]),
        f: DMatrix::identity(2, 2) / ks,
        h: DMatrix::zeros(2, 1),
        c: DVector::from_column_slice(&[0.35, 0.35]),
    };
    let q = DMatrix::from_diagonal(&DVector::from_column_slice(&[10.0, 2.0, 1.0, 1.0]));
    let r = DMatrix::identity(1, 1);
    let qn = dare(&stage.a, &stage.b, &q, &r).expect("the cart-pole is stabilisable");
    let lcs = Lcs::new(vec![stage; 5], dt).unwrap();
    (
        lcs,
        Cost {
            q,
            r,
            qn,
            x_des: DVector::zeros(4),
        },
    )
}

#[test]
fn c3plus_balances_the_cartpole_between_soft_walls() {
    let riccati = balance(QpPath::Riccati);
    let clarabel = balance(QpPath::Clarabel);
    let gap = (&riccati - &clarabel).amax();
    assert!(gap <= 1e-8, "the QP paths end {gap:e} apart");
}

/// The state after 1000 closed-loop steps.
fn balance(qp: QpPath) -> DVector<f64> {
    let (lcs, cost) = cartpole();
    // z = [x (4); λ (2); u (1); η (2)]: G on λ and η = 1, U on λ = 1, on η = 1e4.
    let g = DVector::from_column_slice(&[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0]);
    let u = DVector::from_column_slice(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1e4, 1e4]);
    let settings = C3Settings {
        admm_iter: 10,
        rho_scale: 2.0,
        warm_start: true,
        qp,
        // As the reference's cart-pole options (core/test/resources/c3_cartpole_options.yaml).
        scale_lcs: false,
        ..C3Settings::default()
    };
    let mut c3 = C3Plus::new(lcs.clone(), cost, Bounds::default(), g, u, settings);
    let mut x = DVector::from_column_slice(&[0.1, -0.5, 0.5, -0.4]);
    let mut wall_contact = 0;
    for step in 0..1000 {
        let plan = c3.solve(&x).unwrap_or_else(|e| panic!("step {step}: {e}"));
        let (next, lambda) = lcs.simulate(0, &x, &plan.u0).expect("the LCS steps");
        if lambda.amax() > 0.0 {
            wall_contact += 1;
        }
        assert!(next.iter().all(|v| v.is_finite()), "step {step}");
        x = next;
    }
    eprintln!(
        "final state {:?}, {} steps touching a wall",
        x.as_slice(),
        wall_contact
    );
    assert!(wall_contact > 0, "the trajectory uses the walls");
    for (i, v) in x.iter().enumerate() {
        assert!(
            v.abs() <= 5e-5,
            "{qp:?}: |x_{i}| = {} after 1000 steps",
            v.abs()
        );
    }
    x
}
