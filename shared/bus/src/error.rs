//! One error enum per operation.

use thiserror::Error;

/// Creating a [`BusNode`](crate::BusNode) failed.
#[derive(Debug, Error)]
pub enum NodeError {
    /// The node name is not a valid iceoryx2 node name.
    #[error("invalid node name `{0}`")]
    InvalidName(String),
    /// iceoryx2 refused to create the node (shared memory or permissions).
    #[error("cannot create iceoryx2 node `{name}`: {detail}")]
    Create {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        detail: String,
    },
}

/// Opening a block's service, or a port on it, failed.
#[derive(Debug, Error)]
pub enum OpenError {
    /// The service name is not a valid iceoryx2 service name.
    #[error("invalid service name `{0}`")]
    InvalidName(String),
    /// The service exists with a different block layout: the two binaries were built from
    /// different versions of shared/blocks.
    #[error(
        "service `{service}` carries {block} with layout hash {theirs}, this binary has {ours}: \
         rebuild both from the same shared/blocks"
    )]
    LayoutMismatch {
        /// Service name.
        service: String,
        /// Block type.
        block: &'static str,
        /// This binary's layout hash.
        ours: String,
        /// The existing service's layout hash (`none` if it has none).
        theirs: String,
    },
    /// iceoryx2 could not open or create the publish-subscribe service.
    #[error("cannot open service `{service}`: {detail}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// iceoryx2 could not open or create the event service beside it.
    #[error("cannot open event service `{service}`: {detail}")]
    Event {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A port (publisher, subscriber, notifier, listener) could not be created, e.g. the
    /// service's maximum number of ports is reached.
    #[error("cannot create {port} on `{service}`: {detail}")]
    Port {
        /// Port kind.
        port: &'static str,
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
}

/// Publishing a sample failed.
#[derive(Debug, Error)]
pub enum PublishError {
    /// No sample could be loaned: all are in flight (a subscriber holds too many).
    #[error("cannot loan a sample on `{service}`: {detail}")]
    Loan {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// The sample could not be delivered.
    #[error("cannot send on `{service}`: {detail}")]
    Send {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
}

/// Receiving failed.
#[derive(Debug, Error)]
#[error("cannot receive on `{service}`: {detail}")]
pub struct ReceiveError {
    /// Service name.
    pub service: String,
    /// iceoryx2's error.
    pub detail: String,
}

/// A wait loop failed.
#[derive(Debug, Error)]
pub enum WaitError {
    /// The WaitSet could not be created or an attachment failed.
    #[error("cannot set up the wait loop: {0}")]
    Setup(String),
    /// Waiting failed.
    #[error("waiting failed: {0}")]
    Wait(String),
}
