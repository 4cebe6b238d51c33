//! The simulator's sections of a scene file: `[mpm]`, `[camera]`, `[robot]` and `[script]`.
//! All are optional; every field has the documented default below.
//!
//! ```toml
//! [mpm]
//! dx = 0.0075                 # grid spacing (m)
//! fine_dx = 0.00375           # the validation preset's spacing (`--preset fine`)
//! realtime_dx = 0.01          # the real-time preset's spacing (`--preset realtime`; default dx)
//! particles_per_cell_axis = 2 # 8 particles per cell
//! cfl = 0.5                   # Δt ≤ cfl·Δx/(c + |v|max)
//! threads = 2                 # worker threads (deterministic for a fixed count)
//! hardening_modulus = 0.0     # Pa per unit plastic strain
//! settle_seconds = 0.4        # pre-settle under gravity before scene time 0
//! settle_damping = 100.0      # 1/s, during the pre-settle only
//! domain_margin = 0.2         # m: particles further than this from the block are retired
//!
//! [camera]
//! mode = "particles"          # or "depth"
//! period = 0.02               # s, a multiple of the 1 ms robot period
//! position = [0.22, -0.18, 0.30]
//! look_at = [0.0, 0.0, 0.02]
//! width = 320
//! height = 240
//! fov_y_deg = 45.0
//! noise_sigma = 0.001         # m, depth noise along each ray
//! dropout = 0.05
//! outlier_fraction = 0.0
//! seed = 1
//!
//! [robot]
//! communication_timeout = 0.02  # s of scene time without a command → reflex
//! hold_stiffness = 150.0        # N/m about the start (or frozen) position
//!
//! [bridge]                    # knead-bridge
//! stiffness = 150.0             # N/m translational (D = 2√K unless given)
//! rotational_stiffness = 10.0   # N·m/rad
//! stale_budget = 0.06           # s: three periods of the 50 Hz planner
//! max_velocity = 0.5            # m/s of the commanded target
//! max_acceleration = 5.0        # m/s² of the commanded target
//! max_external_force = 30.0     # N measured at the EE → HOLD
//! workspace_min = [-0.3, -0.3, -0.01]
//! workspace_max = [0.3, 0.3, 0.4]
//! hold_ramp = 0.2               # s to blend into the hold pose and drop the feed-forward
//! rearm = "auto"                # or "never": HOLD latches until restart
//!
//! [script]                    # knead sim run: linear interpolation of the EE target
//! waypoints = [[0.0, 0.0, 0.0, 0.065], [1.0, 0.0, 0.0, 0.045], [1.5, 0.0, 0.0, 0.045], [2.5, 0.0, 0.0, 0.08]]
//! stiffness = 400.0           # N/m
//! ```

use serde::Deserialize;

use crate::scene::{Check, SceneError, SceneSpec};

fn d_dx() -> f64 {
    0.0075
}
fn d_fine_dx() -> f64 {
    0.00375
}
fn d_ppc() -> usize {
    2
}
fn d_cfl() -> f64 {
    0.5
}
fn d_threads() -> usize {
    2
}
fn d_settle_seconds() -> f64 {
    0.4
}
fn d_settle_damping() -> f64 {
    100.0
}
fn d_margin() -> f64 {
    0.2
}

/// `[mpm]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpmSpec {
    /// Grid spacing Δx (m).
    #[serde(default = "d_dx")]
    pub dx: f64,
    /// The fine validation preset's Δx (m).
    #[serde(default = "d_fine_dx")]
    pub fine_dx: f64,
    /// The real-time preset's Δx (m): what the scene needs for the MPM to keep to the wall
    /// clock beside the planner; `None`: `dx`.
    #[serde(default)]
    pub realtime_dx: Option<f64>,
    /// Particles per axis per cell.
    #[serde(default = "d_ppc")]
    pub particles_per_cell_axis: usize,
    /// CFL number.
    #[serde(default = "d_cfl")]
    pub cfl: f64,
    /// Worker threads.
    #[serde(default = "d_threads")]
    pub threads: usize,
    /// Linear hardening modulus (Pa).
    #[serde(default)]
    pub hardening_modulus: f64,
    /// Pre-settle duration (s).
    #[serde(default = "d_settle_seconds")]
    pub settle_seconds: f64,
    /// Pre-settle damping rate (1/s).
    #[serde(default = "d_settle_damping")]
    pub settle_damping: f64,
    /// Domain margin around the block (m).
    #[serde(default = "d_margin")]
    pub domain_margin: f64,
}

