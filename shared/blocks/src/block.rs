//! The [`Block`] trait: a message that travels on its own service, with the QoS defined once
//! beside it and a validity check every consumer runs before using a sample.

use core::fmt;

use crate::capacity::{MAX_CANDIDATES, MAX_HORIZON, MAX_MODE_BITS, MAX_POINTS, MAX_VERTICES};
use crate::header::Header;
use crate::perception::{DeformableState, PointCloud};
use crate::plan::Plan;
use crate::robot::{RobotCommand, RobotState};
use crate::schema::Message;
use crate::status::BridgeStatus;
use crate::truth::SimTruth;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Quality of service of one service, defined once beside its block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Qos {
    /// Deepest subscriber buffer the service allows (the recorder asks for all of it; other
    /// consumers take 1, the newest sample).
    pub buffer: usize,
    /// Samples a late-joining subscriber receives on connect.
    pub history: usize,
    /// Subscribers the service admits (stages + recorder + tools).
    pub max_subscribers: usize,
    /// Publishers the service admits (the producer, plus `knead replay`).
    pub max_publishers: usize,
    /// On a full subscriber buffer, overwrite the oldest sample (true) rather than refuse the
    /// new one. Always true here: a producer must never block on a consumer; the loss is
    /// detected from header sequence gaps and counted.
    pub safe_overflow: bool,
    /// Nominal publish rate in the stack (Hz): used by `knead bench bus` and `knead log check`.
    pub nominal_rate_hz: f64,
}

impl Qos {
    const fn stream(buffer: usize, rate: f64) -> Qos {
        Qos {
            buffer,
            history: 0,
            max_subscribers: 8,
            max_publishers: 2,
            safe_overflow: true,
            nominal_rate_hz: rate,
        }
    }
}

/// Why a sample was rejected by [`Block::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rejection {
    /// The offending field.
    pub field: &'static str,
    /// What is wrong with it.
    pub reason: RejectReason,
}

/// What is wrong with a rejected field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RejectReason {
    /// NaN or ±inf.
    NonFinite,
    /// Outside its documented range.
    OutOfRange,
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self.reason {
            RejectReason::NonFinite => "is NaN or infinite",
            RejectReason::OutOfRange => "is out of range",
        };
        write!(f, "field `{}` {what}", self.field)
    }
}

impl std::error::Error for Rejection {}

/// A block: a message with its own service.
pub trait Block: Message + ZeroCopySend + Send + Sync + fmt::Debug {
    /// Service name below the bus namespace, e.g. `robot/state`.
    const SERVICE: &'static str;
    /// The service's QoS.
    const QOS: Qos;
    /// The common header.
    fn header(&self) -> &Header;
    /// The common header, mutably.
    fn header_mut(&mut self) -> &mut Header;
    /// Checks every value a consumer would use: finite floats, counts within capacity,
    /// enums within range. Consumers reject (and count) a sample that fails.
    fn validate(&self) -> Result<(), Rejection>;
}

fn finite(values: &[f64], field: &'static str) -> Result<(), Rejection> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Rejection {
            field,
            reason: RejectReason::NonFinite,
        })
    }
}

fn at_most(value: u64, max: usize, field: &'static str) -> Result<(), Rejection> {
    if value as usize <= max {
        Ok(())
    } else {
        Err(Rejection {
            field,
            reason: RejectReason::OutOfRange,
        })
    }
}

fn non_negative(values: &[f64], field: &'static str) -> Result<(), Rejection> {
    finite(values, field)?;
    if values.iter().all(|v| *v >= 0.0) {
        Ok(())
    } else {
        Err(Rejection {
            field,
            reason: RejectReason::OutOfRange,
        })
    }
}

fn unit_quaternion(q: &[f64; 4], field: &'static str) -> Result<(), Rejection> {
    finite(q, field)?;
    let n2: f64 = q.iter().map(|v| v * v).sum();
    if (n2 - 1.0).abs() <= 1e-3 {
        Ok(())
    } else {
        Err(Rejection {
            field,
            reason: RejectReason::OutOfRange,
        })
    }
}

