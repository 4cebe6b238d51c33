//! The closed set of block types, for code that handles every service at run time (recorder,
//! `knead log`, `knead replay`, `knead bench bus`).

use crate::block::{Block, Qos};
use crate::schema::{Message, MessageInfo};

/// One of the block types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BlockKind {
    /// [`RobotState`](crate::RobotState) on `robot/state`.
    RobotState,
    /// [`RobotCommand`](crate::RobotCommand) on `robot/command`.
    RobotCommand,
    /// [`PointCloud`](crate::PointCloud) on `camera/points`.
    PointCloud,
    /// [`DeformableState`](crate::DeformableState) on `estimate/deformable`.
    DeformableState,
    /// [`Plan`](crate::Plan) on `plan`.
    Plan,
    /// [`BridgeStatus`](crate::BridgeStatus) on `bridge/status`.
    BridgeStatus,
    /// [`SimTruth`](crate::SimTruth) on `sim/truth`.
    SimTruth,
    /// [`PointCloud`](crate::PointCloud) on `sim/particles`: every MPM particle of every
    /// camera frame, in every camera mode — the truth tasks are judged on. The same block
    /// type as `camera/points`, on a service of its own.
    SimParticles,
}

/// The service of [`BlockKind::SimParticles`].
pub const SIM_PARTICLES_SERVICE: &str = "sim/particles";

/// Runs `$body` with the type alias `$B` bound to the block type of `$kind`.
///
/// ```
/// use knead_blocks::{BlockKind, with_block, Block};
/// let name = with_block!(BlockKind::Plan, B => B::SERVICE);
/// assert_eq!(name, "plan");
/// ```
#[macro_export]
macro_rules! with_block {
    ($kind:expr, $B:ident => $body:expr) => {
        match $kind {
            $crate::BlockKind::RobotState => {
                type $B = $crate::RobotState;
                $body
            }
            $crate::BlockKind::RobotCommand => {
                type $B = $crate::RobotCommand;
                $body
            }
            $crate::BlockKind::PointCloud => {
                type $B = $crate::PointCloud;
                $body
            }
            $crate::BlockKind::DeformableState => {
                type $B = $crate::DeformableState;
                $body
            }
            $crate::BlockKind::Plan => {
                type $B = $crate::Plan;
                $body
            }
            $crate::BlockKind::BridgeStatus => {
                type $B = $crate::BridgeStatus;
                $body
            }
            $crate::BlockKind::SimTruth => {
                type $B = $crate::SimTruth;
                $body
            }
            $crate::BlockKind::SimParticles => {
                type $B = $crate::PointCloud;
                $body
            }
        }
    };
}

impl BlockKind {
    /// Every block type, in a fixed order.
    pub const ALL: [BlockKind; 8] = [
        BlockKind::RobotState,
        BlockKind::RobotCommand,
        BlockKind::PointCloud,
        BlockKind::DeformableState,
        BlockKind::Plan,
        BlockKind::BridgeStatus,
        BlockKind::SimTruth,
        BlockKind::SimParticles,
    ];

    /// Layout descriptor.
    pub fn info(self) -> &'static MessageInfo {
        with_block!(self, B => B::info())
    }

    /// Service name below the namespace (a block type's own `SERVICE`, except for kinds that
    /// carry a type on a service of their own).
    pub fn service(self) -> &'static str {
        match self {
            BlockKind::SimParticles => SIM_PARTICLES_SERVICE,
            _ => with_block!(self, B => B::SERVICE),
        }
    }

    /// QoS.
    pub fn qos(self) -> Qos {
        with_block!(self, B => B::QOS)
    }

    /// Size in bytes.
    pub fn size(self) -> usize {
        self.info().size
    }

    /// MCAP topic: `/knead/<service>`.
    pub fn topic(self) -> String {
        format!("/knead/{}", self.service())
    }

    /// The kind carried on `topic` (as written by [`BlockKind::topic`]).
    pub fn from_topic(topic: &str) -> Option<BlockKind> {
        BlockKind::ALL.into_iter().find(|k| k.topic() == topic)
    }

    /// The first kind whose MCAP schema name is `name` (`knead_msgs/msg/<Type>`; a type on
    /// two services, as PointCloud is, gives its own service's kind: tell them by topic).
    pub fn from_schema_name(name: &str) -> Option<BlockKind> {
        BlockKind::ALL
            .into_iter()
            .find(|k| k.info().schema_name() == name)
    }

    /// Validates raw bytes as a block of this kind: length, then [`Block::validate`].
    pub fn validate_bytes(self, bytes: &[u8]) -> Result<(), String> {
        with_block!(self, B => {
            let block = crate::block::from_bytes::<B>(bytes).ok_or_else(|| {
                format!("{} bytes where a {} has {}", bytes.len(), B::info().name, size_of::<B>())
            })?;
            block.validate().map_err(|e| e.to_string())
        })
    }
}
