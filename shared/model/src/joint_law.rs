//! One joint between two particles, one fixed and the other moved kinematically along the
//! joint: the force–displacement laws of paper Fig. 2, computed with the same complementarity
//! rows as in the network step (σ±, γ of eq. 5, series compliance 1/(kΔt²)), solved by
//! knead-lcp. The laws are rate independent, so the step size may vary from sample to sample;
//! [`cycle_path`] puts samples exactly on every yield and reversal point.

use knead_lcp::{LcpSettings, LcpSolver, LcpStatus};

use crate::network::Element;

/// A joint's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLaw {
    /// Element type.
    pub element: Element,
    /// Main spring (N/m).
    pub k: f64,
    /// Parallel spring of `hardening` (N/m).
    pub k2: f64,
    /// Yield force (N).
    pub yield_force: f64,
}

impl JointLaw {
    /// Displacement at first yield (∞ for a pure spring, 0 for rigid–plastic sliders).
    pub fn yield_displacement(&self) -> f64 {
        match self.element {
            Element::Spring => f64::INFINITY,
            Element::Slider | Element::Parallel => 0.0,
            Element::Series | Element::Hardening => self.yield_force / self.k,
        }
    }

    fn direct(&self) -> f64 {
        match self.element {
            Element::Spring | Element::Parallel => self.k,
            Element::Hardening => self.k2,
            _ => 0.0,
        }
    }
}

/// The joint's state along a prescribed path.
pub struct JointSim {
    law: JointLaw,
    u: f64,
    slip: f64,
    solver: LcpSolver,
}

/// A joint step failed (only with invalid constants).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the joint LCP ended {0}")]
pub struct JointStepError(pub LcpStatus);

impl JointSim {
    /// At displacement 0, no slip.
    pub fn new(law: JointLaw) -> Self {
        JointSim {
            law,
            u: 0.0,
            slip: 0.0,
            solver: LcpSolver::new(3, LcpSettings::default()).expect("valid"),
        }
    }

    /// Moves to displacement `u_next` over a step `dt`; returns the tension the joint exerts
    /// (N, positive pulls the particles together).
    pub fn move_to(&mut self, u_next: f64, dt: f64) -> Result<f64, JointStepError> {
        let law = self.law;
        let rate = (u_next - self.u) / dt;
        let mut tension = law.direct() * u_next;
        if law.element.is_plastic() {
            let c = if law.element.has_slip() {
                1.0 / (law.k * dt * dt)
            } else {
                0.0
            };
            let elastic = if law.element.has_slip() {
                (self.u - self.slip) / dt
            } else {
                0.0
            };
            let r = rate + elastic;
            let m = [c, -c, 1.0, -c, c, 1.0, -1.0, -1.0, 0.0];
            let q = [r, -r, dt * law.yield_force];
            let report = self.solver.solve_raw(3, &m, &q, None).expect("size 3 fits");
            if report.status != LcpStatus::Solved {
                return Err(JointStepError(report.status));
            }
            let z = self.solver.z();
            let push = z[0] - z[1];
            tension -= push / dt;
            if law.element.has_slip() {
                let sliding = r + c * push;
                self.slip += dt * sliding;
            }
        }
        self.u = u_next;
        Ok(tension)
    }

    /// Current plastic slip (series, hardening).
    pub fn slip(&self) -> f64 {
        self.slip
    }
}

/// Displacement samples for `cycles` cycles 0 → +A → −A → … → 0 (the last cycle ends back
/// at 0 after unloading from +A), with `steps` samples per quarter cycle plus every yield and
/// reversal point of `law` exactly.
pub fn cycle_path(law: &JointLaw, amplitude: f64, cycles: usize, steps: usize) -> Vec<f64> {
    let uy = law.yield_displacement();
    let mut turns = vec![0.0];
    for _ in 0..cycles {
        turns.extend([amplitude, -amplitude]);
    }
    turns.extend([amplitude, 0.0]);
    let mut out = vec![0.0];
    let mut first = true;
    for w in turns.windows(2) {
        let (from, to) = (w[0], w[1]);
        let dir = (to - from).signum();
        let mut points: Vec<f64> = (1..=2 * steps)
            .map(|i| from + (to - from) * i as f64 / (2 * steps) as f64)
            .collect();
        if uy.is_finite() && uy > 0.0 {
            // Yield after a reversal at `from`: the elastic range is 2 u_y, u_y on first loading.
            let y = if first { uy } else { from + dir * 2.0 * uy };
            if (y - from) * dir > 0.0 && (to - y) * dir > 0.0 {
                points.push(y);
            }
        }
        points.sort_by(|a, b| ((a - from) * dir).total_cmp(&((b - from) * dir)));
        points.dedup_by(|a, b| (*a - *b).abs() <= 1e-15 * amplitude.abs().max(1.0));
        out.extend(points);
        first = false;
    }
    out
}

/// Simulates `law` along `path` (first sample 0), returning (u, tension) per sample.
pub fn simulate_path(law: JointLaw, path: &[f64]) -> Result<Vec<(f64, f64)>, JointStepError> {
    let mut sim = JointSim::new(law);
    let mut out = vec![(path[0], 0.0)];
    for &u in &path[1..] {
        // Rate independence: any positive dt gives the same forces.
        out.push((u, sim.move_to(u, 1e-3)?));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_loads_elastically_then_yields() {
        let law = JointLaw {
            element: Element::Series,
            k: 100.0,
            k2: 0.0,
            yield_force: 5.0,
        };
        let mut sim = JointSim::new(law);
        assert!((sim.move_to(0.02, 1.0).unwrap() - 2.0).abs() < 1e-12);
        assert!((sim.move_to(0.05, 1.0).unwrap() - 5.0).abs() < 1e-12);
        assert!((sim.move_to(0.2, 1.0).unwrap() - 5.0).abs() < 1e-12);
        assert!((sim.slip() - 0.15).abs() < 1e-12);
    }
}
