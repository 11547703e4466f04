//! Small helpers: little-endian byte readers, a streaming content hash, a CRC-computing writer.

use std::io::{self, Write};

use topomap_traits::{Error, ErrorKind};

/// A `CorruptData` error.
pub(crate) fn corrupt(msg: impl Into<String>) -> Error {
    Error::new(ErrorKind::CorruptData, msg)
}

/// Reads a little-endian `u32` at byte offset `off`.
#[inline]
pub(crate) fn rd_u32(b: &[u8], off: usize) -> Option<u32> {
    let s = b.get(off..off.checked_add(4)?)?;
    Some(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

/// Reads a little-endian `u64` at byte offset `off`.
#[inline]
pub(crate) fn rd_u64(b: &[u8], off: usize) -> Option<u64> {
    let s = b.get(off..off.checked_add(8)?)?;
    let mut a = [0u8; 8];
    a.copy_from_slice(s);
    Some(u64::from_le_bytes(a))
}

/// Reads a little-endian `f32` at byte offset `off`.
#[inline]
pub(crate) fn rd_f32(b: &[u8], off: usize) -> Option<f32> {
    rd_u32(b, off).map(f32::from_bits)
}

/// SplitMix64 finalizer (a bijective 64-bit mixer).
#[inline]
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A stable, non-cryptographic 64-bit content hash, fed as a byte stream (`Write`).
///
/// Two independent multiply–rotate lanes over little-endian 8-byte words, finished with the length
/// and a SplitMix64 mix. The value depends only on the byte sequence, not on how it is chunked.
pub(crate) struct Hash64 {
    a: u64,
    b: u64,
    buf: [u8; 8],
    nbuf: usize,
    len: u64,
}

impl Hash64 {
    pub(crate) fn new() -> Self {
        Hash64 {
            a: 0x243F_6A88_85A3_08D3,
            b: 0x1319_8A2E_0370_7344,
            buf: [0; 8],
            nbuf: 0,
            len: 0,
        }
    }

    #[inline]
    fn word(&mut self, w: u64) {
        self.a = (self.a ^ w)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .rotate_left(29);
        self.b = (self.b.rotate_left(17) ^ w).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    }

    pub(crate) fn finish(mut self) -> u64 {
        let n = self.nbuf;
        if n > 0 {
            let mut a = [0u8; 8];
            a[..n].copy_from_slice(&self.buf[..n]);
            self.word(u64::from_le_bytes(a));
        }
        mix64(self.a ^ mix64(self.b ^ self.len))
    }
}

impl Write for Hash64 {
    fn write(&mut self, mut data: &[u8]) -> io::Result<usize> {
        let total = data.len();
        self.len = self.len.wrapping_add(total as u64);
        if self.nbuf > 0 {
            let take = (8 - self.nbuf).min(data.len());
            self.buf[self.nbuf..self.nbuf + take].copy_from_slice(&data[..take]);
            self.nbuf += take;
            data = &data[take..];
            if self.nbuf == 8 {
                let w = u64::from_le_bytes(self.buf);
                self.word(w);
                self.nbuf = 0;
            }
        }
        let mut chunks = data.chunks_exact(8);
        for c in &mut chunks {
            let mut a = [0u8; 8];
            a.copy_from_slice(c);
            self.word(u64::from_le_bytes(a));
        }
        let rest = chunks.remainder();
        self.buf[..rest.len()].copy_from_slice(rest);
        self.nbuf = rest.len();
        Ok(total)
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// A writer that forwards bytes and keeps their CRC-32 and count.
pub(crate) struct CrcWriter<'a, W: Write> {
    pub(crate) inner: &'a mut W,
    pub(crate) crc: crc32fast::Hasher,
    pub(crate) written: u64,
}

impl<'a, W: Write> CrcWriter<'a, W> {
    pub(crate) fn new(inner: &'a mut W) -> Self {
        CrcWriter {
            inner,
            crc: crc32fast::Hasher::new(),
            written: 0,
        }
    }
}

impl<W: Write> Write for CrcWriter<'_, W> {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(data)?;
        self.crc.update(&data[..n]);
        self.written += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Rounds `x` up to a multiple of `a` (a power of two).
#[inline]
pub(crate) fn align_up(x: u64, a: u64) -> u64 {
    (x + a - 1) & !(a - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_does_not_depend_on_chunking() {
        let data: Vec<u8> = (0..1000u32).map(|i| (i * 7 + 3) as u8).collect();
        let mut h1 = Hash64::new();
        h1.write_all(&data).unwrap();
        let mut h2 = Hash64::new();
        for c in data.chunks(13) {
            h2.write_all(c).unwrap();
        }
        assert_eq!(h1.finish(), h2.finish());
        let mut h3 = Hash64::new();
        h3.write_all(&data[..999]).unwrap();
        assert_ne!(h3.finish(), {
            let mut h = Hash64::new();
            h.write_all(&data).unwrap();
            h.finish()
        });
    }
}
