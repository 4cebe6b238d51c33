//! The `/scene` channel: a `foxglove_msgs/msg/SceneUpdate` per estimate, so a run opens in
//! Foxglove's 3D panel showing the network's vertices (spheres), its joints (lines), the EE
//! sphere, the planned EE path, the planning cycle's candidate EE positions (spheres coloured
//! from green, the cheapest, to red, the dearest; the chosen one larger) and the planner's
//! mode and its reason (a text at the EE).

use crate::cdr::CdrWriter;

/// MCAP topic of the scene channel.
pub const SCENE_TOPIC: &str = "/scene";
/// Schema name.
pub const SCENE_SCHEMA_NAME: &str = "foxglove_msgs/msg/SceneUpdate";
/// Frame all entities are expressed in.
pub const WORLD_FRAME: &str = "world";

/// ros2msg text of `foxglove_msgs/msg/SceneUpdate` with every nested definition (field lists
/// of the public Foxglove ROS 2 schemas; comments omitted).
pub fn scene_update_schema() -> String {
    let sections: [(&str, &str); 19] = [
        (
            "",
            "foxglove_msgs/SceneEntityDeletion[] deletions\nfoxglove_msgs/SceneEntity[] entities\n",
        ),
        (
            "foxglove_msgs/SceneEntityDeletion",
            "builtin_interfaces/Time timestamp\nuint8 MATCHING_ID=0\nuint8 ALL=1\nuint8 type\nstring id\n",
        ),
        ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        (
            "foxglove_msgs/SceneEntity",
            "builtin_interfaces/Time timestamp\nstring frame_id\nstring id\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\nfoxglove_msgs/KeyValuePair[] metadata\nfoxglove_msgs/ArrowPrimitive[] arrows\nfoxglove_msgs/CubePrimitive[] cubes\nfoxglove_msgs/SpherePrimitive[] spheres\nfoxglove_msgs/CylinderPrimitive[] cylinders\nfoxglove_msgs/LinePrimitive[] lines\nfoxglove_msgs/TriangleListPrimitive[] triangles\nfoxglove_msgs/TextPrimitive[] texts\nfoxglove_msgs/ModelPrimitive[] models\n",
        ),
        ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n"),
        ("foxglove_msgs/KeyValuePair", "string key\nstring value\n"),
        (
            "foxglove_msgs/ArrowPrimitive",
            "geometry_msgs/Pose pose\nfloat64 shaft_length\nfloat64 shaft_diameter\nfloat64 head_length\nfloat64 head_diameter\nfoxglove_msgs/Color color\n",
        ),
        (
            "geometry_msgs/Pose",
            "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
        ),
        ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
        (
            "geometry_msgs/Quaternion",
            "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        ),
        (
            "foxglove_msgs/Color",
            "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
        ),
        (
            "foxglove_msgs/CubePrimitive",
            "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n",
        ),
        ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
        (
            "foxglove_msgs/SpherePrimitive",
            "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n",
        ),
        (
            "foxglove_msgs/CylinderPrimitive",
            "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfloat64 bottom_scale\nfloat64 top_scale\nfoxglove_msgs/Color color\n",
        ),
        (
            "foxglove_msgs/LinePrimitive",
            "uint8 LINE_STRIP=0\nuint8 LINE_LOOP=1\nuint8 LINE_LIST=2\nuint8 type\ngeometry_msgs/Pose pose\nfloat64 thickness\nbool scale_invariant\ngeometry_msgs/Point[] points\nfoxglove_msgs/Color color\nfoxglove_msgs/Color[] colors\nuint32[] indices\n",
        ),
        (
            "foxglove_msgs/TriangleListPrimitive",
            "geometry_msgs/Pose pose\ngeometry_msgs/Point[] points\nfoxglove_msgs/Color color\nfoxglove_msgs/Color[] colors\nuint32[] indices\n",
        ),
        (
            "foxglove_msgs/TextPrimitive",
            "geometry_msgs/Pose pose\nbool billboard\nfloat64 font_size\nbool scale_invariant\nfoxglove_msgs/Color color\nstring text\n",
        ),
        (
            "foxglove_msgs/ModelPrimitive",
            "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nfoxglove_msgs/Color color\nbool override_color\nstring url\nstring media_type\nuint8[] data\n",
        ),
    ];
    crate::foxglove::ros2msg(&sections)
}

/// RGBA in 0..1.
pub type Rgba = [f64; 4];

/// What the scene shows at one instant.
#[derive(Debug, Default, Clone)]
pub struct SceneFrame<'a> {
    /// Network vertex positions (m).
    pub vertices: &'a [[f64; 3]],
    /// Joints as vertex index pairs (empty when the network's topology is unknown).
    pub joints: &'a [(usize, usize)],
    /// EE sphere centre, if known.
    pub ee: Option<[f64; 3]>,
    /// EE sphere radius (m).
    pub ee_radius: f64,
    /// Planned EE path (m).
    pub plan_path: &'a [[f64; 3]],
    /// The cycle's candidate EE positions and their compared costs (lower is better).
    pub candidates: &'a [([f64; 3], f64)],
    /// The candidate the plan acts from or moves to.
    pub chosen: Option<usize>,
    /// The planner's mode and its reason, e.g. `reposition (better_sample)`.
    pub mode: &'a str,
}

const VERTEX_COLOR: Rgba = [0.95, 0.8, 0.2, 1.0];
const JOINT_COLOR: Rgba = [0.95, 0.8, 0.2, 0.8];
const EE_COLOR: Rgba = [0.3, 0.5, 0.9, 0.9];
const PLAN_COLOR: Rgba = [0.2, 0.9, 0.4, 1.0];
const VERTEX_DIAMETER: f64 = 0.004;

