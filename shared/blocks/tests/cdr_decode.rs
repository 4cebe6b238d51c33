//! Block bytes are exactly the CDR body of their ros2msg schema: the schema *text* is parsed
//! here independently, the bytes are decoded with `cdr-encoding` following that parse, and
//! every field is compared with what Rust wrote.

use std::fmt;

use cdr_encoding::CdrDeserializer;
use knead_blocks::testing::{fill_pattern, pattern_mismatch};
use knead_blocks::{BlockKind, Message, RobotState, as_bytes, boxed_zeroed, with_block};
use serde::de::{self, DeserializeSeed, SeqAccess, Visitor};

/// A type from the schema text.
#[derive(Debug, Clone)]
enum Ty {
    Prim(&'static str),
    Array(Box<Ty>, usize),
    Struct(Vec<(String, Ty)>),
}

/// Parses a rosbag2-style concatenated ros2msg text.
fn parse_schema(text: &str) -> Ty {
    let sep = "=".repeat(80);
    let mut sections = text.split(&sep);
    let main = sections.next().unwrap();
    let mut defs = std::collections::HashMap::new();
    for s in sections {
        let s = s.trim_start_matches('\n');
        let (head, body) = s.split_once('\n').unwrap();
        let name = head
            .strip_prefix("MSG: ")
            .expect("MSG: header")
            .trim()
            .to_string();
        defs.insert(name, body.to_string());
    }
    parse_fields(main, &defs)
}

fn parse_fields(body: &str, defs: &std::collections::HashMap<String, String>) -> Ty {
    let mut fields = Vec::new();
    for line in body.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (ty, name) = line.split_once(' ').unwrap();
        let (base, count) = match ty.split_once('[') {
            Some((b, rest)) => (
                b,
                Some(rest.trim_end_matches(']').parse::<usize>().unwrap()),
            ),
            None => (ty, None),
        };
        let base_ty = match base {
            "float64" => Ty::Prim("f64"),
            "uint64" => Ty::Prim("u64"),
            "int64" => Ty::Prim("i64"),
            nested => parse_fields(&defs[nested], defs),
        };
        let t = match count {
            Some(n) => Ty::Array(Box::new(base_ty), n),
            None => base_ty,
        };
        fields.push((name.trim().to_string(), t));
    }
    Ty::Struct(fields)
}

/// Leaf paths of a schema type, in order.
fn schema_paths(ty: &Ty, prefix: &str, out: &mut Vec<String>) {
    match ty {
        Ty::Prim(_) => out.push(prefix.to_string()),
        Ty::Array(inner, n) => {
            for i in 0..*n {
                schema_paths(inner, &format!("{prefix}[{i}]"), out);
            }
        }
        Ty::Struct(fields) => {
            for (name, t) in fields {
                let p = if prefix.is_empty() {
                    name.clone()
                } else {
                    format!("{prefix}.{name}")
                };
                schema_paths(t, &p, out);
            }
        }
    }
}

/// Decodes per the schema, pushing each leaf's value as raw 8 bytes.
struct Decode<'a> {
    ty: &'a Ty,
    out: &'a mut Vec<[u8; 8]>,
}

impl<'de> DeserializeSeed<'de> for Decode<'_> {
    type Value = ();
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        match self.ty {
            Ty::Prim("f64") => d.deserialize_f64(PrimVisitor(self.out)),
            Ty::Prim("u64") => d.deserialize_u64(PrimVisitor(self.out)),
            Ty::Prim(_) => d.deserialize_i64(PrimVisitor(self.out)),
            Ty::Array(_, n) => d.deserialize_tuple(
                *n,
                SeqVisitor {
                    ty: self.ty,
                    out: self.out,
                },
            ),
            Ty::Struct(f) => d.deserialize_tuple(
                f.len(),
                SeqVisitor {
                    ty: self.ty,
                    out: self.out,
                },
            ),
        }
    }
}

struct PrimVisitor<'a>(&'a mut Vec<[u8; 8]>);

