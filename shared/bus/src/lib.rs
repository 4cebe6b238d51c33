//! knead's bus: typed iceoryx2 publish-subscribe ports for the blocks of `knead-blocks`.
//!
//! - Each block travels on `knead/<service>` with the QoS defined beside the block, plus an
//!   event service of the same name that wakes consumers ([`WaitLoop`]).
//! - A service records its block's layout hash; a binary built from another version of the
//!   blocks is refused with [`OpenError::LayoutMismatch`], naming both hashes.
//! - Publishing loans a sample in shared memory and fills it in place; nothing allocates on
//!   the publish or receive path.
//! - Every process removes the stale resources of dead nodes at start
//!   ([`BusNode::cleanup_dead_nodes`]); SIGINT/SIGTERM end every wait cleanly.
//! - Services are owner-only (iceoryx2's default permissions): another local user can neither
//!   read nor publish.
//!
//! ```no_run
//! use knead_blocks::RobotState;
//! use knead_bus::BusNode;
//! let node = BusNode::create("example").unwrap();
//! let mut publisher = node.publisher::<RobotState>().create().unwrap();
//! let subscriber = node.subscriber::<RobotState>().every_sample().create().unwrap();
//! publisher.publish(|s| {
//!     s.ee_orientation = [0.0, 0.0, 0.0, 1.0];
//!     s.ee_position = [0.4, 0.0, 0.3];
//! }).unwrap();
//! let got = subscriber.receive().unwrap().unwrap();
//! assert_eq!(got.ee_position[0], 0.4);
//! assert_eq!(got.header.seq, 1);
//! ```

pub mod clock;
mod error;
mod node;
mod publisher;
mod service;
mod subscriber;
mod wait;

pub use error::{NodeError, OpenError, PublishError, ReceiveError, WaitError};
pub use node::{
    BusNode, Cleanup, DEFAULT_PREFIX, NAMESPACE, PREFIX_ENV, bus_config, bus_config_with_prefix,
    cleanup_dead_nodes, list_services, remove_bus_resources, service_name,
};
pub use publisher::{Published, Publisher, PublisherBuilder};
pub use service::{LAYOUT_HASH_KEY, with_qos};
pub use subscriber::{Received, Subscriber, SubscriberBuilder};
pub use wait::{Flow, WaitExit, WaitLoop, Wake, Wakeable};

use knead_blocks::Block;

impl BusNode {
    /// A publisher of `B` on its service.
    pub fn publisher<B: Block>(&self) -> PublisherBuilder<'_, B> {
        PublisherBuilder::new(self)
    }

    /// A subscriber of `B` on its service.
    pub fn subscriber<B: Block>(&self) -> SubscriberBuilder<'_, B> {
        SubscriberBuilder::new(self)
    }
}
