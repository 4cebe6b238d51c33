//! A nodal network: point masses joined by elastoplastic elements (paper §IV, Fig. 2).

/// The element joining two vertices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Element {
    /// A linear spring k.
    Spring,
    /// A rigid–perfectly plastic slider: no motion along the joint until |F| = F_y.
    Slider,
    /// Spring ∥ slider.
    Parallel,
    /// Spring in series with a slider: a compliant slider whose plastic slip is one extra
    /// state of the joint (paper §IV-B).
    Series,
    /// A series element ∥ a second spring k₂: linear kinematic hardening.
    Hardening,
}

impl Element {
    /// Parses the scene-file name.
    pub fn from_name(name: &str) -> Option<Element> {
        Some(match name {
            "spring" => Element::Spring,
            "slider" => Element::Slider,
            "parallel" => Element::Parallel,
            "series" => Element::Series,
            "hardening" => Element::Hardening,
            _ => return None,
        })
    }

    /// The scene-file name.
    pub fn name(self) -> &'static str {
        match self {
            Element::Spring => "spring",
            Element::Slider => "slider",
            Element::Parallel => "parallel",
            Element::Series => "series",
            Element::Hardening => "hardening",
        }
    }

    /// Has a plastic slider (and so a complementarity pair σ, γ).
    pub fn is_plastic(self) -> bool {
        !matches!(self, Element::Spring)
    }

    /// Has an implicit spring acting directly between the vertices (in M + h²K): the spring
    /// of `spring` and `parallel`, the k₂ of `hardening`.
    pub fn has_direct_spring(self) -> bool {
        matches!(
            self,
            Element::Spring | Element::Parallel | Element::Hardening
        )
    }

    /// Carries a plastic slip state (series and hardening).
    pub fn has_slip(self) -> bool {
        matches!(self, Element::Series | Element::Hardening)
    }
}

/// One joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// First vertex.
    pub a: usize,
    /// Second vertex.
    pub b: usize,
    /// Element type.
    pub element: Element,
    /// Stiffness of the element's main spring (N/m): the spring of `spring`/`parallel`, the
    /// series spring of `series`/`hardening`.
    pub k: f64,
    /// Stiffness of the parallel spring of `hardening` (N/m); 0 otherwise.
    pub k2: f64,
    /// Yield force of the slider (N).
    pub yield_force: f64,
    /// Rest length (m).
    pub rest_length: f64,
}

impl Joint {
    /// Stiffness of the spring acting directly between the vertices.
    pub fn direct_stiffness(&self) -> f64 {
        match self.element {
            Element::Spring | Element::Parallel => self.k,
            Element::Hardening => self.k2,
            Element::Slider | Element::Series => 0.0,
        }
    }
}

/// Vertices (with masses) and joints.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// Rest positions (m).
    pub vertices: Vec<[f64; 3]>,
    /// Vertex masses (kg).
    pub masses: Vec<f64>,
    /// Joints.
    pub joints: Vec<Joint>,
    /// The body's boundary as triangles of vertex indices, counter-clockwise seen from
    /// outside (faces of exactly one tetrahedron); empty for a network given by its joints,
    /// which has no faces. The sphere can touch a face anywhere (an EE–face contact), not
    /// only at the vertices: between vertices the dough is not empty space.
    pub surface: Vec<[usize; 3]>,
}

impl Network {
    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    /// True without vertices.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// Indices of the joints that carry a slip state, in order: slip state i belongs to
    /// joint `slip_joints()[i]`.
    pub fn slip_joints(&self) -> Vec<usize> {
        (0..self.joints.len())
            .filter(|&j| self.joints[j].element.has_slip())
            .collect()
    }

    /// Indices of the plastic joints (each one σ pair and one γ in the LCP).
    pub fn plastic_joints(&self) -> Vec<usize> {
        (0..self.joints.len())
            .filter(|&j| self.joints[j].element.is_plastic())
            .collect()
    }

    /// Total mass.
    pub fn total_mass(&self) -> f64 {
        self.masses.iter().sum()
    }

    /// This network with the slip joints not in `keep` frozen at their current slip: a
    /// frozen `series` joint becomes a `spring` of the same k with rest length l₀ + s, a
    /// frozen `hardening` joint one spring k + k₂ with the rest length of its two springs'
    /// balance, (k (l₀ + s) + k₂ l₀)/(k + k₂). It then carries exactly the force it carried,
    /// elastically, as long as the model does not take it past its yield force, and needs
    /// neither its slip state nor its three LCP unknowns. Sliders and parallel elements have
    /// no elastic form and are always kept. `slips` holds one slip per slip joint
    /// ([`Network::slip_joints`]); returns the network and the slips of the joints kept, in
    /// the new network's slip order.
    pub fn freeze_joints(
        &self,
        keep: impl Fn(usize) -> bool,
        slips: &[f64],
    ) -> (Network, Vec<f64>) {
        let mut out = self.clone();
        let mut kept = Vec::new();
        let mut slot = 0;
        for (j, joint) in out.joints.iter_mut().enumerate() {
            if !joint.element.has_slip() {
                continue;
            }
            let s = slips[slot];
            slot += 1;
            if keep(j) {
                kept.push(s);
                continue;
            }
            let (k, k2, l0) = (joint.k, joint.k2, joint.rest_length);
            joint.rest_length = (k * (l0 + s) + k2 * l0) / (k + k2);
            joint.k = k + k2;
            joint.k2 = 0.0;
            joint.element = Element::Spring;
        }
        (out, kept)
    }
}