impl<'de> Visitor<'de> for PrimVisitor<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an 8-byte primitive")
    }
    fn visit_f64<E>(self, v: f64) -> Result<(), E> {
        self.0.push(v.to_le_bytes());
        Ok(())
    }
    fn visit_u64<E>(self, v: u64) -> Result<(), E> {
        self.0.push(v.to_le_bytes());
        Ok(())
    }
    fn visit_i64<E>(self, v: i64) -> Result<(), E> {
        self.0.push(v.to_le_bytes());
        Ok(())
    }
}

struct SeqVisitor<'a> {
    ty: &'a Ty,
    out: &'a mut Vec<[u8; 8]>,
}

impl<'de> Visitor<'de> for SeqVisitor<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a fixed sequence")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        match self.ty {
            Ty::Array(inner, n) => {
                for _ in 0..*n {
                    seq.next_element_seed(Decode {
                        ty: inner,
                        out: &mut *self.out,
                    })?;
                }
            }
            Ty::Struct(fields) => {
                for (_, t) in fields {
                    seq.next_element_seed(Decode {
                        ty: t,
                        out: &mut *self.out,
                    })?;
                }
            }
            Ty::Prim(_) => unreachable!(),
        }
        Ok(())
    }
}

fn decode(kind: BlockKind, bytes: &[u8]) -> (Vec<String>, Vec<[u8; 8]>) {
    let ty = parse_schema(&kind.info().ros2msg());
    let mut paths = Vec::new();
    schema_paths(&ty, "", &mut paths);
    let mut values = Vec::new();
    let mut de = CdrDeserializer::<byteorder::LittleEndian>::new(bytes);
    Decode {
        ty: &ty,
        out: &mut values,
    }
    .deserialize(&mut de)
    .unwrap_or_else(|e| panic!("{kind:?}: {e}"));
    let used = de.bytes_consumed();
    assert_eq!(
        used,
        bytes.len(),
        "{kind:?}: CDR body length equals the block size"
    );
    (paths, values)
}

#[test]
fn every_field_of_every_block_decodes_from_its_schema() {
    for kind in BlockKind::ALL {
        let bytes = with_block!(kind, B => {
            let mut b = boxed_zeroed::<B>();
            let raw = unsafe {
                core::slice::from_raw_parts_mut(b.as_mut() as *mut B as *mut u8, size_of::<B>())
            };
            fill_pattern(kind, raw);
            assert_eq!(pattern_mismatch(kind, as_bytes(b.as_ref())), None);
            as_bytes(b.as_ref()).to_vec()
        });
        let (paths, values) = decode(kind, &bytes);
        let leaves = kind.info().leaves();
        assert_eq!(paths.len(), leaves.len(), "{kind:?}");
        for ((path, value), leaf) in paths.iter().zip(&values).zip(&leaves) {
            assert_eq!(
                path, &leaf.path,
                "{kind:?}: schema and layout list fields alike"
            );
            assert_eq!(
                value,
                &bytes[leaf.offset..leaf.offset + 8],
                "{kind:?} {path}"
            );
        }
    }
}

#[test]
fn named_fields_land_where_the_schema_says() {
    let mut s = boxed_zeroed::<RobotState>();
    s.header.seq = 42;
    s.header.inputs[1].recv_ns = 7;
    s.ee_position = [0.5, -0.25, 0.125];
    s.tau[6] = -3.5;
    s.error_flags = 1 << 63;
    let (paths, values) = decode(BlockKind::RobotState, as_bytes(s.as_ref()));
    let get = |p: &str| values[paths.iter().position(|x| x == p).unwrap()];
    assert_eq!(u64::from_le_bytes(get("header.seq")), 42);
    assert_eq!(u64::from_le_bytes(get("header.inputs[1].recv_ns")), 7);
    assert_eq!(f64::from_le_bytes(get("ee_position[1]")), -0.25);
    assert_eq!(f64::from_le_bytes(get("tau[6]")), -3.5);
    assert_eq!(u64::from_le_bytes(get("error_flags")), 1 << 63);
    assert_eq!(RobotState::info().size, 448);
}