macro_rules! header_access {
    () => {
        fn header(&self) -> &Header {
            &self.header
        }
        fn header_mut(&mut self) -> &mut Header {
            &mut self.header
        }
    };
}

impl Block for RobotState {
    const SERVICE: &'static str = "robot/state";
    const QOS: Qos = Qos::stream(2048, 1000.0);
    header_access!();
    fn validate(&self) -> Result<(), Rejection> {
        finite(&self.ee_position, "ee_position")?;
        unit_quaternion(&self.ee_orientation, "ee_orientation")?;
        finite(&self.ee_linear_velocity, "ee_linear_velocity")?;
        finite(&self.ee_angular_velocity, "ee_angular_velocity")?;
        finite(&self.external_wrench, "external_wrench")?;
        finite(&self.q, "q")?;
        finite(&self.dq, "dq")?;
        finite(&self.tau, "tau")?;
        at_most(self.joints_valid, 1, "joints_valid")?;
        at_most(self.mode, 3, "mode")
    }
}

impl Block for RobotCommand {
    const SERVICE: &'static str = "robot/command";
    const QOS: Qos = Qos::stream(2048, 1000.0);
    header_access!();
    fn validate(&self) -> Result<(), Rejection> {
        finite(&self.target_position, "target_position")?;
        unit_quaternion(&self.target_orientation, "target_orientation")?;
        finite(&self.target_linear_velocity, "target_linear_velocity")?;
        finite(&self.target_angular_velocity, "target_angular_velocity")?;
        non_negative(&self.stiffness, "stiffness")?;
        non_negative(&self.damping, "damping")?;
        finite(&self.feedforward_wrench, "feedforward_wrench")?;
        finite(&self.tau_joint, "tau_joint")?;
        at_most(self.kind, 1, "kind")?;
        at_most(self.holding, 1, "holding")
    }
}

impl Block for PointCloud {
    const SERVICE: &'static str = "camera/points";
    const QOS: Qos = Qos {
        max_subscribers: 5,
        ..Qos::stream(8, 50.0)
    };
    header_access!();
    fn validate(&self) -> Result<(), Rejection> {
        at_most(self.count, MAX_POINTS, "count")?;
        at_most(self.mode, 1, "mode")?;
        finite(&self.camera_pose, "camera_pose")?;
        non_negative(&[self.noise_sigma], "noise_sigma")?;
        finite(&self.points[..3 * self.count as usize], "points")
    }
}

impl Block for DeformableState {
    const SERVICE: &'static str = "estimate/deformable";
    const QOS: Qos = Qos::stream(128, 50.0);
    header_access!();
    fn validate(&self) -> Result<(), Rejection> {
        at_most(self.vertex_count, MAX_VERTICES, "vertex_count")?;
        let n = 3 * self.vertex_count as usize;
        finite(&self.positions[..n], "positions")?;
        finite(&self.velocities[..n], "velocities")?;
        // Occlusion bits only for vertices that exist.
        let vertices = self.vertex_count as u32;
        if vertices < 64 && self.occluded >> vertices != 0 {
            return Err(Rejection {
                field: "occluded",
                reason: RejectReason::OutOfRange,
            });
        }
        non_negative(&[self.quality], "quality")
    }
}

