//! Typed ends of the link for a block kind chosen at run time: an outbound end drains a local
//! subscriber's samples as raw bytes; an inbound end publishes a peer's raw bytes on the local
//! bus, its stamps taken onto this host's clock.

use knead_blocks::{Block, BlockKind, HEADER_FLAG_FORWARDED, Header, as_bytes, with_block};
use knead_bus::{BusNode, OpenError, Publisher, Subscriber, Wakeable};

/// A local service whose samples go to the peer.
pub trait Outbound {
    /// The block kind.
    fn kind(&self) -> BlockKind;
    /// What the wait loop waits on.
    fn wakeable(&self) -> &dyn Wakeable;
    /// Hands every buffered sample's raw bytes and sequence number to `send`.
    fn drain(&self, send: &mut dyn FnMut(&[u8], u64));
}

struct TypedOutbound<B: Block>(BlockKind, Subscriber<B>);

impl<B: Block> Outbound for TypedOutbound<B> {
    fn kind(&self) -> BlockKind {
        self.0
    }
    fn wakeable(&self) -> &dyn Wakeable {
        &self.1
    }
    fn drain(&self, send: &mut dyn FnMut(&[u8], u64)) {
        while let Ok(Some(sample)) = self.1.receive() {
            send(as_bytes::<B>(&sample), sample.header().seq);
        }
    }
}

/// Subscribes to `kind`'s service, keeping every sample the service's QoS buffers.
pub fn outbound(node: &BusNode, kind: BlockKind) -> Result<Box<dyn Outbound>, OpenError> {
    with_block!(kind, B => {
        let sub = node.subscriber::<B>().on_service(kind.service()).every_sample().create()?;
        Ok(Box::new(TypedOutbound(kind, sub)) as Box<dyn Outbound>)
    })
}

/// A peer's service published on the local bus.
pub trait Inbound {
    /// The block kind.
    fn kind(&self) -> BlockKind;
    /// Publishes `body` (exactly one block's bytes, checked by the caller) with the peer's
    /// sequence number, its stamps moved onto this host's clock by `offset_ns` (the peer's
    /// clock minus ours); returns the header as published.
    fn publish(&mut self, body: &[u8], offset_ns: i64) -> Result<Header, String>;
}

struct TypedInbound<B: Block>(BlockKind, Publisher<B>);

impl<B: Block> Inbound for TypedInbound<B> {
    fn kind(&self) -> BlockKind {
        self.0
    }
    fn publish(&mut self, body: &[u8], offset_ns: i64) -> Result<Header, String> {
        if body.len() != size_of::<B>() {
            return Err(format!(
                "{} bytes for a {}-byte block",
                body.len(),
                size_of::<B>()
            ));
        }
        let mut published = Header::ZERO;
        self.1
            .publish_keep_seq(|dst| {
                // SAFETY: `body` holds exactly one block's bytes (checked above), any bit pattern
                // is a valid block, and the loaned sample does not overlap the zenoh buffer.
                unsafe {
                    core::ptr::copy_nonoverlapping(
                        body.as_ptr(),
                        dst as *mut B as *mut u8,
                        size_of::<B>(),
                    )
                };
                to_local_clock(dst.header_mut(), offset_ns);
                published = *dst.header();
            })
            .map(|p| {
                published.stamp_ns = p.stamp_ns;
                published
            })
            .map_err(|e| e.to_string())
    }
}

/// Opens a publisher on `kind`'s service (creating the service, so local consumers find it
/// before the first sample arrives).
pub fn inbound(node: &BusNode, kind: BlockKind) -> Result<Box<dyn Inbound>, OpenError> {
    with_block!(kind, B => {
        let publisher = node.publisher::<B>().on_service(kind.service()).create()?;
        Ok(Box::new(TypedInbound(kind, publisher)) as Box<dyn Inbound>)
    })
}

/// Moves a forwarded header's CLOCK_MONOTONIC stamps onto this host's clock (`offset_ns` is
/// the peer's clock minus ours) and marks it forwarded. The peer's publish stamp goes to
/// `original_stamp_ns`; `stamp_ns` becomes this gateway's own publish stamp, so the hop is
/// `stamp_ns − original_stamp_ns` and every other difference within the header (transport,
/// compute, end to end) keeps its value. Zero stamps (unused slots) stay zero; scene time is
/// shared by both hosts and is not touched.
pub fn to_local_clock(h: &mut Header, offset_ns: i64) {
    let map = |t: u64| {
        if t == 0 {
            0
        } else {
            (t as i128 - offset_ns as i128).clamp(1, u64::MAX as i128) as u64
        }
    };
    h.original_stamp_ns = map(h.stamp_ns);
    h.origin_stamp_ns = map(h.origin_stamp_ns);
    for input in &mut h.inputs {
        if input.stamp_ns != 0 {
            input.stamp_ns = map(input.stamp_ns);
            input.recv_ns = map(input.recv_ns);
        }
    }
    h.flags |= HEADER_FLAG_FORWARDED;
}
