//! `coop_msgs` record messages: what a coop process writes about itself into its MCAP file.
//!
//! The wire messages (`NodeState`, `StartAnnouncement`) live in [`common::wire`]; the types
//! here never cross the network, they only describe a process's own steps, receptions, loop
//! timing and recorder health. Like the wire messages they are CDR little-endian with the
//! 4-byte encapsulation header and carry a `ros2msg` schema (ROS 2 conventions: own fields
//! first, then each nested type after a line of 80 `=` and `MSG: pkg/Name`), so Foxglove and
//! `mcap-ros2-support` decode them without coop code.
//!
//! Every message starts with `uint16 version` = [`RECORD_VERSION`]; decoders reject other
//! versions with a message saying what to do.

mod control_step;
mod histogram;
mod loop_input;
mod loop_stats;
mod recorder_stats;
mod refused_payload;
mod rx_event;

pub use control_step::ControlStep;
pub use histogram::HistogramSummary;
pub use loop_input::{InputKind, LoopInput};
pub use loop_stats::{EdgeRxStats, LoopStats, RxTotals, MAX_EDGES};
pub use recorder_stats::RecorderStats;
pub use refused_payload::RefusedPayload;
pub use rx_event::{Fate, RxEvent, RxReport};

/// Layout version of every message in this module (and of the file layout described in
/// [`crate::record`]). Bump it on any change of a schema or of the topic/metadata layout;
/// a new channel with a schema of its own is additive (files without it stay readable).
pub const RECORD_VERSION: u16 = 4;

/// The separator line between a `ros2msg` schema's own fields and each nested definition.
pub(crate) const SCHEMA_SEPARATOR: &str =
    "================================================================================";

