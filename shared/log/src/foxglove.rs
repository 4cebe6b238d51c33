//! Foxglove's own messages beside the blocks, so a log opens in a 3D panel with its frames in
//! place: `/tf` (`foxglove_msgs/msg/FrameTransforms`: world → table, EE, camera and network,
//! at every camera frame) and `/dough` (`foxglove_msgs/msg/PointCloud`: every MPM particle, packed
//! float32 x y z, in the world frame — the panel colours it by `z`, the height).

use crate::cdr::CdrWriter;

/// MCAP topic of the transforms.
pub const TF_TOPIC: &str = "/tf";
/// Schema name of `/tf`.
pub const TF_SCHEMA_NAME: &str = "foxglove_msgs/msg/FrameTransforms";
/// MCAP topic of the dough's particles.
pub const DOUGH_TOPIC: &str = "/dough";
/// Schema name of `/dough`.
pub const POINT_CLOUD_SCHEMA_NAME: &str = "foxglove_msgs/msg/PointCloud";

/// The frames `/tf` names, every one a child of [`crate::scene::WORLD_FRAME`].
pub mod frames {
    /// The table's surface (the world at the table's height).
    pub const TABLE: &str = "table";
    /// The EE sphere's centre.
    pub const EE: &str = "ee";
    /// The depth camera's optical frame (x right, y down, z forward).
    pub const CAMERA: &str = "camera";
    /// The nodal network's frame: its vertices are expressed in the world, so identity.
    pub const NETWORK: &str = "network";
}

/// A ros2msg schema text from its sections: the message's own fields (name "") first, then
/// each nested definition under a `MSG:` separator line.
pub(crate) fn ros2msg(sections: &[(&str, &str)]) -> String {
    let mut out = String::new();
    for (name, fields) in sections {
        if !name.is_empty() {
            out.push_str(&"=".repeat(80));
            out.push_str("\nMSG: ");
            out.push_str(name);
            out.push('\n');
        }
        out.push_str(fields);
    }
    out
}

/// ros2msg text of `foxglove_msgs/msg/FrameTransforms`, nested definitions included.
pub fn frame_transforms_schema() -> String {
    ros2msg(&[
        ("", "foxglove_msgs/FrameTransform[] transforms\n"),
        (
            "foxglove_msgs/FrameTransform",
            "builtin_interfaces/Time timestamp\nstring parent_frame_id\nstring child_frame_id\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
        ),
        ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
        (
            "geometry_msgs/Quaternion",
            "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        ),
    ])
}

/// ros2msg text of `foxglove_msgs/msg/PointCloud`, nested definitions included.
pub fn point_cloud_schema() -> String {
    ros2msg(&[
        (
            "",
            "builtin_interfaces/Time timestamp\nstring frame_id\ngeometry_msgs/Pose pose\nuint32 point_stride\nfoxglove_msgs/PackedElementField[] fields\nuint8[] data\n",
        ),
        ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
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
            "foxglove_msgs/PackedElementField",
            "uint8 UNKNOWN=0\nuint8 UINT8=1\nuint8 INT8=2\nuint8 UINT16=3\nuint8 INT16=4\nuint8 UINT32=5\nuint8 INT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 type\n",
        ),
    ])
}

/// One transform: `child` in `parent` (translation in m, rotation x y z w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform<'a> {
    /// Parent frame.
    pub parent: &'a str,
    /// Child frame.
    pub child: &'a str,
    /// Translation (m).
    pub translation: [f64; 3],
    /// Rotation quaternion x y z w.
    pub rotation: [f64; 4],
}

/// Encodes a `FrameTransforms` (CDR header included) into `buf`, every transform stamped
/// `unix_ns`.
pub fn encode_frame_transforms(buf: &mut Vec<u8>, unix_ns: u64, transforms: &[Transform<'_>]) {
    let mut w = CdrWriter::new(buf);
    w.sequence(transforms.len());
    for t in transforms {
        w.time(unix_ns);
        w.string(t.parent);
        w.string(t.child);
        for v in t.translation {
            w.f64(v);
        }
        for v in t.rotation {
            w.f64(v);
        }
    }
}

/// `PackedElementField::FLOAT32`.
const FLOAT32: u8 = 7;

/// Encodes a `PointCloud` of `points` (x y z interleaved, m) in `frame_id`, packed as float32
/// x y z (12-byte stride), stamped `unix_ns`, into `buf` (CDR header included).
pub fn encode_point_cloud(buf: &mut Vec<u8>, unix_ns: u64, frame_id: &str, points: &[f64]) {
    let n = points.len() / 3;
    let mut w = CdrWriter::new(buf);
    w.time(unix_ns);
    w.string(frame_id);
    for v in [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0] {
        w.f64(v);
    }
    w.u32(12);
    w.sequence(3);
    for (i, name) in ["x", "y", "z"].into_iter().enumerate() {
        w.string(name);
        w.u32(4 * i as u32);
        w.u8(FLOAT32);
    }
    w.sequence(12 * n);
    for v in &points[..3 * n] {
        w.bytes(&(*v as f32).to_le_bytes());
    }
}

/// MCAP topic of the task judge's surface figures.
pub const SURFACE_TOPIC: &str = "/judge/surface";
/// Schema name of `/judge/surface` (knead's own: what the flatten judge measures per frame).
pub const SURFACE_SCHEMA_NAME: &str = "knead_msgs/msg/TopSurface";

/// ros2msg text of `knead_msgs/msg/TopSurface`: the flatten judge's figures of one frame of
/// the simulator's particles (5 mm columns, each its highest particle; heights above the
/// table), so a plot can show the surface the task is judged on.
pub fn top_surface_schema() -> String {
    ros2msg(&[
        (
            "",
            "builtin_interfaces/Time timestamp\nfloat64 p50\nfloat64 p90\nfloat64 max\nfloat64 footprint\n",
        ),
        ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    ])
}

/// Encodes a `TopSurface` (heights in m, footprint in m²) into `buf` (CDR header included).
pub fn encode_top_surface(
    buf: &mut Vec<u8>,
    unix_ns: u64,
    p50: f64,
    p90: f64,
    max: f64,
    footprint: f64,
) {
    let mut w = CdrWriter::new(buf);
    w.time(unix_ns);
    for v in [p50, p90, max, footprint] {
        w.f64(v);
    }
}
