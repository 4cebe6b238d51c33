//! The physical model of a scene: the network, the end-effector sphere, the table, friction,
//! gravity and the time step; and its state.
//!
//! State layout (documented once, used by the step and the LCS): generalised coordinates
//! q ∈ R^{3N+3} are the N vertex positions (vertex i at 3i..3i+3) followed by the EE centre
//! (3N..3N+3); velocities v likewise; then one plastic slip per series/hardening joint, in
//! joint order ([`Network::slip_joints`]).

use crate::network::Network;

/// Everything the step needs besides the state.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// The dough network.
    pub network: Network,
    /// EE sphere radius (m).
    pub ee_radius: f64,
    /// EE effective mass (kg); its gravity is compensated (as a Franka's is).
    pub ee_mass: f64,
    /// Table plane height (m), normal +z.
    pub table_height: f64,
    /// Vertex–table friction coefficient.
    pub table_friction: f64,
    /// EE–vertex friction coefficient.
    pub ee_friction: f64,
    /// Friction directions per contact (even: ± pairs), the n_f of paper eq. (4).
    pub friction_directions: usize,
    /// Gravity (m/s²).
    pub gravity: [f64; 3],
    /// Time step (s).
    pub dt: f64,
}

/// Positions, velocities and plastic slips.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Vertex positions then the EE position (3N + 3).
    pub q: Vec<f64>,
    /// Velocities, same layout.
    pub v: Vec<f64>,
    /// Plastic slip of each series/hardening joint (m).
    pub slip: Vec<f64>,
}

impl World {
    /// Vertices.
    pub fn vertices(&self) -> usize {
        self.network.len()
    }

    /// Generalised coordinates: 3N + 3.
    pub fn dofs(&self) -> usize {
        3 * self.network.len() + 3
    }

    /// The rest state with the EE at `ee`.
    pub fn rest_state(&self, ee: [f64; 3]) -> State {
        let mut q = Vec::with_capacity(self.dofs());
        for v in &self.network.vertices {
            q.extend_from_slice(v);
        }
        q.extend_from_slice(&ee);
        State {
            q,
            v: vec![0.0; self.dofs()],
            slip: vec![0.0; self.network.slip_joints().len()],
        }
    }

    /// Mass of generalised coordinate i.
    pub fn mass_of(&self, i: usize) -> f64 {
        let n = self.network.len();
        if i < 3 * n {
            self.network.masses[i / 3]
        } else {
            self.ee_mass
        }
    }
}

/// Which external contacts the LCP models.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ContactSet {
    /// Vertices paired with the EE sphere.
    pub ee_vertex: Vec<usize>,
    /// Surface faces (indices into [`Network::surface`](crate::Network::surface)) paired
    /// with the EE sphere: the contact is at the face's point nearest the sphere's centre.
    pub ee_face: Vec<usize>,
    /// Vertices paired with the table.
    pub table: Vec<usize>,
}

impl ContactSet {
    /// Every EE–vertex and vertex–table pair.
    pub fn all(world: &World) -> ContactSet {
        let n = world.vertices();
        ContactSet {
            ee_vertex: (0..n).collect(),
            ee_face: Vec::new(),
            table: (0..n).collect(),
        }
    }

    /// Number of contacts.
    pub fn len(&self) -> usize {
        self.ee_vertex.len() + self.ee_face.len() + self.table.len()
    }

    /// True when no contact is modelled.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
