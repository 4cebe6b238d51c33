//! The rule that re-initialises the plastic state the estimator cannot observe.
//!
//! The estimator sees vertex positions only; a series (or hardening) joint's plastic slip s
//! is hidden. The planner carries it by a **return map over the estimated elongations**:
//! with e = |x_b − x_a| − l₀ the elongation against the joint's original rest length and
//! s_prev the slip of the previous estimate, the elastic part e − s_prev is kept while its
//! spring force k(e − s_prev) stays within the yield force f_y; beyond it the joint has
//! yielded and s = e ∓ f_y/k (the spring at the yield force, the rest taken by the slider).
//! A hardening joint's parallel spring raises the force but not the yield stretch of its
//! series part, so the same rule holds with the series spring's k.
//!
//! So the model starts each plan with the joint forces the estimated shape implies, the
//! yielded joints at the yield surface (ready to slide on), and a block pressed flat and
//! released carries its set instead of springing back in the model. On a scene-time reset
//! (a restarted sim) the slips are zeroed.

use knead_model::network::{Element, Network};

/// The slips of one network's series/hardening joints, updated per estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct PlasticState {
    joints: Vec<usize>,
    slips: Vec<f64>,
}

impl PlasticState {
    /// Zero slips for the slip joints of `network`.
    pub fn new(network: &Network) -> Self {
        let joints = network.slip_joints();
        let slips = vec![0.0; joints.len()];
        PlasticState { joints, slips }
    }

    /// The slips (one per series/hardening joint, in joint order).
    pub fn slips(&self) -> &[f64] {
        &self.slips
    }

    /// Forgets the plastic history.
    pub fn reset(&mut self) {
        self.slips.fill(0.0);
    }

    /// Applies the return map for estimated vertex positions `q` (3 per vertex).
    pub fn update(&mut self, network: &Network, q: &[f64]) {
        for (slot, &j) in self.joints.iter().enumerate() {
            let joint = &network.joints[j];
            let p = |i: usize| [q[3 * i], q[3 * i + 1], q[3 * i + 2]];
            let (a, b) = (p(joint.a), p(joint.b));
            let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
            let e = l - joint.rest_length;
            let k = series_stiffness(joint.element, joint.k);
            let limit = if k > 0.0 { joint.yield_force / k } else { 0.0 };
            let elastic = e - self.slips[slot];
            if elastic > limit {
                self.slips[slot] = e - limit;
            } else if elastic < -limit {
                self.slips[slot] = e + limit;
            }
        }
    }
}

/// The stiffness of the spring in series with the slider.
fn series_stiffness(element: Element, k: f64) -> f64 {
    match element {
        Element::Series | Element::Hardening => k,
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use knead_model::network::Joint;

    fn pair(k: f64, fy: f64) -> Network {
        Network {
            vertices: vec![[0.0; 3], [1.0, 0.0, 0.0]],
            masses: vec![1.0, 1.0],
            joints: vec![Joint {
                a: 0,
                b: 1,
                element: Element::Series,
                k,
                yield_force: fy,
                rest_length: 1.0,
                k2: 0.0,
            }],
            surface: Vec::new(),
        }
    }

    #[test]
    fn elastic_stretch_keeps_the_slip_and_yield_moves_it() {
        // k = 100, f_y = 5: yield stretch 0.05.
        let net = pair(100.0, 5.0);
        let mut s = PlasticState::new(&net);
        s.update(&net, &[0.0, 0.0, 0.0, 1.03, 0.0, 0.0]);
        assert_eq!(s.slips(), &[0.0]);
        s.update(&net, &[0.0, 0.0, 0.0, 1.2, 0.0, 0.0]);
        assert!((s.slips()[0] - 0.15).abs() < 1e-12);
        // Unloading to 1.16 is elastic: the set stays.
        s.update(&net, &[0.0, 0.0, 0.0, 1.16, 0.0, 0.0]);
        assert!((s.slips()[0] - 0.15).abs() < 1e-12);
        // Reverse yield below 1.15 − 0.05.
        s.update(&net, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        assert!((s.slips()[0] - 0.05).abs() < 1e-12);
        s.reset();
        assert_eq!(s.slips(), &[0.0]);
    }
}
