//! What crosses the link: one zenoh sample per block, on key `knead/<host>/<service>`.
//!
//! - The payload is the block's raw bytes, exactly as they lie in shared memory (its CDR body,
//!   see `knead-blocks`): no serialisation step on either side.
//! - The attachment is 16 bytes: the block's layout hash, then its header sequence number,
//!   both little-endian `u64`. The receiver compares the hash with its own build's before it
//!   publishes anything, so two builds of different block versions refuse to talk across hosts
//!   as they do on one.
//! - Clock probes are queries on `knead-clock/<host>`; the reply's payload is two
//!   little-endian `u64` CLOCK_MONOTONIC stamps: when the query arrived and when the reply
//!   left.

use knead_blocks::BlockKind;

/// Bytes of the attachment.
pub const ATTACHMENT_LEN: usize = 16;

/// Bytes of a clock reply.
pub const CLOCK_REPLY_LEN: usize = 16;

/// The zenoh key a host's block service travels on.
pub fn block_key(host: &str, kind: BlockKind) -> String {
    format!("knead/{host}/{}", kind.service())
}

/// The key expression of every block service of `host`.
pub fn host_blocks(host: &str) -> String {
    format!("knead/{host}/**")
}

/// The zenoh key a host answers clock probes on.
pub fn clock_key(host: &str) -> String {
    format!("knead-clock/{host}")
}

/// The block kind a key of `host` carries, if it names one.
pub fn kind_of_key(host: &str, key: &str) -> Option<BlockKind> {
    let service = key
        .strip_prefix("knead/")?
        .strip_prefix(host)?
        .strip_prefix('/')?;
    BlockKind::ALL.into_iter().find(|k| k.service() == service)
}

/// The attachment of one block sample.
pub fn attachment(layout_hash: u64, seq: u64) -> [u8; ATTACHMENT_LEN] {
    let mut out = [0u8; ATTACHMENT_LEN];
    out[..8].copy_from_slice(&layout_hash.to_le_bytes());
    out[8..].copy_from_slice(&seq.to_le_bytes());
    out
}

/// Layout hash and sequence number of an attachment; `None` when it is not 16 bytes.
pub fn read_attachment(bytes: &[u8]) -> Option<(u64, u64)> {
    two_u64(bytes)
}

/// A clock reply: receive and send stamps.
pub fn clock_reply(received_ns: u64, sent_ns: u64) -> [u8; CLOCK_REPLY_LEN] {
    attachment(received_ns, sent_ns)
}

/// Receive and send stamps of a clock reply; `None` when it is not 16 bytes.
pub fn read_clock_reply(bytes: &[u8]) -> Option<(u64, u64)> {
    two_u64(bytes)
}

fn two_u64(bytes: &[u8]) -> Option<(u64, u64)> {
    if bytes.len() != 16 {
        return None;
    }
    let a = u64::from_le_bytes(bytes[..8].try_into().ok()?);
    let b = u64::from_le_bytes(bytes[8..].try_into().ok()?);
    Some((a, b))
}
