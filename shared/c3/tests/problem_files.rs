//! LCS problem files: the shipped cart-pole loads and balances, the hover lands, the pusher
//! pushes; malformed files each give one
//! clear error naming the file and the key.

use std::path::PathBuf;

use knead_c3::{C3Plus, load_problem};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn the_shipped_cartpole_file_balances() {
    let p = load_problem(&root().join("shared/c3/problems/cartpole_softwalls.json")).unwrap();
    let mut c3 = C3Plus::new(p.lcs.clone(), p.cost, p.bounds, p.g, p.u_weight, p.settings);
    let mut x = p.x0;
    for _ in 0..1000 {
        let plan = c3.solve(&x).unwrap();
        x = p.lcs.simulate(0, &x, &plan.u0).unwrap().0;
    }
    assert!(x.iter().all(|v| v.abs() <= 0.1), "{x:?}");
}

/// K closed-loop steps of a shipped problem; the final state and the largest |x_0|.
fn run_shipped(name: &str, steps: usize) -> (nalgebra::DVector<f64>, Vec<nalgebra::DVector<f64>>) {
    let p = load_problem(&root().join("shared/c3/problems").join(name)).unwrap();
    let mut c3 = C3Plus::new(p.lcs.clone(), p.cost, p.bounds, p.g, p.u_weight, p.settings);
    let mut x = p.x0;
    let mut path = vec![x.clone()];
    for k in 0..steps {
        let plan = c3.solve(&x).unwrap();
        x = p
            .lcs
            .simulate(k.min(p.lcs.horizon() - 1), &x, &plan.u0)
            .unwrap()
            .0;
        path.push(x.clone());
    }
    (x, path)
}

#[test]
fn the_shipped_hover_file_lands_on_the_floor() {
    let (x, path) = run_shipped("hover_over_floor.json", 300);
    assert!(
        x[0].abs() < 0.005 && x[1].abs() < 1e-3,
        "rests on the floor: {x:?}"
    );
    assert!(
        path.iter().all(|x| x[0] > -0.005),
        "never deep in the floor"
    );
}

#[test]
fn the_shipped_pusher_file_closes_the_gap_and_pushes() {
    // Documented in shared/c3/problems/README.md: it pushes, then overshoots (push only).
    let (x, path) = run_shipped("pusher_box.json", 600);
    assert!(x[1] > 0.3, "the box was pushed past its target: {x:?}");
    assert!(
        path.iter().all(|x| x[1] - x[0] > 0.0),
        "the pusher never passes through the box"
    );
}

#[test]
fn malformed_problem_files_name_file_and_key() {
    for (file, needle) in [
        ("lcs_unknown_key.json", "Z: unknown key"),
        ("lcs_wrong_shape_B.json", "B: expected 4 rows, got 3"),
        ("lcs_wrong_type_N.json", "N: expected an integer"),
        ("lcs_negative_dt.json", "dt: expected a positive time step"),
        ("lcs_G_length.json", "G: expected 9 entries, got 2"),
        (
            "lcs_bad_qn.json",
            "QN: expected a matrix, a diagonal or \"dare\"",
        ),
        (
            "lcs_not_psd_q.json",
            "Q: expected a positive semidefinite weight",
        ),
        ("lcs_bounded_u_without_g.json", "G[6]: u is bounded"),
        ("lcs_bad_projection.json", "options.projection"),
        (
            "lcs_time_varying_wrong_count.json",
            "A: a time-varying A needs N = 5 matrices, got 2",
        ),
        (
            "lcs_not_stabilisable.json",
            "QN: the Riccati iteration diverges",
        ),
        ("lcs_truncated.json", "lcs_truncated.json:1:"),
        ("lcs_nan.json", "lcs_nan.json:"),
    ] {
        let path = root().join("tests/data/bad").join(file);
        let err = load_problem(&path).expect_err(file).to_string();
        assert!(err.contains(file), "{file}: does not name the file: {err}");
        assert!(
            err.contains(needle),
            "{file}: expected `{needle}` in: {err}"
        );
    }
}
