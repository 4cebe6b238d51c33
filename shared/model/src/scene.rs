//! Scene files (TOML): the model part of a scene — material, network, end effector, table,
//! contact and time step. Unknown keys, wrong types and out-of-range values are errors that
//! name the file, the line (for syntax and type errors) and the field.
//!
//! ```toml
//! [material]
//! youngs_modulus = 8000.0   # E (Pa)
//! poisson_ratio = 0.3       # ν (the spring fit uses it; a spring network has ν = 1/4)
//! yield_stress = 800.0      # uniaxial σ_y (Pa)
//! density = 1200.0          # kg/m³
//!
//! [network]
//! shape = "lattice"          # "lattice" (builder) or "explicit"
//! vertices_per_axis = 2      # 2: the paper's 8-vertex / 18-joint cube; or [3, 3, 2]
//! size = [0.06, 0.06, 0.04]  # m
//! min_corner = [-0.03, -0.03, 0.0]
//! element = "series"         # spring | slider | parallel | series | hardening
//! hardening_ratio = 0.2      # k₂ / k for hardening elements
//! # shape = "explicit": vertices = [[x, y, z], …] and tetrahedra = [[a, b, c, d], …]
//!
//! [end_effector]
//! radius = 0.02
//! mass = 1.0
//! position = [0.0, 0.0, 0.08]
//!
//! [table]
//! height = 0.0
//! friction = 0.3
//!
//! [contact]
//! end_effector_friction = 0.2
//! friction_directions = 4
//!
//! [dynamics]
//! dt = 0.01
//! gravity = [0.0, 0.0, -9.81]
//! ```

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::builders::{BuildError, Material, from_tetrahedra, lattice};
use crate::network::Element;
use crate::world::World;

/// A scene file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown key or a wrong type.
    #[error("{path}:{line}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// The parser's message (names the key).
        message: String,
    },
    /// A value out of range or inconsistent.
    #[error("{path}: {field}: {message}")]
    Field {
        /// The file.
        path: PathBuf,
        /// Dotted field name.
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// Errors naming the scene file and a field.
pub(crate) struct Check<'a>(pub(crate) &'a Path);

impl Check<'_> {
    pub(crate) fn field(&self, field: &str, message: String) -> SceneError {
        SceneError::Field {
            path: self.0.to_path_buf(),
            field: field.to_string(),
            message,
        }
    }

    pub(crate) fn positive(&self, name: &str, v: f64) -> Result<(), SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.field(name, format!("expected a positive number, got {v}")))
        }
    }

    pub(crate) fn non_negative(&self, name: &str, v: f64) -> Result<(), SceneError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.field(name, format!("expected a number ≥ 0, got {v}")))
        }
    }

    pub(crate) fn finite3(&self, name: &str, v: [f64; 3]) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.field(name, format!("expected three finite numbers, got {v:?}")))
        }
    }
}

/// `[material]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// E (Pa).
    pub youngs_modulus: f64,
    /// ν.
    pub poisson_ratio: f64,
    /// σ_y (Pa).
    pub yield_stress: f64,
    /// kg/m³.
    pub density: f64,
}

/// `[network]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkSpec {
    /// "lattice" or "explicit".
    pub shape: String,
    /// Lattice: vertices per axis, one count for all three (2 = the cube) or
    /// `[n_x, n_y, n_z]` (e.g. `[3, 3, 2]`: a two-layer slab with 9 top vertices).
    pub vertices_per_axis: Option<PerAxis>,
    /// Lattice: box size (m).
    pub size: Option<[f64; 3]>,
    /// Lattice: minimum corner (m).
    pub min_corner: Option<[f64; 3]>,
    /// Element type of every joint.
    pub element: String,
    /// k₂ / k of hardening elements.
    #[serde(default)]
    pub hardening_ratio: f64,
    /// Factor on every joint stiffness from the formulas (`knead model identify` fits it to
    /// MPM compression); default 1.
    #[serde(default = "one")]
    pub stiffness_scale: f64,
    /// Factor on every joint yield force from eq. (8) (identified likewise); default 1.
    #[serde(default = "one")]
    pub yield_scale: f64,
    /// Explicit: vertex positions (m).
    pub vertices: Option<Vec<[f64; 3]>>,
    /// Explicit: tetrahedra as vertex indices (joints and constants from E by the fit).
    pub tetrahedra: Option<Vec<[usize; 4]>>,
    /// Explicit, instead of tetrahedra: the joints with their own constants.
    pub joints: Option<Vec<JointSpec>>,
    /// Explicit joints: vertex masses (kg).
    pub masses: Option<Vec<f64>>,
}

