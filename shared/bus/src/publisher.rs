//! Typed publisher: loans a sample in shared memory, lets the caller fill it in place, stamps
//! the header and wakes the subscribers. Nothing allocates on this path.

use core::marker::PhantomData;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use knead_blocks::Block;

use crate::clock::monotonic_ns;
use crate::error::{OpenError, PublishError};
use crate::node::BusNode;
use crate::service::BlockService;

/// What [`Publisher::publish`] sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Published {
    /// Header sequence number given to the sample.
    pub seq: u64,
    /// Publish stamp (CLOCK_MONOTONIC ns).
    pub stamp_ns: u64,
    /// Subscribers the sample reached.
    pub delivered: usize,
}

/// Builder for a [`Publisher`].
pub struct PublisherBuilder<'n, B: Block> {
    node: &'n BusNode,
    service: &'static str,
    notify: bool,
    _block: PhantomData<B>,
}

impl<'n, B: Block> PublisherBuilder<'n, B> {
    /// The service to open below `knead/` (default `B::SERVICE`): a block type can travel on
    /// more than one service, as the point cloud does on `camera/points` and
    /// `sim/particles` ([`knead_blocks::BlockKind::service`]).
    pub fn on_service(mut self, service: &'static str) -> Self {
        self.service = service;
        self
    }

    pub(crate) fn new(node: &'n BusNode) -> Self {
        PublisherBuilder {
            node,
            service: B::SERVICE,
            notify: true,
            _block: PhantomData,
        }
    }

    /// Whether each sample also signals the event service (default true). Without it,
    /// subscribers must poll.
    pub fn notify(mut self, value: bool) -> Self {
        self.notify = value;
        self
    }

    /// Opens (or creates) the service and creates the publisher.
    pub fn create(self) -> Result<Publisher<B>, OpenError> {
        let service = BlockService::<B>::open(self.node, self.service)?;
        let port = service
            .data
            .publisher_builder()
            .create()
            .map_err(|e| OpenError::Port {
                port: "publisher",
                service: service.name.clone(),
                detail: format!("{e:?}"),
            })?;
        let notifier = if self.notify {
            Some(
                service
                    .event
                    .notifier_builder()
                    .create()
                    .map_err(|e| OpenError::Port {
                        port: "notifier",
                        service: service.name.clone(),
                        detail: format!("{e:?}"),
                    })?,
            )
        } else {
            None
        };
        Ok(Publisher {
            port,
            notifier,
            seq: 0,
            service,
        })
    }
}

/// A typed publisher on `knead/<B::SERVICE>`.
pub struct Publisher<B: Block> {
    // Ports drop before the service factories they were created from.
    port: iceoryx2::port::publisher::Publisher<ipc::Service, B, ()>,
    notifier: Option<Notifier<ipc::Service>>,
    seq: u64,
    service: BlockService<B>,
}

impl<B: Block> Publisher<B> {
    /// Full service name.
    pub fn service_name(&self) -> &str {
        &self.service.name
    }

    /// Subscribers currently connected to the service.
    pub fn subscriber_count(&self) -> usize {
        self.service.data.dynamic_config().number_of_subscribers()
    }

    /// Sequence number of the last sample sent (0 before the first).
    pub fn last_seq(&self) -> u64 {
        self.seq
    }

    /// Loans a zeroed sample, lets `fill` write it in place, then sets `header.seq` (previous
    /// + 1) and `header.stamp_ns` (now), sends and notifies.
    pub fn publish(&mut self, fill: impl FnOnce(&mut B)) -> Result<Published, PublishError> {
        self.publish_raw(true, fill)
    }

    /// Like [`publish`](Self::publish), but copies `block` into the sample.
    pub fn publish_copy(&mut self, block: &B) -> Result<Published, PublishError> {
        self.publish_raw(false, |dst| {
            // SAFETY: both are valid, distinct blocks of the same type.
            unsafe { core::ptr::copy_nonoverlapping(block as *const B, dst as *mut B, 1) }
        })
    }

    /// Like [`publish`](Self::publish), but keeps the `seq` that `fill` wrote (for
    /// `knead replay`, which republishes recorded sequence numbers).
    pub fn publish_keep_seq(
        &mut self,
        fill: impl FnOnce(&mut B),
    ) -> Result<Published, PublishError> {
        let mut sample = self.loan(true)?;
        fill(sample.payload_mut());
        let seq = sample.payload().header().seq;
        self.seq = seq;
        self.send(sample)
    }

    fn publish_raw(
        &mut self,
        zero: bool,
        fill: impl FnOnce(&mut B),
    ) -> Result<Published, PublishError> {
        let mut sample = self.loan(zero)?;
        fill(sample.payload_mut());
        self.seq += 1;
        sample.payload_mut().header_mut().seq = self.seq;
        self.send(sample)
    }

    fn loan(
        &mut self,
        zero: bool,
    ) -> Result<iceoryx2::sample_mut::SampleMut<ipc::Service, B, ()>, PublishError> {
        let mut uninit = self.port.loan_uninit().map_err(|e| PublishError::Loan {
            service: self.service.name.clone(),
            detail: format!("{e:?}"),
        })?;
        let ptr = uninit.payload_mut().as_mut_ptr();
        if zero {
            // SAFETY: `ptr` points to one loaned, exclusively owned block; all-zero bytes are a
            // valid block.
            unsafe { core::ptr::write_bytes(ptr, 0, 1) };
        }
        // SAFETY: zeroed above, or about to be overwritten whole by `publish_copy`. Shared
        // memory is always initialised at the OS level; any bit pattern is a valid block.
        Ok(unsafe { uninit.assume_init() })
    }

    fn send(
        &mut self,
        mut sample: iceoryx2::sample_mut::SampleMut<ipc::Service, B, ()>,
    ) -> Result<Published, PublishError> {
        let seq = sample.payload().header().seq;
        let stamp_ns = monotonic_ns();
        sample.payload_mut().header_mut().stamp_ns = stamp_ns;
        let delivered = sample.send().map_err(|e| PublishError::Send {
            service: self.service.name.clone(),
            detail: format!("{e:?}"),
        })?;
        if let Some(n) = &self.notifier {
            // A failed wake-up is not a lost sample: pollers and the next notification still
            // find it.
            let _ = n.notify();
        }
        Ok(Published {
            seq,
            stamp_ns,
            delivered,
        })
    }
}
