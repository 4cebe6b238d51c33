//! Typed subscriber: zero-copy samples stamped with their receive time.

use core::marker::PhantomData;
use core::ops::Deref;
use core::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use knead_blocks::{Block, Rejection};

use crate::clock::monotonic_ns;
use crate::error::{OpenError, ReceiveError};
use crate::node::BusNode;
use crate::service::BlockService;

/// A received sample: a view into shared memory plus the time it was taken.
pub struct Received<B: Block> {
    sample: Sample<ipc::Service, B, ()>,
    /// When it was received (CLOCK_MONOTONIC ns).
    pub recv_ns: u64,
}

impl<B: Block> Deref for Received<B> {
    type Target = B;
    fn deref(&self) -> &B {
        self.sample.payload()
    }
}

/// Builder for a [`Subscriber`].
pub struct SubscriberBuilder<'n, B: Block> {
    node: &'n BusNode,
    service: &'static str,
    buffer: usize,
    _block: PhantomData<B>,
}

impl<'n, B: Block> SubscriberBuilder<'n, B> {
    /// The service to open below `knead/` (default `B::SERVICE`): a block type can travel on
    /// more than one service, as the point cloud does on `camera/points` and
    /// `sim/particles` ([`knead_blocks::BlockKind::service`]).
    pub fn on_service(mut self, service: &'static str) -> Self {
        self.service = service;
        self
    }

    pub(crate) fn new(node: &'n BusNode) -> Self {
        SubscriberBuilder {
            node,
            service: B::SERVICE,
            buffer: 1,
            _block: PhantomData,
        }
    }

    /// Samples buffered for this subscriber (default 1: only the newest matters to a
    /// controller). Capped at the service's QoS buffer.
    pub fn buffer(mut self, value: usize) -> Self {
        self.buffer = value.clamp(1, B::QOS.buffer);
        self
    }

    /// The deepest buffer the service allows, for consumers that must see every sample
    /// (recorder, tests).
    pub fn every_sample(self) -> Self {
        let depth = B::QOS.buffer;
        self.buffer(depth)
    }

    /// Opens (or creates) the service and creates the subscriber and its listener.
    pub fn create(self) -> Result<Subscriber<B>, OpenError> {
        let service = BlockService::<B>::open(self.node, self.service)?;
        let port = service
            .data
            .subscriber_builder()
            .buffer_size(self.buffer)
            .create()
            .map_err(|e| OpenError::Port {
                port: "subscriber",
                service: service.name.clone(),
                detail: format!("{e:?}"),
            })?;
        let listener = service
            .event
            .listener_builder()
            .create()
            .map_err(|e| OpenError::Port {
                port: "listener",
                service: service.name.clone(),
                detail: format!("{e:?}"),
            })?;
        Ok(Subscriber {
            port,
            listener,
            rejected: 0,
            service,
        })
    }
}

/// A typed subscriber on `knead/<B::SERVICE>`.
pub struct Subscriber<B: Block> {
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, B, ()>,
    listener: Listener<ipc::Service>,
    rejected: u64,
    service: BlockService<B>,
}

impl<B: Block> Subscriber<B> {
    /// Full service name.
    pub fn service_name(&self) -> &str {
        &self.service.name
    }

    /// The next buffered sample, if any (oldest first).
    pub fn receive(&self) -> Result<Option<Received<B>>, ReceiveError> {
        match self.port.receive() {
            Ok(Some(sample)) => Ok(Some(Received {
                sample,
                recv_ns: monotonic_ns(),
            })),
            Ok(None) => Ok(None),
            Err(e) => Err(ReceiveError {
                service: self.service.name.clone(),
                detail: format!("{e:?}"),
            }),
        }
    }

    /// The newest buffered sample, discarding older ones.
    pub fn latest(&self) -> Result<Option<Received<B>>, ReceiveError> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest)
    }

    /// The newest sample that passes [`Block::validate`]; rejected ones are counted
    /// ([`Subscriber::rejected`]) and the last rejection is returned beside it.
    pub fn latest_valid(
        &mut self,
    ) -> Result<(Option<Received<B>>, Option<Rejection>), ReceiveError> {
        let mut newest = None;
        let mut last_rejection = None;
        while let Some(s) = self.receive()? {
            match s.validate() {
                Ok(()) => newest = Some(s),
                Err(r) => {
                    self.rejected += 1;
                    last_rejection = Some(r);
                }
            }
        }
        Ok((newest, last_rejection))
    }

    /// Samples rejected by [`latest_valid`](Self::latest_valid) so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// True when a sample is waiting.
    pub fn has_samples(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }

    /// Consumes pending wake-up notifications (a WaitSet busy-loops otherwise).
    pub fn drain_notifications(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// Blocks until a notification arrives or `timeout` passes; true if one arrived.
    pub fn wait_notification(&self, timeout: Duration) -> bool {
        matches!(self.listener.timed_wait(|_| {}, timeout), Ok(n) if n > 0)
    }

    /// Publishers currently connected (a dead producer still counts until its node is
    /// cleaned up: see [`BusNode::cleanup_dead_nodes`]).
    pub fn publisher_count(&self) -> usize {
        self.service.data.dynamic_config().number_of_publishers()
    }

    pub(crate) fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}