impl MpmSpec {
    /// Every grid spacing of the presets, with its field name.
    pub fn spacings(&self) -> Vec<(&'static str, f64)> {
        let mut v = vec![("mpm.dx", self.dx), ("mpm.fine_dx", self.fine_dx)];
        if let Some(r) = self.realtime_dx {
            v.push(("mpm.realtime_dx", r));
        }
        v
    }
}

impl Default for MpmSpec {
    fn default() -> Self {
        Self {
            dx: d_dx(),
            fine_dx: d_fine_dx(),
            realtime_dx: None,
            particles_per_cell_axis: d_ppc(),
            cfl: d_cfl(),
            threads: d_threads(),
            hardening_modulus: 0.0,
            settle_seconds: d_settle_seconds(),
            settle_damping: d_settle_damping(),
            domain_margin: d_margin(),
        }
    }
}

fn d_mode() -> String {
    "particles".into()
}
fn d_period() -> f64 {
    0.02
}
fn d_cam_pos() -> [f64; 3] {
    [0.22, -0.18, 0.30]
}
fn d_look_at() -> [f64; 3] {
    [0.0, 0.0, 0.02]
}
fn d_width() -> usize {
    320
}
fn d_height() -> usize {
    240
}
fn d_fov() -> f64 {
    45.0
}
fn d_sigma() -> f64 {
    0.001
}
fn d_dropout() -> f64 {
    0.05
}
fn d_seed() -> u64 {
    1
}

/// `[camera]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// "particles" (all particles) or "depth" (synthetic depth camera).
    #[serde(default = "d_mode")]
    pub mode: String,
    /// Frame period (s).
    #[serde(default = "d_period")]
    pub period: f64,
    /// Optical centre (m).
    #[serde(default = "d_cam_pos")]
    pub position: [f64; 3],
    /// A point on the optical axis (m).
    #[serde(default = "d_look_at")]
    pub look_at: [f64; 3],
    /// Pixels.
    #[serde(default = "d_width")]
    pub width: usize,
    /// Pixels.
    #[serde(default = "d_height")]
    pub height: usize,
    /// Vertical field of view (degrees).
    #[serde(default = "d_fov")]
    pub fov_y_deg: f64,
    /// Depth noise σ (m).
    #[serde(default = "d_sigma")]
    pub noise_sigma: f64,
    /// Pixel dropout probability.
    #[serde(default = "d_dropout")]
    pub dropout: f64,
    /// Flying-pixel fraction.
    #[serde(default)]
    pub outlier_fraction: f64,
    /// Noise seed.
    #[serde(default = "d_seed")]
    pub seed: u64,
}

impl Default for CameraSpec {
    fn default() -> Self {
        Self {
            mode: d_mode(),
            period: d_period(),
            position: d_cam_pos(),
            look_at: d_look_at(),
            width: d_width(),
            height: d_height(),
            fov_y_deg: d_fov(),
            noise_sigma: d_sigma(),
            dropout: d_dropout(),
            outlier_fraction: 0.0,
            seed: d_seed(),
        }
    }
}

impl CameraSpec {
    /// True for `mode = "depth"`.
    pub fn is_depth(&self) -> bool {
        self.mode == "depth"
    }
}

fn d_timeout() -> f64 {
    0.02
}
fn d_hold() -> f64 {
    150.0
}

fn d_base() -> [f64; 3] {
    [-0.5, 0.0, 0.0]
}
fn d_tool_mass() -> f64 {
    0.2
}
fn d_tool_com() -> [f64; 3] {
    [0.0, 0.0, 0.05]
}
fn d_ns_k() -> f64 {
    10.0
}
fn d_rate() -> f64 {
    1.0
}

