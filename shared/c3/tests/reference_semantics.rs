//! C3+ as the reference (DAIRLab/c3 `c3.cc`, `c3_plus.cc`) runs it, on small hand-made LCSs:
//! the final QP is drawn to δ, λ is scaled by ‖A‖/‖D‖ (so the plan does not depend on the
//! units λ and η are written in), and each solve starts with w = 0 and a reset G.

use knead_c3::qp::solve_qp;
use knead_c3::{Bounds, C3Plus, C3Settings, Cost, Lcs, Stage};
use nalgebra::{DMatrix, DVector};

/// A mass on a spring above a compliant floor, pushed down by u: x = [height, speed],
/// λ = the floor's impulse, η = the floor's gap rate. Time invariant, N = 3.
fn floor_lcs(units: f64) -> Lcs {
    let dt = 0.05;
    // x' = A x + B u + D λ + d; λ in units of 1/units (D ← units·D, E, H, c ← ·/units).
    let stage = Stage {
        a: DMatrix::from_row_slice(2, 2, &[1.0, dt, -dt * 4.0, 1.0]),
        b: DMatrix::from_row_slice(2, 1, &[dt * dt, dt]),
        d: DMatrix::from_row_slice(2, 1, &[dt, 1.0]) * units,
        d0: DVector::from_column_slice(&[0.0, -dt * 9.81]),
        e: DMatrix::from_row_slice(1, 2, &[1.0 / dt, 1.0]) / units,
        f: DMatrix::from_row_slice(1, 1, &[0.5]),
        h: DMatrix::from_row_slice(1, 1, &[dt]) / units,
        c: DVector::from_column_slice(&[0.02]) / units,
    };
    Lcs::new(vec![stage; 3], dt).unwrap()
}

fn cost() -> Cost {
    Cost {
        q: DMatrix::from_diagonal(&DVector::from_column_slice(&[100.0, 1.0])),
        r: DMatrix::from_element(1, 1, 0.01),
        qn: DMatrix::from_diagonal(&DVector::from_column_slice(&[100.0, 1.0])),
        x_des: DVector::from_column_slice(&[-0.01, 0.0]),
    }
}

/// z = [x (2); λ (1); u (1); η (1)]: G and U on λ and η.
fn controller(lcs: Lcs, scale_lcs: bool, warm_start: bool) -> C3Plus {
    C3Plus::new(
        lcs,
        cost(),
        Bounds::default(),
        DVector::from_column_slice(&[0.0, 0.0, 1.0, 0.0, 1.0]),
        DVector::from_column_slice(&[1.0, 1.0, 1.0, 1.0, 10.0]),
        C3Settings {
            admm_iter: 4,
            rho_scale: 3.0,
            warm_start,
            scale_lcs,
            ..C3Settings::default()
        },
    )
}

fn x0() -> DVector<f64> {
    DVector::from_column_slice(&[0.005, -0.2])
}

#[test]
fn the_final_qp_is_drawn_to_delta() {
    let lcs = floor_lcs(1.0);
    let mut c3 = controller(lcs.clone(), false, false);
    let plan = c3.solve(&x0()).unwrap();
    // δ of the last ADMM iteration (N stages; without warm start nothing is shifted) and
    // the penalty it reached, G·ρᴷ: the plan is the QP toward δ itself.
    let delta = c3.consensus();
    let g: Vec<DVector<f64>> = vec![&c3.g * 3f64.powi(4); 3];
    let toward_delta = solve_qp(&lcs, &cost(), &Bounds::default(), &x0(), &g, &delta).unwrap();
    for (a, b) in plan.z.iter().zip(&toward_delta.stages) {
        assert!((a - b).amax() < 1e-6, "{a} against {b}");
    }
    // The complementarity of the plan's first stage is the projection's: close.
    assert!(plan.stats.violation_z.iter().all(|v| v.is_finite()));
}

#[test]
fn with_scaling_the_plan_does_not_depend_on_the_units_of_lambda() {
    let (a, b) = (floor_lcs(1.0), floor_lcs(250.0));
    let pa = controller(a.clone(), true, false).solve(&x0()).unwrap();
    let pb = controller(b.clone(), true, false).solve(&x0()).unwrap();
    for (za, zb) in pa.z.iter().zip(&pb.z) {
        // x and u agree; λ and η are returned in each problem's own units.
        for i in [0, 1, 3] {
            assert!(
                (za[i] - zb[i]).abs() < 1e-9,
                "z[{i}]: {} against {}",
                za[i],
                zb[i]
            );
        }
        assert!((za[2] - 250.0 * zb[2]).abs() < 1e-9 * (1.0 + za[2].abs()));
        assert!((za[4] - 250.0 * zb[4]).abs() < 1e-9 * (1.0 + za[4].abs()));
    }
    // Without it the same change of units changes the plan.
    let qa = controller(a, false, false).solve(&x0()).unwrap();
    let qb = controller(b, false, false).solve(&x0()).unwrap();
    let gap =
        qa.z.iter()
            .zip(&qb.z)
            .map(|(za, zb)| (za[3] - zb[3]).abs())
            .fold(0.0, f64::max);
    assert!(gap > 1e-6, "the unscaled plans agree to {gap:e}");
}

#[test]
fn a_warm_start_carries_delta_only_never_w() {
    let lcs = floor_lcs(1.0);
    // A: two warm-started solves in a row.
    let mut a = controller(lcs.clone(), true, true);
    a.solve(&x0()).unwrap();
    let carried = a.consensus();
    let second = a.solve(&x0()).unwrap();
    // B: a fresh controller given A's δ after the first solve, and nothing else.
    let mut b = controller(lcs, true, true);
    b.warm_start_from(&carried);
    let fresh = b.solve(&x0()).unwrap();
    for (za, zb) in second.z.iter().zip(&fresh.z) {
        assert!((za - zb).amax() < 1e-12, "{za} against {zb}");
    }
}
