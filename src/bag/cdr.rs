//! The few rules of CDR (OMG Common Data Representation, XCDR1 as ROS 2 serialises messages):
//! a 4-byte encapsulation header (`00 01` little endian, `00 00` big endian, two option bytes),
//! then each primitive aligned to its own size counted from the end of the header, strings as a
//! u32 length that counts their terminating NUL, sequences as a u32 count then the elements,
//! fixed arrays with no count. No crate on crates.io reads ROS 2 CDR without pulling in a whole
//! ROS client or a serde data model bigger than these rules, so this is the project's own.

/// Reading past the end, a bad header, a string that is not UTF-8.
pub type CdrResult<T> = std::result::Result<T, String>;

/// A CDR message being read.
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
}

macro_rules! read_num {
    ($name:ident, $t:ty) => {
        /// The next number of this method's type, aligned to its own size, in the message's byte
        /// order.
        pub fn $name(&mut self) -> CdrResult<$t> {
            const N: usize = size_of::<$t>();
            let b: [u8; N] = self.take_aligned(N)?.try_into().expect("N bytes");
            Ok(if self.little { <$t>::from_le_bytes(b) } else { <$t>::from_be_bytes(b) })
        }
    };
}

impl<'a> CdrReader<'a> {
    /// A reader of `data`, a whole message with its encapsulation header.
    pub fn new(data: &'a [u8]) -> CdrResult<Self> {
        let little = match data.get(..4) {
            Some([0, 1, _, _]) => true,
            Some([0, 0, _, _]) => false,
            Some(h) => return Err(format!("encapsulation {:02x}{:02x} is not plain CDR (0000 or 0001)", h[0], h[1])),
            None => return Err(format!("{} bytes is shorter than the CDR header", data.len())),
        };
        Ok(CdrReader { data: &data[4..], pos: 0, little })
    }

    fn take_aligned(&mut self, n: usize) -> CdrResult<&'a [u8]> {
        let start = self.pos.next_multiple_of(n.max(1));
        self.take_at(start, n)
    }

    fn take_at(&mut self, start: usize, n: usize) -> CdrResult<&'a [u8]> {
        let end = start.checked_add(n).filter(|e| *e <= self.data.len());
        let end = end.ok_or_else(|| format!("truncated: {n} bytes wanted at offset {start} of {}", self.data.len()))?;
        self.pos = end;
        Ok(&self.data[start..end])
    }

    read_num!(u16, u16);
    read_num!(u32, u32);
    read_num!(i32, i32);
    read_num!(f32, f32);
    read_num!(f64, f64);

    /// The next byte (bytes need no alignment).
    pub fn u8(&mut self) -> CdrResult<u8> {
        Ok(self.take_at(self.pos, 1)?[0])
    }

    /// The next byte as a `bool` (any non-zero value is true).
    pub fn bool(&mut self) -> CdrResult<bool> {
        Ok(self.u8()? != 0)
    }

    /// A sequence's or string's count, refused when more elements of `min_size` bytes than the
    /// message has left (a damaged count must not allocate gigabytes).
    pub fn count(&mut self, min_size: usize) -> CdrResult<usize> {
        let n = self.u32()? as usize;
        let left = self.data.len() - self.pos;
        if n.saturating_mul(min_size.max(1)) > left {
            return Err(format!("a count of {n} is more than the {left} bytes left"));
        }
        Ok(n)
    }

    /// A string: its u32 length (counting the terminating NUL), then its bytes, the NUL dropped;
    /// refused when not UTF-8.
    pub fn string(&mut self) -> CdrResult<String> {
        let n = self.count(1)?;
        let bytes = self.take_at(self.pos, n)?;
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(text.to_vec()).map_err(|_| "a string is not UTF-8".to_string())
    }

    /// A `uint8[]` sequence.
    pub fn bytes(&mut self) -> CdrResult<&'a [u8]> {
        let n = self.count(1)?;
        self.take_at(self.pos, n)
    }

    /// A sequence of elements read by `each`, each at least `min_size` bytes.
    pub fn seq<T>(&mut self, min_size: usize, mut each: impl FnMut(&mut Self) -> CdrResult<T>) -> CdrResult<Vec<T>> {
        let n = self.count(min_size)?;
        (0..n).map(|_| each(self)).collect()
    }

    /// A fixed array of `N` f64.
    pub fn f64s<const N: usize>(&mut self) -> CdrResult<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }
}

macro_rules! write_num {
    ($name:ident, $t:ty) => {
        /// Append a number of this method's type, little endian, aligned to its own size.
        pub fn $name(&mut self, v: $t) {
            self.align(size_of::<$t>());
            self.buf.extend(v.to_le_bytes());
        }
    };
}

/// A CDR message being written, little endian.
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        CdrWriter { buf: vec![0, 1, 0, 0] }
    }
}

impl CdrWriter {
    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        self.buf.resize(4 + pos.next_multiple_of(n), 0);
    }

    /// Append a byte (bytes need no alignment).
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// Append a `bool` as one byte (1 true, 0 false).
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }
    write_num!(u16, u16);
    write_num!(u32, u32);
    write_num!(i32, i32);
    write_num!(f32, f32);
    write_num!(f64, f64);
    /// Append a string: its u32 length (counting the terminating NUL), its bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend(s.as_bytes());
        self.buf.push(0);
    }
    /// Append a `uint8[]` sequence: its u32 count, then the bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend(b);
    }
    /// A sequence's count (its elements follow).
    pub fn count(&mut self, n: usize) {
        self.u32(n as u32);
    }
    /// Append a fixed array of f64 (no count), each aligned to 8.
    pub fn f64s(&mut self, vs: &[f64]) {
        for v in vs {
            self.f64(*v);
        }
    }

    /// The message, header included.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_values_read_back_with_alignment() {
        let mut w = CdrWriter::default();
        w.u8(7);
        w.f64(1.5);
        w.string("map");
        w.u16(3);
        w.bytes(&[1, 2, 3]);
        w.count(2);
        w.f32(-2.0);
        w.f32(4.0);
        w.bool(true);
        let bytes = w.finish();
        // u8 at 0, f64 aligned to 8, "map\0" with its u32 length at 16.
        assert_eq!(&bytes[..5], &[0, 1, 0, 0, 7]);
        assert_eq!(bytes[4 + 16..4 + 20], 4u32.to_le_bytes());
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.string().unwrap(), "map");
        assert_eq!(r.u16().unwrap(), 3);
        assert_eq!(r.bytes().unwrap(), &[1, 2, 3]);
        assert_eq!(r.seq(4, |r| r.f32()).unwrap(), vec![-2.0, 4.0]);
        assert!(r.bool().unwrap());
        assert!(r.u8().unwrap_err().contains("truncated"));
    }

    #[test]
    fn big_endian_and_damage_are_read_or_refused() {
        let be = [0u8, 0, 0, 0, 0, 0, 0, 5];
        assert_eq!(CdrReader::new(&be).unwrap().u32().unwrap(), 5);
        assert!(CdrReader::new(&[0, 7, 0, 0]).err().unwrap().contains("not plain CDR"));
        assert!(CdrReader::new(&[0, 1]).is_err());
        // A count far beyond the message is refused before anything is allocated.
        let huge = [0u8, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f];
        assert!(CdrReader::new(&huge).unwrap().bytes().unwrap_err().contains("count"));
        assert!(CdrReader::new(&huge).unwrap().seq(8, |r| r.f64()).is_err());
    }
}