/// `[robot]`: the simulated robot's watchdog, and the real one's mounting, tool and posture.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Scene time without a command before the communication reflex (s).
    #[serde(default = "d_timeout")]
    pub communication_timeout: f64,
    /// Stiffness holding the EE before the first command and after a reflex (N/m).
    #[serde(default = "d_hold")]
    pub hold_stiffness: f64,
    /// The robot base's position in the world (scene) frame (m); axes aligned.
    #[serde(default = "d_base")]
    pub base_in_world: [f64; 3],
    /// Mass of the sphere tool set as the robot's load (kg).
    #[serde(default = "d_tool_mass")]
    pub tool_mass: f64,
    /// The tool's centre of mass in the flange frame (m).
    #[serde(default = "d_tool_com")]
    pub tool_com: [f64; 3],
    /// Rest posture the nullspace term pulls toward (rad); default: the posture the arm is in
    /// when the bridge starts.
    #[serde(default)]
    pub rest_posture: Option<[f64; 7]>,
    /// Nullspace stiffness toward the rest posture (N·m/rad).
    #[serde(default = "d_ns_k")]
    pub nullspace_stiffness: f64,
    /// Largest torque change per 1 ms tick (N·m).
    #[serde(default = "d_rate")]
    pub torque_rate_limit: f64,
    /// Coulomb friction of each joint to compensate along the desired joint velocity (N·m);
    /// zero (default) for none. The FR3's is about 1.1 N·m on joints 1–4.
    #[serde(default)]
    pub friction_compensation: [f64; 7],
    /// FCI: integral action on the position error, as a rate (1/s): the force K·k_i·∫e dt
    /// removes what friction leaves; 0 (default) for none.
    #[serde(default)]
    pub position_integral_gain: f64,
    /// FCI: bound of that integral force (N), reset whenever the bridge is not following a plan.
    #[serde(default = "d_i_limit")]
    pub position_integral_limit: f64,
}

fn d_i_limit() -> f64 {
    5.0
}

impl Default for RobotSpec {
    fn default() -> Self {
        Self {
            communication_timeout: d_timeout(),
            hold_stiffness: d_hold(),
            base_in_world: d_base(),
            tool_mass: d_tool_mass(),
            tool_com: d_tool_com(),
            rest_posture: None,
            nullspace_stiffness: d_ns_k(),
            torque_rate_limit: d_rate(),
            friction_compensation: [0.0; 7],
            position_integral_gain: 0.0,
            position_integral_limit: d_i_limit(),
        }
    }
}

fn d_script_k() -> f64 {
    400.0
}

/// `[script]`: the EE target as a piecewise-linear path of `[t, x, y, z]` waypoints.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScriptSpec {
    /// `[t (s), x, y, z (m)]`, t strictly increasing from 0.
    pub waypoints: Vec<[f64; 4]>,
    /// Translational stiffness (N/m); damping is critical for the EE mass.
    #[serde(default = "d_script_k")]
    pub stiffness: f64,
}

impl ScriptSpec {
    /// Target position and velocity at scene time `t` (held at the ends).
    pub fn target(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let w = &self.waypoints;
        let first = w[0];
        if t <= first[0] || w.len() == 1 {
            return ([first[1], first[2], first[3]], [0.0; 3]);
        }
        for pair in w.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if t <= b[0] {
                let s = (t - a[0]) / (b[0] - a[0]);
                let p = std::array::from_fn(|i| a[i + 1] + s * (b[i + 1] - a[i + 1]));
                let v = std::array::from_fn(|i| (b[i + 1] - a[i + 1]) / (b[0] - a[0]));
                return (p, v);
            }
        }
        let last = w[w.len() - 1];
        ([last[1], last[2], last[3]], [0.0; 3])
    }

    /// Time of the last waypoint (s).
    pub fn duration(&self) -> f64 {
        self.waypoints.last().map(|w| w[0]).unwrap_or(0.0)
    }
}

fn d_k() -> f64 {
    150.0
}
fn d_kr() -> f64 {
    10.0
}
fn d_stale() -> f64 {
    0.06
}
fn d_vmax() -> f64 {
    0.5
}
fn d_amax() -> f64 {
    5.0
}
fn d_fmax() -> f64 {
    30.0
}
fn d_ws_min() -> [f64; 3] {
    [-0.3, -0.3, -0.01]
}
fn d_ws_max() -> [f64; 3] {
    [0.3, 0.3, 0.4]
}
fn d_ramp() -> f64 {
    0.2
}
fn d_rearm() -> String {
    "auto".into()
}

