//! The force–displacement loops of paper Fig. 2 against the exact oracles (REFERENCES.md):
//! loading slope, yield force, unloading slope, residual displacement, dissipated work.

use knead_model::Element;
use knead_model::joint_law::{JointLaw, cycle_path, simulate_path};

const TOL: f64 = 1e-9;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

fn law(element: Element, k: f64, k2: f64, fy: f64) -> JointLaw {
    JointLaw {
        element,
        k,
        k2,
        yield_force: fy,
    }
}

/// Work done on the joint over the samples (trapezoid: exact for continuous piecewise-linear
/// force laws sampled at every breakpoint).
fn work(samples: &[(f64, f64)]) -> f64 {
    samples
        .windows(2)
        .map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0))
        .sum()
}

#[test]
fn elastic_is_a_line_through_the_origin() {
    let l = law(Element::Spring, 100.0, 0.0, 0.0);
    let s = simulate_path(l, &cycle_path(&l, 0.2, 1, 10)).unwrap();
    for (u, f) in &s {
        assert!((f - 100.0 * u).abs() <= TOL * 20.0);
    }
    assert!(work(&s).abs() <= 1e-12);
}

#[test]
fn series_oracle() {
    let (k, fy, a) = (100.0, 5.0, 0.2);
    let uy = fy / k;
    let l = law(Element::Series, k, 0.0, fy);
    let path = cycle_path(&l, a, 1, 20);
    let s = simulate_path(l, &path).unwrap();
    // Loading: slope k up to u_y, then F_y.
    let first_peak = s.iter().position(|(u, _)| *u == a).unwrap();
    for (u, f) in &s[..=first_peak] {
        let expected = if *u <= uy { k * u } else { fy };
        assert!(
            (f - expected).abs() <= TOL * fy,
            "loading u={u}: {f} vs {expected}"
        );
    }
    assert!(
        s.iter().any(|(u, f)| *u == uy && rel(*f, fy) <= TOL),
        "a sample on the yield point"
    );
    // Unloading from +A: slope k until −F_y, residual displacement A − u_y at F = 0.
    let trough = first_peak + s[first_peak..].iter().position(|(u, _)| *u == -a).unwrap();
    for (u, f) in &s[first_peak..=trough] {
        let expected = (fy - k * (a - u)).max(-fy);
        assert!(
            (f - expected).abs() <= TOL * fy,
            "unloading u={u}: {f} vs {expected}"
        );
    }
    let residual = a - uy;
    let zero = s[first_peak..trough]
        .windows(2)
        .find(|w| w[0].1 >= 0.0 && w[1].1 <= 0.0)
        .map(|w| w[0].0 + (w[1].0 - w[0].0) * w[0].1 / (w[0].1 - w[1].1))
        .unwrap();
    assert!(
        rel(zero, residual) <= TOL,
        "residual displacement {zero} vs {residual}"
    );
    // Work over one full cycle +A → −A → +A: 4 F_y (A − u_y).
    let back = trough + s[trough..].iter().position(|(u, _)| *u == a).unwrap();
    let w = work(&s[first_peak..=back]);
    assert!(rel(w, 4.0 * fy * (a - uy)) <= TOL, "dissipated {w}");
}

#[test]
fn hardening_oracle() {
    let (k, k2, fy, um) = (100.0, 20.0, 5.0, 0.2);
    let uy = fy / k;
    let l = law(Element::Hardening, k, k2, fy);
    let s = simulate_path(l, &cycle_path(&l, um, 1, 20)).unwrap();
    let peak = s.iter().position(|(u, _)| *u == um).unwrap();
    for (u, f) in &s[..=peak] {
        let expected = if *u <= uy { (k + k2) * u } else { fy + k2 * u };
        assert!(
            (f - expected).abs() <= TOL * 9.0,
            "u={u}: {f} vs {expected}"
        );
    }
    assert!(rel(s[peak].1, 9.0) <= TOL, "F(u_m) = 9: {}", s[peak].1);
    // Unloading slope k + k₂; residual displacement 0.125.
    let after = &s[peak..];
    let zero = after
        .windows(2)
        .find(|w| w[0].1 >= 0.0 && w[1].1 <= 0.0)
        .map(|w| w[0].0 + (w[1].0 - w[0].0) * w[0].1 / (w[0].1 - w[1].1))
        .unwrap();
    assert!(rel(zero, 0.125) <= TOL, "residual {zero}");
    for w in after.windows(2).take_while(|w| w[1].1 > -fy + k2 * w[1].0) {
        let slope = (w[1].1 - w[0].1) / (w[1].0 - w[0].0);
        assert!(rel(slope, k + k2) <= 1e-7, "unloading slope {slope}");
    }
}

#[test]
fn slider_and_parallel_resist_with_the_yield_force() {
    let (k, fy, a) = (100.0, 5.0, 0.2);
    for (element, spring) in [(Element::Slider, 0.0), (Element::Parallel, k)] {
        let l = law(element, spring, 0.0, fy);
        let path = cycle_path(&l, a, 2, 10);
        let s = simulate_path(l, &path).unwrap();
        for w in s.windows(2) {
            let (u0, _) = w[0];
            let (u1, f1) = w[1];
            let dir = (u1 - u0).signum();
            let expected = spring * u1 + dir * fy;
            assert!(
                (f1 - expected).abs() <= TOL * (fy + spring * a),
                "{element:?} u={u1}: {f1} vs {expected}"
            );
        }
    }
}

#[test]
fn zero_yield_force_slider_is_free() {
    let l = law(Element::Series, 100.0, 0.0, 0.0);
    let s = simulate_path(l, &cycle_path(&l, 0.1, 1, 5)).unwrap();
    assert!(s.iter().all(|(_, f)| f.abs() <= 1e-12));
}