/// `network.vertices_per_axis`: one count for every axis, or one per axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum PerAxis {
    /// The same count along x, y and z.
    All(usize),
    /// `[n_x, n_y, n_z]`.
    Each([usize; 3]),
}

impl PerAxis {
    /// The three counts.
    pub fn counts(self) -> [usize; 3] {
        match self {
            PerAxis::All(n) => [n; 3],
            PerAxis::Each(c) => c,
        }
    }
}

/// One explicit joint.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// First vertex.
    pub a: usize,
    /// Second vertex.
    pub b: usize,
    /// Element type (default: the network's).
    pub element: Option<String>,
    /// Main spring (N/m).
    pub k: f64,
    /// Hardening spring (N/m).
    #[serde(default)]
    pub k2: f64,
    /// Yield force (N); default eq. (8) from k, the rest length and the material.
    pub yield_force: Option<f64>,
}

/// `[end_effector]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndEffectorSpec {
    /// Sphere radius (m).
    pub radius: f64,
    /// Effective mass (kg).
    pub mass: f64,
    /// Initial centre (m).
    pub position: [f64; 3],
}

/// `[table]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSpec {
    /// Plane height (m).
    pub height: f64,
    /// Friction coefficient.
    pub friction: f64,
}

/// `[contact]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// EE–dough friction coefficient.
    pub end_effector_friction: f64,
    /// Friction directions per contact (even, ≥ 2).
    pub friction_directions: usize,
}

/// `[dynamics]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// Model time step (s).
    pub dt: f64,
    /// Gravity (m/s²).
    pub gravity: [f64; 3],
}

/// The model sections of a scene file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// Material.
    pub material: MaterialSpec,
    /// Network.
    pub network: NetworkSpec,
    /// End effector.
    pub end_effector: EndEffectorSpec,
    /// Table.
    pub table: TableSpec,
    /// Contact.
    pub contact: ContactSpec,
    /// Dynamics.
    pub dynamics: DynamicsSpec,
    /// The MPM simulator's resolution and pre-settle (`knead-sim`).
    #[serde(default)]
    pub mpm: crate::scene_sim::MpmSpec,
    /// The simulated camera.
    #[serde(default)]
    pub camera: crate::scene_sim::CameraSpec,
    /// The simulated robot's watchdog and hold.
    #[serde(default)]
    pub robot: crate::scene_sim::RobotSpec,
    /// The bridge's impedance, limits and safety.
    #[serde(default)]
    pub bridge: crate::scene_sim::BridgeSpec,
    /// A scripted end-effector path for `knead sim run`.
    #[serde(default)]
    pub script: Option<crate::scene_sim::ScriptSpec>,
    /// What the planner is asked to do.
    #[serde(default)]
    pub task: Option<crate::scene_task::TaskSpec>,
    /// How the planner plans.
    #[serde(default)]
    pub planner: crate::scene_task::PlannerSpec,
}

/// Largest network a scene may ask for (the blocks' MAX_VERTICES is 64).
pub const MAX_SCENE_VERTICES: usize = 64;

/// A loaded scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The parsed file.
    pub spec: SceneSpec,
    /// The physics built from it.
    pub world: World,
    /// Initial EE position.
    pub ee_start: [f64; 3],
    /// The validated `[task]`, if any.
    pub task: Option<crate::scene_task::Task>,
    /// Where it came from.
    pub path: PathBuf,
}

/// Reads and validates a scene file.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_scene(&text, path)
}