impl Block for Plan {
    const SERVICE: &'static str = "plan";
    const QOS: Qos = Qos::stream(256, 50.0);
    header_access!();
    fn validate(&self) -> Result<(), Rejection> {
        at_most(self.knot_count, MAX_HORIZON, "knot_count")?;
        if self.knot_count == 0 {
            return Err(Rejection {
                field: "knot_count",
                reason: RejectReason::OutOfRange,
            });
        }
        if self.knot_dt_ns <= 0 {
            return Err(Rejection {
                field: "knot_dt_ns",
                reason: RejectReason::OutOfRange,
            });
        }
        let n = 3 * self.knot_count as usize;
        finite(&self.ee_position[..n], "ee_position")?;
        finite(&self.ee_velocity[..n], "ee_velocity")?;
        finite(&self.ee_force[..n], "ee_force")?;
        at_most(self.contact_count, MAX_MODE_BITS, "contact_count")?;
        at_most(self.plastic_count, MAX_MODE_BITS, "plastic_count")?;
        non_negative(&self.stiffness, "stiffness")?;
        non_negative(&self.damping, "damping")?;
        finite(&[self.cost, self.complementarity_violation], "cost")?;
        at_most(self.status, 2, "status")?;
        at_most(self.phase, 3, "phase")?;
        at_most(self.mode, 3, "mode")?;
        at_most(
            self.mode_reason,
            crate::plan::plan_reason::MAX as usize,
            "mode_reason",
        )?;
        at_most(self.candidate_count, MAX_CANDIDATES, "candidate_count")?;
        let c = self.candidate_count as usize;
        finite(&self.candidate_positions[..3 * c], "candidate_positions")?;
        finite(&self.candidate_costs[..c], "candidate_costs")?;
        if c > 0 {
            at_most(self.chosen_candidate, c - 1, "chosen_candidate")?;
        }
        finite(&self.target_position, "target_position")
    }
}

impl Block for BridgeStatus {
    const SERVICE: &'static str = "bridge/status";
    const QOS: Qos = Qos::stream(2048, 1000.0);
    header_access!();
    fn validate(&self) -> Result<(), Rejection> {
        at_most(self.mode, 2, "mode")?;
        at_most(self.hold_reason, 8, "hold_reason")?;
        finite(&self.target_position, "target_position")?;
        finite(&self.tracking_error, "tracking_error")
    }
}

impl Block for SimTruth {
    const SERVICE: &'static str = "sim/truth";
    const QOS: Qos = Qos::stream(128, 50.0);
    header_access!();
    fn validate(&self) -> Result<(), Rejection> {
        at_most(self.vertex_count, MAX_VERTICES, "vertex_count")?;
        finite(
            &self.extreme_points[..3 * self.vertex_count as usize],
            "extreme_points",
        )?;
        finite(&self.centroid, "centroid")?;
        finite(
            &[self.top_surface_height, self.top_extreme_height],
            "heights",
        )?;
        finite(&self.ee_position, "ee_position")?;
        finite(&self.ee_contact_force, "ee_contact_force")?;
        finite(&[self.realtime_factor], "realtime_factor")?;
        non_negative(&[self.pace], "pace")?;
        non_negative(&[self.max_lag_ns as f64], "max_lag_ns")
    }
}

/// Allocates a zeroed block on the heap (blocks can be ~800 KB: too large for a thread's
/// stack). All-zero bytes are a valid value of every block. Not for hot paths.
pub fn boxed_zeroed<B: Block>() -> Box<B> {
    // SAFETY: blocks consist only of u64/i64/f64 and arrays/structs of them, for which the
    // all-zero bit pattern is a valid value.
    unsafe { Box::<B>::new_zeroed().assume_init() }
}

/// The raw bytes of a block (its CDR body).
pub fn as_bytes<B: Block>(block: &B) -> &[u8] {
    // SAFETY: a block is #[repr(C)] without padding (checked at compile time by `message!`),
    // so every byte is initialised.
    unsafe { core::slice::from_raw_parts(block as *const B as *const u8, size_of::<B>()) }
}

/// Reads a block from its raw bytes (e.g. a recorded CDR body). `None` when the length is wrong.
pub fn from_bytes<B: Block>(bytes: &[u8]) -> Option<Box<B>> {
    if bytes.len() != size_of::<B>() {
        return None;
    }
    let mut out = boxed_zeroed::<B>();
    // SAFETY: lengths are equal, any bit pattern is a valid block, and the regions are distinct.
    unsafe {
        core::ptr::copy_nonoverlapping(
            bytes.as_ptr(),
            out.as_mut() as *mut B as *mut u8,
            size_of::<B>(),
        )
    };
    Some(out)
}
