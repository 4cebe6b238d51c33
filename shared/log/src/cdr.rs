//! A minimal little-endian ROS 2 CDR (XCDR1) writer for the few variable-size messages knead
//! writes itself (the `/scene` channel). Alignment is relative to the byte after the 4-byte
//! encapsulation header, as ROS 2 readers expect.

/// Appends CDR-encoded values to a caller-owned buffer.
pub struct CdrWriter<'a> {
    buf: &'a mut Vec<u8>,
    origin: usize,
}

impl<'a> CdrWriter<'a> {
    /// Clears `buf` and writes the encapsulation header `00 01 00 00` (CDR, little endian).
    pub fn new(buf: &'a mut Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&[0, 1, 0, 0]);
        CdrWriter { buf, origin: 4 }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - self.origin;
        let pad = (n - pos % n) % n;
        self.buf.extend(std::iter::repeat_n(0u8, pad));
    }

    /// `uint8` / `bool`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `string`: length including the terminating NUL, bytes, NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// Raw bytes, e.g. a `uint8[]`'s elements after its length.
    pub fn bytes(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }

    /// Length prefix of an unbounded sequence.
    pub fn sequence(&mut self, len: usize) {
        self.u32(len as u32);
    }

    /// `builtin_interfaces/Time` from ns since the UNIX epoch.
    pub fn time(&mut self, unix_ns: u64) {
        self.i32((unix_ns / 1_000_000_000) as i32);
        self.u32((unix_ns % 1_000_000_000) as u32);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aligns_relative_to_the_body() {
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.u8(1);
        w.f64(2.0);
        w.string("ab");
        // header(4) + u8(1) + pad(7) + f64(8) + len(4) + "ab\0"(3)
        assert_eq!(buf.len(), 4 + 1 + 7 + 8 + 4 + 3);
        assert_eq!(&buf[12..20], &2.0f64.to_le_bytes());
        assert_eq!(&buf[20..24], &3u32.to_le_bytes());
    }
}