/// Why a recorded payload could not be turned into a message.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DecodeError {
    /// The bytes are not CDR of the expected type (truncated, foreign, corrupted).
    #[error("malformed {what} payload ({len} bytes): {reason}")]
    Malformed {
        /// Message type name.
        what: &'static str,
        /// Payload length, bytes.
        len: usize,
        /// The CDR decoder's complaint.
        reason: String,
    },
    /// The file was written by an incompatible coop version.
    #[error("{what} has record version {got}, this build reads {RECORD_VERSION}: analyze it with the coop version that recorded it")]
    Version {
        /// Message type name.
        what: &'static str,
        /// Version found in the payload.
        got: u16,
    },
    /// The message decoded but its content is impossible.
    #[error("invalid {what}: {reason}")]
    Invalid {
        /// Message type name.
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// CDR-encodes `msg` (with encapsulation header) into `buf`, replacing its content; reusing
/// `buf` avoids an allocation per message on the writer thread.
pub(crate) fn encode_into<T: serde::Serialize>(
    msg: &T,
    buf: &mut Vec<u8>,
) -> Result<(), cdr::Error> {
    buf.clear();
    cdr::serialize_into::<_, _, _, cdr::CdrLe>(&mut *buf, msg, cdr::Infinite)
}

/// [`decode`] of a message whose `count` strings start at body offset `at`: their lengths
/// are checked against the payload first ([`common::wire::cdr_strings_fit`]), so that a
/// forged length is refused before the decoder allocates it.
pub(crate) fn decode_with_strings<T: serde::de::DeserializeOwned>(
    what: &'static str,
    bytes: &[u8],
    (at, count): (usize, usize),
    version: impl Fn(&T) -> u16,
) -> Result<T, DecodeError> {
    common::wire::cdr_strings_fit(bytes, at, count).map_err(|reason| DecodeError::Malformed {
        what,
        len: bytes.len(),
        reason,
    })?;
    decode(what, bytes, version)
}

/// Decodes a CDR payload and checks that its leading `version` is [`RECORD_VERSION`].
pub(crate) fn decode<T: serde::de::DeserializeOwned>(
    what: &'static str,
    bytes: &[u8],
    version: impl Fn(&T) -> u16,
) -> Result<T, DecodeError> {
    let m: T = cdr::deserialize(bytes).map_err(|e| DecodeError::Malformed {
        what,
        len: bytes.len(),
        reason: e.to_string(),
    })?;
    let got = version(&m);
    if got != RECORD_VERSION {
        return Err(DecodeError::Version { what, got });
    }
    Ok(m)
}

/// Test-only checks that a `ros2msg` schema describes exactly what serde writes.
#[cfg(test)]
pub(crate) mod schema_check {
    use serde::de::{self, Deserializer, Visitor};
    use std::collections::BTreeMap;

    /// Field names of a serde struct, in declaration (= CDR) order, taken from the list its
    /// derived `Deserialize` hands to `deserialize_struct`.
    pub fn struct_fields<T: de::DeserializeOwned>() -> &'static [&'static str] {
        struct Capture<'a>(&'a mut &'static [&'static str]);
        impl<'de> Deserializer<'de> for Capture<'_> {
            type Error = de::value::Error;
            fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
                Err(de::Error::custom("not a struct"))
            }
            fn deserialize_struct<V: Visitor<'de>>(
                self,
                _name: &'static str,
                fields: &'static [&'static str],
                _visitor: V,
            ) -> Result<V::Value, Self::Error> {
                *self.0 = fields;
                Err(de::Error::custom("fields captured"))
            }
            serde::forward_to_deserialize_any! {
                bool i8 i16 i32 i64 u8 u16 u32 u64 f32 f64 char str string bytes byte_buf
                option unit unit_struct newtype_struct seq tuple tuple_struct map enum
                identifier ignored_any
            }
        }
        let mut fields: &'static [&'static str] = &[];
        let _ = T::deserialize(Capture(&mut fields));
        fields
    }

    /// A parsed schema: for each type name, its `(type, field)` pairs (constants skipped).
    pub struct Schema {
        pub top: String,
        pub types: BTreeMap<String, Vec<(String, String)>>,
    }

    /// Parses `ros2msg` text with dependencies; panics (test-only) on malformed text.
    pub fn parse(top: &str, text: &str) -> Schema {
        let mut types = BTreeMap::new();
        let mut name = top.to_owned();
        let mut fields = Vec::new();
        for line in text.lines() {
            let line = line.split('#').next().unwrap().trim();
            if line.is_empty() {
                continue;
            }
            if line == super::SCHEMA_SEPARATOR {
                types.insert(std::mem::take(&mut name), std::mem::take(&mut fields));
                continue;
            }
            if let Some(dep) = line.strip_prefix("MSG: ") {
                name = dep.trim().to_owned();
                continue;
            }
            let mut parts = line.split_whitespace();
            let ty = parts.next().unwrap().to_owned();
            let field = parts
                .next()
                .unwrap_or_else(|| panic!("no field name in {line:?}"));
            if field.contains('=') || line.contains('=') {
                continue; // a constant
            }
            fields.push((ty, field.to_owned()));
        }
        types.insert(name, fields);
        Schema {
            top: top.to_owned(),
            types,
        }
    }

    /// Walks CDR `bytes` (after the 4-byte header) as `schema` says, with CDR alignment, and
    /// returns how many bytes the schema consumed: equal to the payload length when the
    /// schema's types and order match what serde wrote.
    pub fn walk(schema: &Schema, bytes: &[u8]) -> usize {
        assert_eq!(&bytes[..4], &[0, 1, 0, 0], "CDR_LE encapsulation header");
        let body = &bytes[4..];
        let mut pos = 0;
        walk_type(schema, &schema.top, body, &mut pos);
        pos + 4
    }

    fn primitive_size(ty: &str) -> Option<usize> {
        Some(match ty {
            "bool" | "byte" | "char" | "uint8" | "int8" => 1,
            "uint16" | "int16" => 2,
            "uint32" | "int32" | "float32" => 4,
            "uint64" | "int64" | "float64" => 8,
            _ => return None,
        })
    }

    fn read_u32(body: &[u8], pos: &mut usize) -> usize {
        *pos = pos.next_multiple_of(4);
        let v = u32::from_le_bytes(body[*pos..*pos + 4].try_into().unwrap());
        *pos += 4;
        v as usize
    }

    fn walk_one(schema: &Schema, ty: &str, body: &[u8], pos: &mut usize) {
        if let Some(size) = primitive_size(ty) {
            *pos = pos.next_multiple_of(size) + size;
            assert!(*pos <= body.len(), "{ty} runs past the payload");
        } else if ty == "string" {
            let len = read_u32(body, pos);
            assert!(
                len >= 1 && body[*pos + len - 1] == 0,
                "string not NUL-terminated"
            );
            *pos += len;
        } else {
            walk_type(schema, ty, body, pos);
        }
    }

    fn walk_type(schema: &Schema, name: &str, body: &[u8], pos: &mut usize) {
        let fields = schema
            .types
            .get(name)
            .unwrap_or_else(|| panic!("type {name} not defined in the schema"));
        for (ty, _) in fields {
            if let Some((elem, count)) = ty.split_once('[') {
                let count = count.trim_end_matches(']');
                let n = if count.is_empty() {
                    read_u32(body, pos)
                } else {
                    count.parse().unwrap()
                };
                for _ in 0..n {
                    walk_one(schema, elem, body, pos);
                }
            } else {
                walk_one(schema, ty, body, pos);
            }
        }
    }

    /// Asserts that the schema's fields of `type_name` are the struct's fields, in order.
    pub fn assert_fields<T: de::DeserializeOwned>(schema: &Schema, type_name: &str) {
        let names: Vec<&str> = schema.types[type_name]
            .iter()
            .map(|(_, f)| f.as_str())
            .collect();
        assert_eq!(names, struct_fields::<T>(), "field order of {type_name}");
    }
}