/// Parses scene text (`path` names it in errors).
pub fn parse_scene(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let spec: SceneSpec = toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
            .unwrap_or(1);
        let message = match key_at(text, line) {
            Some(key) => format!("{key}: {}", e.message()),
            None => e.message().to_string(),
        };
        SceneError::Syntax {
            path: path.to_path_buf(),
            line,
            message,
        }
    })?;
    let check = Check(path);
    let m = &spec.material;
    check.positive("material.youngs_modulus", m.youngs_modulus)?;
    if !(m.poisson_ratio.is_finite() && m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5) {
        return Err(check.field(
            "material.poisson_ratio",
            format!("expected a number in (−1, 0.5), got {}", m.poisson_ratio),
        ));
    }
    check.non_negative("material.yield_stress", m.yield_stress)?;
    check.positive("material.density", m.density)?;
    let net = &spec.network;
    let element = Element::from_name(&net.element).ok_or_else(|| {
        check.field(
            "network.element",
            format!(
                "expected spring, slider, parallel, series or hardening, got `{}`",
                net.element
            ),
        )
    })?;
    check.non_negative("network.hardening_ratio", net.hardening_ratio)?;
    let material = Material {
        youngs_modulus: m.youngs_modulus,
        poisson_ratio: m.poisson_ratio,
        yield_stress: m.yield_stress,
        density: m.density,
        hardening_ratio: net.hardening_ratio,
    };
    let build_err = |e: BuildError| check.field("network.tetrahedra", e.to_string());
    let network = match net.shape.as_str() {
        "lattice" => {
            let counts = net
                .vertices_per_axis
                .ok_or_else(|| {
                    check.field(
                        "network.vertices_per_axis",
                        "required for shape = \"lattice\"".into(),
                    )
                })?
                .counts();
            if counts.iter().any(|c| !(2..=4).contains(c))
                || counts.iter().product::<usize>() > MAX_SCENE_VERTICES
            {
                return Err(check.field(
                    "network.vertices_per_axis",
                    format!(
                        "expected 2, 3 or 4 per axis (at most {MAX_SCENE_VERTICES} vertices), got {counts:?}"
                    ),
                ));
            }
            let size = net.size.ok_or_else(|| {
                check.field("network.size", "required for shape = \"lattice\"".into())
            })?;
            for (i, s) in size.iter().enumerate() {
                check.positive(&format!("network.size[{i}]"), *s)?;
            }
            let corner = net.min_corner.unwrap_or([0.0; 3]);
            check.finite3("network.min_corner", corner)?;
            lattice(counts, size, corner, element, &material).map_err(build_err)?
        }
        "explicit" => {
            let vertices = net.vertices.clone().ok_or_else(|| {
                check.field(
                    "network.vertices",
                    "required for shape = \"explicit\"".into(),
                )
            })?;
            if vertices.is_empty() || vertices.len() > MAX_SCENE_VERTICES {
                return Err(check.field(
                    "network.vertices",
                    format!(
                        "expected 1..={MAX_SCENE_VERTICES} vertices, got {}",
                        vertices.len()
                    ),
                ));
            }
            for (i, v) in vertices.iter().enumerate() {
                check.finite3(&format!("network.vertices[{i}]"), *v)?;
            }
            if let Some(joints) = &net.joints {
                if net.tetrahedra.is_some() {
                    return Err(check.field(
                        "network.joints",
                        "give either joints or tetrahedra, not both".into(),
                    ));
                }
                let network = explicit_joints(&vertices, joints, net, element, &material, &check)?;
                return finish_scene(spec.clone(), network, path);
            }
            let tets = net.tetrahedra.clone().ok_or_else(|| {
                check.field(
                    "network.tetrahedra",
                    "required for shape = \"explicit\" (or give network.joints)".into(),
                )
            })?;
            for (i, t) in tets.iter().enumerate() {
                let mut s = *t;
                s.sort();
                if s.windows(2).any(|w| w[0] == w[1]) {
                    return Err(check.field(
                        &format!("network.tetrahedra[{i}]"),
                        format!("repeats a vertex: {t:?}"),
                    ));
                }
            }
            from_tetrahedra(vertices, &tets, element, &material).map_err(build_err)?
        }
        other => {
            return Err(check.field(
                "network.shape",
                format!("expected \"lattice\" or \"explicit\", got `{other}`"),
            ));
        }
    };
    finish_scene(spec, network, path)
}

/// Validates the sections after `[network]` and builds the scene.
fn one() -> f64 {
    1.0
}

fn finish_scene(
    spec: SceneSpec,
    mut network: crate::network::Network,
    path: &Path,
) -> Result<Scene, SceneError> {
    let check = Check(path);
    check.positive("network.stiffness_scale", spec.network.stiffness_scale)?;
    check.positive("network.yield_scale", spec.network.yield_scale)?;
    for j in &mut network.joints {
        j.k *= spec.network.stiffness_scale;
        j.k2 *= spec.network.stiffness_scale;
        j.yield_force *= spec.network.yield_scale;
    }
    let ee = &spec.end_effector;
    check.positive("end_effector.radius", ee.radius)?;
    check.positive("end_effector.mass", ee.mass)?;
    check.finite3("end_effector.position", ee.position)?;
    if !spec.table.height.is_finite() {
        return Err(check.field("table.height", "expected a finite number".into()));
    }
    check.non_negative("table.friction", spec.table.friction)?;
    check.non_negative(
        "contact.end_effector_friction",
        spec.contact.end_effector_friction,
    )?;
    let nf = spec.contact.friction_directions;
    if nf < 2 || !nf.is_multiple_of(2) || nf > 16 {
        return Err(check.field(
            "contact.friction_directions",
            format!("expected an even number in 2..=16, got {nf}"),
        ));
    }
    check.positive("dynamics.dt", spec.dynamics.dt)?;
    if spec.dynamics.dt > 1.0 {
        return Err(check.field(
            "dynamics.dt",
            format!("expected at most 1 s, got {}", spec.dynamics.dt),
        ));
    }
    check.finite3("dynamics.gravity", spec.dynamics.gravity)?;
    crate::scene_sim::validate(&spec, &check)?;
    crate::scene_sim::validate_mpm_size(&spec, &network, &check)?;
    let task = crate::scene_task::validate(&spec, &check)?;
    let world = World {
        network,
        ee_radius: ee.radius,
        ee_mass: ee.mass,
        table_height: spec.table.height,
        table_friction: spec.table.friction,
        ee_friction: spec.contact.end_effector_friction,
        friction_directions: nf,
        gravity: spec.dynamics.gravity,
        dt: spec.dynamics.dt,
    };
    Ok(Scene {
        ee_start: ee.position,
        task,
        spec,
        world,
        path: path.to_path_buf(),
    })
}