/// `[bridge]`: the 1 kHz bridge's impedance, limits and safety.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BridgeSpec {
    /// Translational stiffness K (N/m).
    #[serde(default = "d_k")]
    pub stiffness: f64,
    /// Rotational stiffness (N·m/rad).
    #[serde(default = "d_kr")]
    pub rotational_stiffness: f64,
    /// Translational damping (N·s/m); default 2√K.
    #[serde(default)]
    pub damping: Option<f64>,
    /// Plan age beyond which the bridge holds (s).
    #[serde(default = "d_stale")]
    pub stale_budget: f64,
    /// Speed limit of the commanded target (m/s).
    #[serde(default = "d_vmax")]
    pub max_velocity: f64,
    /// Acceleration limit of the commanded target (m/s²).
    #[serde(default = "d_amax")]
    pub max_acceleration: f64,
    /// Measured external force beyond which the bridge holds (N).
    #[serde(default = "d_fmax")]
    pub max_external_force: f64,
    /// Workspace box, lower corner (m).
    #[serde(default = "d_ws_min")]
    pub workspace_min: [f64; 3],
    /// Workspace box, upper corner (m).
    #[serde(default = "d_ws_max")]
    pub workspace_max: [f64; 3],
    /// Blend time into HOLD (s).
    #[serde(default = "d_ramp")]
    pub hold_ramp: f64,
    /// "auto": a fresh plan re-arms; "never": HOLD latches until restart.
    #[serde(default = "d_rearm")]
    pub rearm: String,
}

impl Default for BridgeSpec {
    fn default() -> Self {
        Self {
            stiffness: d_k(),
            rotational_stiffness: d_kr(),
            damping: None,
            stale_budget: d_stale(),
            max_velocity: d_vmax(),
            max_acceleration: d_amax(),
            max_external_force: d_fmax(),
            workspace_min: d_ws_min(),
            workspace_max: d_ws_max(),
            hold_ramp: d_ramp(),
            rearm: d_rearm(),
        }
    }
}

fn validate_bridge(b: &BridgeSpec, check: &Check<'_>) -> Result<(), SceneError> {
    check.positive("bridge.stiffness", b.stiffness)?;
    check.positive("bridge.rotational_stiffness", b.rotational_stiffness)?;
    if let Some(d) = b.damping {
        check.positive("bridge.damping", d)?;
    }
    check.positive("bridge.stale_budget", b.stale_budget)?;
    check.positive("bridge.max_velocity", b.max_velocity)?;
    check.positive("bridge.max_acceleration", b.max_acceleration)?;
    check.positive("bridge.max_external_force", b.max_external_force)?;
    check.finite3("bridge.workspace_min", b.workspace_min)?;
    check.finite3("bridge.workspace_max", b.workspace_max)?;
    if (0..3).any(|i| b.workspace_min[i] >= b.workspace_max[i]) {
        return Err(check.field(
            "bridge.workspace_max",
            format!(
                "expected every coordinate above workspace_min {:?}, got {:?}",
                b.workspace_min, b.workspace_max
            ),
        ));
    }
    check.non_negative("bridge.hold_ramp", b.hold_ramp)?;
    if b.rearm != "auto" && b.rearm != "never" {
        return Err(check.field(
            "bridge.rearm",
            format!("expected \"auto\" or \"never\", got `{}`", b.rearm),
        ));
    }
    Ok(())
}

