//! A deterministic test pattern over every leaf of a block, shared by the Rust and Python
//! round-trip tests: leaf `i` (in byte order) of kind `k` holds `pattern(k, i)`, except the
//! header's `seq` and `stamp_ns`, which the bus sets.

use std::sync::OnceLock;

use crate::kind::BlockKind;
use crate::schema::{Leaf, Primitive};

/// Every leaf of `kind`, computed once.
fn leaves(kind: BlockKind) -> &'static [Leaf] {
    static LEAVES: [OnceLock<Vec<Leaf>>; BlockKind::ALL.len()] =
        [const { OnceLock::new() }; BlockKind::ALL.len()];
    LEAVES[kind as usize].get_or_init(|| kind.info().leaves())
}

/// The raw 8 bytes leaf `index` of `kind` carries in the pattern.
pub fn pattern_bits(kind: BlockKind, leaf: &Leaf, index: usize) -> [u8; 8] {
    let base = (kind as u64 + 1) * 1_000_000 + index as u64;
    match leaf.primitive {
        Primitive::F64 => (base as f64 + 0.25).to_le_bytes(),
        Primitive::U64 => base.to_le_bytes(),
        Primitive::I64 => (-(base as i64)).to_le_bytes(),
    }
}

/// True for the leaves the bus overwrites on publish.
pub fn set_by_bus(leaf: &Leaf) -> bool {
    leaf.path == "header.seq" || leaf.path == "header.stamp_ns"
}

/// Writes the pattern into the raw bytes of a block of `kind`.
pub fn fill_pattern(kind: BlockKind, bytes: &mut [u8]) {
    assert_eq!(bytes.len(), kind.size());
    for (i, leaf) in leaves(kind).iter().enumerate() {
        bytes[leaf.offset..leaf.offset + 8].copy_from_slice(&pattern_bits(kind, leaf, i));
    }
}

/// The first leaf whose bytes differ from the pattern (ignoring those set by the bus).
pub fn pattern_mismatch(kind: BlockKind, bytes: &[u8]) -> Option<String> {
    if bytes.len() != kind.size() {
        return Some(format!("{} bytes, expected {}", bytes.len(), kind.size()));
    }
    for (i, leaf) in leaves(kind).iter().enumerate() {
        if set_by_bus(leaf) {
            continue;
        }
        let want = pattern_bits(kind, leaf, i);
        if bytes[leaf.offset..leaf.offset + 8] != want {
            return Some(format!(
                "{}: {:?} != {:?}",
                leaf.path,
                &bytes[leaf.offset..leaf.offset + 8],
                want
            ));
        }
    }
    None
}