/// The dotted key assigned on 1-based `line` (`section.key`), for error messages.
fn key_at(text: &str, line: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let here = lines.get(line.checked_sub(1)?)?;
    let key = here.split_once('=')?.0.trim();
    if key.is_empty() || key.starts_with('#') {
        return None;
    }
    let section = lines[..line - 1].iter().rev().find_map(|l| {
        l.trim()
            .strip_prefix('[')
            .and_then(|r| r.split_once(']'))
            .map(|(s, _)| s.trim())
    });
    Some(match section {
        Some(s) => format!("{s}.{key}"),
        None => key.to_string(),
    })
}

/// A network from explicit joints: checks indices, duplicates, masses and constants.
fn explicit_joints(
    vertices: &[[f64; 3]],
    joints: &[JointSpec],
    net: &NetworkSpec,
    default_element: Element,
    material: &Material,
    check: &Check<'_>,
) -> Result<crate::network::Network, SceneError> {
    let n = vertices.len();
    let masses = net
        .masses
        .clone()
        .ok_or_else(|| check.field("network.masses", "required with network.joints".into()))?;
    if masses.len() != n {
        return Err(check.field(
            "network.masses",
            format!("expected {n} masses (one per vertex), got {}", masses.len()),
        ));
    }
    for (i, m) in masses.iter().enumerate() {
        if !(m.is_finite() && *m > 0.0) {
            return Err(check.field(
                &format!("network.masses[{i}]"),
                format!("expected a positive mass, got {m}"),
            ));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::with_capacity(joints.len());
    for (i, j) in joints.iter().enumerate() {
        let name = format!("network.joints[{i}]");
        if j.a >= n || j.b >= n || j.a == j.b {
            return Err(check.field(
                &name,
                format!(
                    "expected two different vertices below {n}, got {}–{}",
                    j.a, j.b
                ),
            ));
        }
        if !seen.insert((j.a.min(j.b), j.a.max(j.b))) {
            return Err(check.field(&name, format!("duplicates the joint {}–{}", j.a, j.b)));
        }
        let element = match &j.element {
            Some(e) => Element::from_name(e).ok_or_else(|| {
                check.field(
                    &format!("{name}.element"),
                    format!("expected spring, slider, parallel, series or hardening, got `{e}`"),
                )
            })?,
            None => default_element,
        };
        if !(j.k.is_finite() && j.k >= 0.0) || (element.has_slip() && j.k <= 0.0) {
            return Err(check.field(
                &format!("{name}.k"),
                format!("expected a positive stiffness, got {}", j.k),
            ));
        }
        if !(j.k2.is_finite() && j.k2 >= 0.0) {
            return Err(check.field(
                &format!("{name}.k2"),
                format!("expected a stiffness ≥ 0, got {}", j.k2),
            ));
        }
        let rest = crate::builders::distance(vertices[j.a], vertices[j.b]);
        if rest <= 0.0 {
            return Err(check.field(&name, "its vertices coincide (zero rest length)".into()));
        }
        let yield_force = j.yield_force.unwrap_or_else(|| {
            crate::stiffness::yield_force(j.k, rest, material.yield_stress, material.youngs_modulus)
        });
        if !(yield_force.is_finite() && yield_force >= 0.0) {
            return Err(check.field(
                &format!("{name}.yield_force"),
                format!("expected a force ≥ 0, got {yield_force}"),
            ));
        }
        out.push(crate::network::Joint {
            a: j.a,
            b: j.b,
            element,
            k: j.k,
            k2: j.k2,
            yield_force,
            rest_length: rest,
        });
    }
    Ok(crate::network::Network {
        vertices: vertices.to_vec(),
        masses,
        joints: out,
        surface: Vec::new(),
    })
}
