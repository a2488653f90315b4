//! The protobuf wire format, as far as ONNX needs it: varints (wire type 0), 32-bit fixed values (wire type 5)
//! and length-delimited fields (wire type 2: strings, bytes, embedded messages).
//!
//! Fields are written in the order the caller writes them; [`crate::proto`] writes them in field-number order,
//! as protobuf's own serializers do, so the bytes equal those of `onnx`'s `SerializeToString` for the same
//! message. Repeated scalars are written unpacked (one key per value), as proto2 (`onnx.proto`) does; every
//! protobuf parser reads both forms.

/// Wire type of varint fields (`int32`, `int64`, `enum`).
pub const VARINT: u8 = 0;
/// Wire type of length-delimited fields (`string`, `bytes`, messages, packed repeated scalars).
pub const LEN: u8 = 2;
/// Wire type of 32-bit fields (`float`, `fixed32`).
pub const FIXED32: u8 = 5;

/// An encoder: appends fields to a byte buffer.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Writer {
    buf: Vec<u8>,
}

/// Appends `v` as a base-128 varint (7 bits a byte, least significant group first, high bit = more follows).
pub fn put_varint(buf: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        buf.push((v as u8 & 0x7f) | 0x80);
        v >>= 7;
    }
    buf.push(v as u8);
}

impl Writer {
    /// An empty encoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// The bytes written so far.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// The bytes written so far.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf
    }

    fn key(&mut self, field: u32, wire_type: u8) {
        put_varint(
            &mut self.buf,
            (u64::from(field) << 3) | u64::from(wire_type),
        );
    }

    /// An `int64` (or `int32`, `enum`) field: negative values take ten bytes, two's complement, as protobuf
    /// requires (no zig-zag: that is `sint64`).
    pub fn int64(&mut self, field: u32, v: i64) {
        self.key(field, VARINT);
        put_varint(&mut self.buf, v as u64);
    }

    /// A `float` field: four bytes, little-endian.
    pub fn float(&mut self, field: u32, v: f32) {
        self.key(field, FIXED32);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `bytes` field.
    pub fn bytes(&mut self, field: u32, v: &[u8]) {
        self.key(field, LEN);
        put_varint(&mut self.buf, v.len() as u64);
        self.buf.extend_from_slice(v);
    }

    /// A `string` field.
    pub fn string(&mut self, field: u32, v: &str) {
        self.bytes(field, v.as_bytes());
    }

    /// An embedded message: `body` writes its fields into a fresh encoder, whose bytes become the field.
    pub fn message(&mut self, field: u32, body: impl FnOnce(&mut Writer)) {
        let mut inner = Writer::new();
        body(&mut inner);
        self.bytes(field, &inner.buf);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn varint(v: u64) -> Vec<u8> {
        let mut b = Vec::new();
        put_varint(&mut b, v);
        b
    }

    #[test]
    fn varints_match_the_protobuf_documentation() {
        assert_eq!(varint(0), [0x00]);
        assert_eq!(varint(1), [0x01]);
        assert_eq!(varint(127), [0x7f]);
        assert_eq!(varint(128), [0x80, 0x01]);
        // The encoding guide's example: 150 is 96 01, 300 is ac 02.
        assert_eq!(varint(150), [0x96, 0x01]);
        assert_eq!(varint(300), [0xac, 0x02]);
        assert_eq!(varint(16384), [0x80, 0x80, 0x01]);
        assert_eq!(
            varint(u64::MAX),
            [0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01]
        );
    }

    #[test]
    fn fields_match_the_protobuf_documentation() {
        // `message Test1 { int32 a = 1; }` with a = 150: 08 96 01.
        let mut w = Writer::new();
        w.int64(1, 150);
        assert_eq!(w.as_bytes(), [0x08, 0x96, 0x01]);
        // `message Test2 { string b = 2; }` with b = "testing": 12 07 74 65 73 74 69 6e 67.
        let mut w = Writer::new();
        w.string(2, "testing");
        assert_eq!(
            w.as_bytes(),
            [0x12, 0x07, 0x74, 0x65, 0x73, 0x74, 0x69, 0x6e, 0x67]
        );
        // `message Test3 { Test1 c = 3; }` with c.a = 150: 1a 03 08 96 01.
        let mut w = Writer::new();
        w.message(3, |m| m.int64(1, 150));
        assert_eq!(w.as_bytes(), [0x1a, 0x03, 0x08, 0x96, 0x01]);
        // int64 -1: ten bytes of two's complement.
        let mut w = Writer::new();
        w.int64(1, -1);
        assert_eq!(w.as_bytes().len(), 11);
        assert_eq!(w.as_bytes()[10], 0x01);
        // float 1.0 in field 2: key 15, then 00 00 80 3f.
        let mut w = Writer::new();
        w.float(2, 1.0);
        assert_eq!(w.as_bytes(), [0x15, 0x00, 0x00, 0x80, 0x3f]);
        // A field number above 15 takes a two-byte key: field 20, varint -> a0 01.
        let mut w = Writer::new();
        w.int64(20, 7);
        assert_eq!(w.as_bytes(), [0xa0, 0x01, 0x07]);
        // A 200-byte payload has a two-byte length.
        let mut w = Writer::new();
        w.bytes(9, &[0u8; 200]);
        assert_eq!(&w.as_bytes()[..3], [0x4a, 0xc8, 0x01]);
        assert_eq!(w.into_bytes().len(), 203);
    }
}
