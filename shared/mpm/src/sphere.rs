//! The end-effector sphere: a rigid ball two-way coupled to the dough through the grid, driven
//! kinematically, by Cartesian impedance (the bridge's law, as a Franka applies it), or free.

/// How the sphere moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SphereDrive {
    /// Prescribed velocity (m/s): the contact force is measured but does not move the sphere.
    Kinematic {
        /// Velocity.
        velocity: [f64; 3],
    },
    /// F = K(p_d − p) + D(v_d − v) + f_ff per axis, plus the contact force.
    Impedance(ImpedanceTarget),
    /// Only contact (and gravity unless compensated).
    Free,
}

/// The target of an impedance drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpedanceTarget {
    /// p_d (m).
    pub position: [f64; 3],
    /// v_d (m/s).
    pub velocity: [f64; 3],
    /// K (N/m) per axis.
    pub stiffness: [f64; 3],
    /// D (N·s/m) per axis.
    pub damping: [f64; 3],
    /// f_ff (N).
    pub feedforward: [f64; 3],
}

impl ImpedanceTarget {
    /// The drive force at state (p, v).
    pub fn force(&self, p: &[f64; 3], v: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| {
            self.stiffness[i] * (self.position[i] - p[i])
                + self.damping[i] * (self.velocity[i] - v[i])
                + self.feedforward[i]
        })
    }
}

/// The sphere's state and parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Radius (m).
    pub radius: f64,
    /// Effective mass (kg).
    pub mass: f64,
    /// Centre (m).
    pub position: [f64; 3],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
    /// Coulomb friction of the dough on the sphere.
    pub friction: f64,
    /// The drive.
    pub drive: SphereDrive,
    /// Gravity is cancelled by the robot's controller (a Franka compensates it): true for the
    /// end effector, false for a free ball resting on the dough.
    pub gravity_compensated: bool,
}

impl Sphere {
    /// One semi-implicit Euler step under `contact` (N, the dough's force on the sphere).
    pub(crate) fn integrate(&mut self, contact: [f64; 3], gravity: [f64; 3], dt: f64) {
        let drive = match self.drive {
            SphereDrive::Kinematic { velocity } => {
                self.velocity = velocity;
                for (p, v) in self.position.iter_mut().zip(velocity) {
                    *p += dt * v;
                }
                return;
            }
            SphereDrive::Impedance(target) => target.force(&self.position, &self.velocity),
            SphereDrive::Free => [0.0; 3],
        };
        let g = if self.gravity_compensated {
            [0.0; 3]
        } else {
            gravity
        };
        for i in 0..3 {
            self.velocity[i] += dt * ((drive[i] + contact[i]) / self.mass + g[i]);
            self.position[i] += dt * self.velocity[i];
        }
    }
}