/// Checks the simulator sections.
pub(crate) fn validate(spec: &SceneSpec, check: &Check<'_>) -> Result<(), SceneError> {
    let m = &spec.mpm;
    for (name, v) in m.spacings() {
        if !(v.is_finite() && (5e-4..=0.05).contains(&v)) {
            return Err(check.field(
                name,
                format!("expected a grid spacing in 0.5 … 50 mm, got {v}"),
            ));
        }
    }
    if !(1..=4).contains(&m.particles_per_cell_axis) {
        return Err(check.field(
            "mpm.particles_per_cell_axis",
            format!("expected 1 ..= 4, got {}", m.particles_per_cell_axis),
        ));
    }
    if !(m.cfl.is_finite() && m.cfl > 0.0 && m.cfl <= 1.0) {
        return Err(check.field(
            "mpm.cfl",
            format!("expected a number in (0, 1], got {}", m.cfl),
        ));
    }
    if !(1..=16).contains(&m.threads) {
        return Err(check.field(
            "mpm.threads",
            format!("expected 1 ..= 16, got {}", m.threads),
        ));
    }
    check.non_negative("mpm.hardening_modulus", m.hardening_modulus)?;
    check.non_negative("mpm.settle_seconds", m.settle_seconds)?;
    check.non_negative("mpm.settle_damping", m.settle_damping)?;
    if !(m.domain_margin.is_finite() && m.domain_margin >= 0.02 && m.domain_margin <= 2.0) {
        return Err(check.field(
            "mpm.domain_margin",
            format!("expected 0.02 … 2 m, got {}", m.domain_margin),
        ));
    }
    let c = &spec.camera;
    if c.mode != "particles" && c.mode != "depth" {
        return Err(check.field(
            "camera.mode",
            format!("expected \"particles\" or \"depth\", got `{}`", c.mode),
        ));
    }
    let ms = c.period * 1000.0;
    if !(c.period.is_finite()
        && c.period >= 0.001
        && c.period <= 10.0
        && (ms - ms.round()).abs() < 1e-9)
    {
        return Err(check.field(
            "camera.period",
            format!(
                "expected a whole number of milliseconds in 1 ms … 10 s, got {}",
                c.period
            ),
        ));
    }
    check.finite3("camera.position", c.position)?;
    check.finite3("camera.look_at", c.look_at)?;
    if !(8..=4096).contains(&c.width) || !(8..=4096).contains(&c.height) {
        return Err(check.field(
            "camera.width",
            format!(
                "expected 8 ..= 4096 pixels a side, got {}×{}",
                c.width, c.height
            ),
        ));
    }
    if !(c.fov_y_deg.is_finite() && c.fov_y_deg > 1.0 && c.fov_y_deg < 170.0) {
        return Err(check.field(
            "camera.fov_y_deg",
            format!("expected 1 … 170, got {}", c.fov_y_deg),
        ));
    }
    check.non_negative("camera.noise_sigma", c.noise_sigma)?;
    if !(0.0..1.0).contains(&c.dropout) {
        return Err(check.field(
            "camera.dropout",
            format!("expected [0, 1), got {}", c.dropout),
        ));
    }
    if !(0.0..=0.5).contains(&c.outlier_fraction) {
        return Err(check.field(
            "camera.outlier_fraction",
            format!("expected 0 … 0.5, got {}", c.outlier_fraction),
        ));
    }
    validate_bridge(&spec.bridge, check)?;
    let r = &spec.robot;
    if !(r.communication_timeout.is_finite()
        && r.communication_timeout >= 0.002
        && r.communication_timeout <= 10.0)
    {
        return Err(check.field(
            "robot.communication_timeout",
            format!("expected 2 ms … 10 s, got {}", r.communication_timeout),
        ));
    }
    check.positive("robot.hold_stiffness", r.hold_stiffness)?;
    check.finite3("robot.base_in_world", r.base_in_world)?;
    check.non_negative("robot.tool_mass", r.tool_mass)?;
    check.finite3("robot.tool_com", r.tool_com)?;
    if let Some(rest) = r.rest_posture
        && !rest.iter().all(|q| q.is_finite() && q.abs() < 5.0)
    {
        return Err(check.field(
            "robot.rest_posture",
            format!(
                "expected seven joint angles in rad, got {:?}",
                r.rest_posture
            ),
        ));
    }
    check.non_negative("robot.nullspace_stiffness", r.nullspace_stiffness)?;
    check.non_negative("robot.position_integral_gain", r.position_integral_gain)?;
    check.non_negative("robot.position_integral_limit", r.position_integral_limit)?;
    if !r
        .friction_compensation
        .iter()
        .all(|f| f.is_finite() && (0.0..=5.0).contains(f))
    {
        return Err(check.field(
            "robot.friction_compensation",
            format!(
                "expected seven torques in 0 … 5 N·m, got {:?}",
                r.friction_compensation
            ),
        ));
    }
    if !(r.torque_rate_limit.is_finite() && r.torque_rate_limit > 0.0 && r.torque_rate_limit <= 1.0)
    {
        return Err(check.field(
            "robot.torque_rate_limit",
            format!(
                "expected 0 < limit ≤ 1 N·m per tick (the FCI limit), got {}",
                r.torque_rate_limit
            ),
        ));
    }
    if let Some(s) = &spec.script {
        if s.waypoints.is_empty() || s.waypoints.len() > 10_000 {
            return Err(check.field(
                "script.waypoints",
                format!("expected 1 ..= 10000 waypoints, got {}", s.waypoints.len()),
            ));
        }
        for (i, w) in s.waypoints.iter().enumerate() {
            if !w.iter().all(|v| v.is_finite()) {
                return Err(check.field(
                    &format!("script.waypoints[{i}]"),
                    format!("expected finite numbers, got {w:?}"),
                ));
            }
            if i == 0 && w[0] != 0.0 {
                return Err(check.field(
                    "script.waypoints[0]",
                    format!("expected t = 0, got {}", w[0]),
                ));
            }
            if i > 0 && w[0] <= s.waypoints[i - 1][0] {
                return Err(check.field(
                    &format!("script.waypoints[{i}]"),
                    format!(
                        "times must increase: {} after {}",
                        w[0],
                        s.waypoints[i - 1][0]
                    ),
                ));
            }
        }
        check.positive("script.stiffness", s.stiffness)?;
    }
    Ok(())
}