/// Encodes `frame` as a CDR `SceneUpdate` (with encapsulation header) into `buf`.
pub fn encode_scene_update(buf: &mut Vec<u8>, stamp_unix_ns: u64, frame: &SceneFrame<'_>) {
    let mut w = CdrWriter::new(buf);
    w.sequence(0); // deletions
    let mut entities = 1;
    if frame.ee.is_some() {
        entities += 1;
    }
    if frame.plan_path.len() >= 2 {
        entities += 1;
    }
    if !frame.candidates.is_empty() {
        entities += 1;
    }
    if !frame.mode.is_empty() && frame.ee.is_some() {
        entities += 1;
    }
    w.sequence(entities);

    let segments: Vec<[f64; 3]> = frame
        .joints
        .iter()
        .filter(|(a, b)| *a < frame.vertices.len() && *b < frame.vertices.len())
        .flat_map(|(a, b)| [frame.vertices[*a], frame.vertices[*b]])
        .collect();
    entity(
        &mut w,
        stamp_unix_ns,
        "dough",
        |w| {
            w.sequence(frame.vertices.len());
            for v in frame.vertices {
                sphere(w, *v, VERTEX_DIAMETER, VERTEX_COLOR);
            }
        },
        |w| {
            if segments.is_empty() {
                w.sequence(0);
            } else {
                w.sequence(1);
                line(w, 2, &segments, 0.001, JOINT_COLOR);
            }
        },
        no_texts,
    );
    if let Some(ee) = frame.ee {
        entity(
            &mut w,
            stamp_unix_ns,
            "end_effector",
            |w| {
                w.sequence(1);
                sphere(w, ee, 2.0 * frame.ee_radius, EE_COLOR);
            },
            |w| w.sequence(0),
            no_texts,
        );
    }
    if frame.plan_path.len() >= 2 {
        entity(
            &mut w,
            stamp_unix_ns,
            "plan",
            |w| w.sequence(0),
            |w| {
                w.sequence(1);
                line(w, 0, frame.plan_path, 0.002, PLAN_COLOR);
            },
            no_texts,
        );
    }
    if !frame.candidates.is_empty() {
        let (lo, hi) = frame
            .candidates
            .iter()
            .map(|c| c.1)
            .fold((f64::MAX, f64::MIN), |(a, b), c| (a.min(c), b.max(c)));
        entity(
            &mut w,
            stamp_unix_ns,
            "candidates",
            |w| {
                w.sequence(frame.candidates.len());
                for (i, (p, cost)) in frame.candidates.iter().enumerate() {
                    let t = if hi > lo {
                        (cost - lo) / (hi - lo)
                    } else {
                        0.0
                    };
                    let d = if Some(i) == frame.chosen {
                        0.008
                    } else {
                        0.005
                    };
                    sphere(w, *p, d, [t, 1.0 - t, 0.2, 0.9]);
                }
            },
            |w| w.sequence(0),
            no_texts,
        );
    }
    if let (false, Some(ee)) = (frame.mode.is_empty(), frame.ee) {
        entity(
            &mut w,
            stamp_unix_ns,
            "planner_mode",
            |w| w.sequence(0),
            |w| w.sequence(0),
            |w| {
                w.sequence(1);
                identity_pose(w, [ee[0], ee[1], ee[2] + frame.ee_radius + 0.01]);
                w.u8(1); // billboard
                w.f64(14.0);
                w.u8(1); // scale_invariant
                color(w, [1.0, 1.0, 1.0, 1.0]);
                w.string(frame.mode);
            },
        );
    }
}

fn no_texts(w: &mut CdrWriter<'_>) {
    w.sequence(0);
}

fn entity(
    w: &mut CdrWriter<'_>,
    stamp: u64,
    id: &str,
    spheres: impl FnOnce(&mut CdrWriter<'_>),
    lines: impl FnOnce(&mut CdrWriter<'_>),
    texts: impl FnOnce(&mut CdrWriter<'_>),
) {
    w.time(stamp);
    w.string(WORLD_FRAME);
    w.string(id);
    w.i32(0); // lifetime: until replaced
    w.u32(0);
    w.u8(0); // frame_locked
    w.sequence(0); // metadata
    w.sequence(0); // arrows
    w.sequence(0); // cubes
    spheres(w);
    w.sequence(0); // cylinders
    lines(w);
    w.sequence(0); // triangles
    texts(w);
    w.sequence(0); // models
}

fn identity_pose(w: &mut CdrWriter<'_>, at: [f64; 3]) {
    for c in at {
        w.f64(c);
    }
    for c in [0.0, 0.0, 0.0, 1.0] {
        w.f64(c);
    }
}

fn color(w: &mut CdrWriter<'_>, c: Rgba) {
    for v in c {
        w.f64(v);
    }
}

fn sphere(w: &mut CdrWriter<'_>, at: [f64; 3], diameter: f64, c: Rgba) {
    identity_pose(w, at);
    for _ in 0..3 {
        w.f64(diameter);
    }
    color(w, c);
}

fn line(w: &mut CdrWriter<'_>, kind: u8, points: &[[f64; 3]], thickness: f64, c: Rgba) {
    w.u8(kind);
    identity_pose(w, [0.0; 3]);
    w.f64(thickness);
    w.u8(0); // scale_invariant
    w.sequence(points.len());
    for p in points {
        for v in p {
            w.f64(*v);
        }
    }
    color(w, c);
    w.sequence(0); // colors
    w.sequence(0); // indices
}