/// Most MPM particles a scene may ask for: the `PointCloud` block's capacity (the sim sends
/// every particle in particle mode), `knead_blocks::capacity::MAX_POINTS`.
pub const MAX_SCENE_PARTICLES: usize = 32_768;

/// Most MPM grid nodes a scene's domain may span (≈ 64 bytes a node and worker where the
/// particles reach: at most 256 MB per worker); the default scene's domain spans 1.4·10⁵,
/// its fine preset's 1.1·10⁶.
pub const MAX_SCENE_GRID_NODES: usize = 4_000_000;

/// Bounds what the MPM will allocate for this network, before anything is allocated: the
/// particles that fill the network's box at both presets' spacing, and the grid over the box
/// and `mpm.domain_margin` (as `knead-sim` builds them). A block typed in metres where
/// centimetres were meant is refused here with the numbers, not by the allocator.
pub(crate) fn validate_mpm_size(
    spec: &SceneSpec,
    network: &crate::Network,
    check: &Check<'_>,
) -> Result<(), SceneError> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in &network.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    let size: [f64; 3] = std::array::from_fn(|k| hi[k] - lo[k]);
    let box_field = if spec.network.shape == "lattice" {
        "network.size"
    } else {
        "network.vertices"
    };
    let m = &spec.mpm;
    for (name, dx) in m.spacings() {
        let spacing = dx / m.particles_per_cell_axis as f64;
        let particles: f64 = size
            .iter()
            .map(|s| (s / spacing).round().max(1.0))
            .product();
        if particles > MAX_SCENE_PARTICLES as f64 {
            return Err(check.field(
                box_field,
                format!(
                    "the dough's box of {:.3} × {:.3} × {:.3} m at {name} = {dx} m ({} particles per cell axis) is {particles:.3e} MPM particles; at most {MAX_SCENE_PARTICLES} (the point-cloud block's capacity): expected a box of centimetres (sizes are in metres), or a coarser {name}",
                    size[0], size[1], size[2], m.particles_per_cell_axis
                ),
            ));
        }
        // As knead-sim's domain: the box ± the margin across, from 4 Δx below the table to
        // the margin above the box's top.
        let extent = [
            size[0] + 2.0 * m.domain_margin,
            size[1] + 2.0 * m.domain_margin,
            (hi[2] + m.domain_margin) - (spec.table.height - 4.0 * dx),
        ];
        let nodes: f64 = extent.iter().map(|e| (e / dx).ceil() + 3.0).product();
        if nodes > MAX_SCENE_GRID_NODES as f64 {
            return Err(check.field(
                name,
                format!(
                    "the MPM grid over the dough's box and mpm.domain_margin = {} m at {name} = {dx} m is {nodes:.3e} nodes; at most {MAX_SCENE_GRID_NODES}: expected a larger {name} or a smaller mpm.domain_margin",
                    m.domain_margin
                ),
            ));
        }
    }
    Ok(())
}
