//! A versioned, checksummed binary layout for [`FeatureSet<Sift>`] (used by the map store).
//!
//! # Layout (version 1)
//!
//! All integers and floats are little-endian; `n` is the feature count.
//!
//! | offset            | size       | field                                                          |
//! |-------------------|------------|----------------------------------------------------------------|
//! | 0                 | 4          | magic `b"TMFS"`                                                |
//! | 4                 | 4          | format version, `u32` ([`FORMAT_VERSION`])                     |
//! | 8                 | 4          | descriptor dimension, `u32` (128 = byte-quantized SIFT)        |
//! | 12                | 4          | flags, `u32` (reserved, must be 0)                             |
//! | 16                | 8          | feature count `n`, `u64`                                       |
//! | 24                | 24·n       | keypoints: `x f32, y f32, scale f32, orientation f32, response f32, octave i32` |
//! | 24 + 24·n         | 128·n      | descriptors, 128 bytes each, in keypoint order                 |
//! | 24 + 152·n        | 4          | CRC-32 (IEEE, as `crc32fast`) of bytes `0 .. 24 + 152·n`       |
//!
//! The total length is exactly `28 + 152·n` bytes ([`encoded_len`]).
//!
//! # Decoding checks, in order
//!
//! 1. at least the 24-byte header and the 4-byte checksum are present (else `CorruptData`);
//! 2. magic (else `CorruptData`, "not a topomap feature set");
//! 3. version: 0 is `CorruptData`, newer than [`FORMAT_VERSION`] is `Unsupported` (naming both);
//! 4. descriptor dimension 128 (else `Unsupported`), flags 0 (else `Unsupported`);
//! 5. the length equals `28 + 152·n` exactly — checked with overflow-safe arithmetic *before*
//!    anything is allocated, so a corrupted count cannot cause a huge allocation (`CorruptData`);
//! 6. the CRC-32 (`CorruptData`);
//! 7. every keypoint float is finite (`CorruptData`).
//!
//! Decoding never panics, whatever the bytes; every single-byte change and every truncation of a
//! valid encoding is reported as an error.

use std::io::Write;

use topomap_traits::{Error, ErrorKind, FeatureSet, Keypoint, Result, Sift};

/// The layout version written by [`encode`]; [`decode`] reads versions `1 ..= FORMAT_VERSION`.
pub const FORMAT_VERSION: u32 = 1;

/// The magic bytes that open every encoded feature set.
pub const MAGIC: [u8; 4] = *b"TMFS";

/// Descriptor dimension of byte-quantized SIFT, as stored in the header.
const SIFT_DIM: u32 = 128;
/// Header bytes before the keypoint records.
const HEADER_LEN: usize = 24;
/// Bytes of one keypoint record.
const KEYPOINT_LEN: usize = 24;
/// Bytes of one descriptor.
const DESCRIPTOR_LEN: usize = 128;
/// Bytes of the trailing checksum.
const CRC_LEN: usize = 4;

/// The exact encoded length of a set of `count` features, `28 + 152·count` bytes, or `None` if it
/// does not fit in `usize`.
pub fn encoded_len(count: u64) -> Option<usize> {
    let per = (KEYPOINT_LEN + DESCRIPTOR_LEN) as u64;
    let total = count
        .checked_mul(per)?
        .checked_add((HEADER_LEN + CRC_LEN) as u64)?;
    usize::try_from(total).ok()
}

fn corrupt(msg: impl Into<String>) -> Error {
    Error::new(ErrorKind::CorruptData, msg)
}

/// Encodes `set` in the [layout of this module](self).
///
/// Keypoint fields are written bit for bit; a set with non-finite keypoint fields encodes, but
/// [`decode`] rejects it. Complexity O(n), one allocation of exactly [`encoded_len`] bytes.
///
/// ```
/// use topomap_features::serialize::{decode, encode};
/// use topomap_traits::{FeatureSet, Keypoint, Sift};
/// let kp = Keypoint { x: 1.5, y: 2.0, scale: 1.6, orientation: 0.3, response: 0.02, octave: 0 };
/// let set = FeatureSet::new(vec![kp], vec![Sift([7; 128])]).unwrap();
/// let bytes = encode(&set);
/// assert_eq!(bytes.len(), 28 + 152);
/// assert_eq!(decode(&bytes).unwrap(), set);
/// ```
pub fn encode(set: &FeatureSet<Sift>) -> Vec<u8> {
    let n = set.len();
    let mut out = Vec::with_capacity(encoded_len(n as u64).unwrap_or(0));
    write_body(set, &mut out);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Appends header, keypoints and descriptors (everything but the checksum) to `out`.
fn write_body(set: &FeatureSet<Sift>, out: &mut Vec<u8>) {
    push_header(set.len(), out);
    for kp in set.keypoints() {
        push_keypoint(kp, out);
    }
    for d in set.descriptors() {
        out.extend_from_slice(&d.0);
    }
}

fn push_header(count: usize, out: &mut Vec<u8>) {
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&SIFT_DIM.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&(count as u64).to_le_bytes());
}

fn push_keypoint(kp: &Keypoint, out: &mut Vec<u8>) {
    out.extend_from_slice(&kp.x.to_le_bytes());
    out.extend_from_slice(&kp.y.to_le_bytes());
    out.extend_from_slice(&kp.scale.to_le_bytes());
    out.extend_from_slice(&kp.orientation.to_le_bytes());
    out.extend_from_slice(&kp.response.to_le_bytes());
    out.extend_from_slice(&kp.octave.to_le_bytes());
}

/// Encodes `set` into `writer`, in chunks of at most 64 KiB (no full copy of the set is made).
///
/// Writes the same bytes as [`encode`]. Errors: [`ErrorKind::Io`] when the writer fails (the bytes
/// already written are then an incomplete encoding, which [`decode`] rejects).
pub fn encode_into<W: Write + ?Sized>(set: &FeatureSet<Sift>, writer: &mut W) -> Result<()> {
    const CHUNK: usize = 64 * 1024;
    let mut hasher = crc32fast::Hasher::new();
    let mut buf: Vec<u8> = Vec::with_capacity(CHUNK + DESCRIPTOR_LEN);
    fn flush<W: Write + ?Sized>(
        buf: &mut Vec<u8>,
        hasher: &mut crc32fast::Hasher,
        writer: &mut W,
    ) -> Result<()> {
        hasher.update(buf);
        writer.write_all(buf)?;
        buf.clear();
        Ok(())
    }
    push_header(set.len(), &mut buf);
    for kp in set.keypoints() {
        push_keypoint(kp, &mut buf);
        if buf.len() >= CHUNK {
            flush(&mut buf, &mut hasher, writer)?;
        }
    }
    for d in set.descriptors() {
        buf.extend_from_slice(&d.0);
        if buf.len() >= CHUNK {
            flush(&mut buf, &mut hasher, writer)?;
        }
    }
    flush(&mut buf, &mut hasher, writer)?;
    let crc = hasher.finalize();
    writer.write_all(&crc.to_le_bytes())?;
    Ok(())
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    let b: [u8; 4] = bytes.get(at..at.checked_add(4)?)?.try_into().ok()?;
    Some(u32::from_le_bytes(b))
}

fn u64_at(bytes: &[u8], at: usize) -> Option<u64> {
    let b: [u8; 8] = bytes.get(at..at.checked_add(8)?)?.try_into().ok()?;
    Some(u64::from_le_bytes(b))
}

/// Decodes a feature set written by [`encode`] or [`encode_into`].
///
/// Errors (see the [module docs](self) for the order of the checks): [`ErrorKind::CorruptData`]
/// for a wrong magic ("not a topomap feature set"), a truncated or over-long buffer, a count that
/// does not match the length, a checksum mismatch or a non-finite keypoint field;
/// [`ErrorKind::Unsupported`] for a newer version, another descriptor dimension or unknown flags.
/// Never panics and never allocates more than the input's size. Complexity O(len).
pub fn decode(bytes: &[u8]) -> Result<FeatureSet<Sift>> {
    if bytes.len() < HEADER_LEN + CRC_LEN {
        return Err(corrupt(format!(
            "feature set truncated: {} bytes, the header and checksum alone take {}",
            bytes.len(),
            HEADER_LEN + CRC_LEN
        )));
    }
    if bytes.get(0..4) != Some(&MAGIC[..]) {
        return Err(corrupt("not a topomap feature set (bad magic)"));
    }
    let field = |at| u32_at(bytes, at).ok_or_else(|| corrupt("feature set header truncated"));
    let version = field(4)?;
    if version == 0 {
        return Err(corrupt("feature set has invalid format version 0"));
    }
    if version > FORMAT_VERSION {
        return Err(Error::new(
            ErrorKind::Unsupported,
            format!(
                "feature set format version {version} is newer than the supported version {FORMAT_VERSION}"
            ),
        ));
    }
    let dim = field(8)?;
    if dim != SIFT_DIM {
        return Err(Error::new(
            ErrorKind::Unsupported,
            format!(
                "feature set has descriptor dimension {dim}; only {SIFT_DIM} (SIFT) is supported"
            ),
        ));
    }
    let flags = field(12)?;
    if flags != 0 {
        return Err(Error::new(
            ErrorKind::Unsupported,
            format!("feature set has unknown flags {flags:#010x}"),
        ));
    }
    let count = u64_at(bytes, 16).ok_or_else(|| corrupt("feature set header truncated"))?;
    match encoded_len(count) {
        Some(expected) if expected == bytes.len() => {}
        Some(expected) => {
            return Err(corrupt(format!(
                "feature set of {count} features needs {expected} bytes, got {}",
                bytes.len()
            )));
        }
        None => {
            return Err(corrupt(format!(
                "feature set claims {count} features, more than can be addressed (got {} bytes)",
                bytes.len()
            )));
        }
    }
    // `count` now matches the buffer length, so the allocations below are bounded by it.
    let n = usize::try_from(count).map_err(|_| corrupt("feature count overflows"))?;
    let body_len = bytes.len() - CRC_LEN;
    let (body, crc_bytes) = bytes.split_at(body_len);
    let stored = u32_at(crc_bytes, 0).ok_or_else(|| corrupt("feature set checksum truncated"))?;
    let actual = crc32fast::hash(body);
    if stored != actual {
        return Err(corrupt(format!(
            "feature set checksum mismatch: stored {stored:#010x}, computed {actual:#010x}"
        )));
    }
    let kp_end = HEADER_LEN + KEYPOINT_LEN * n;
    let kp_bytes = body
        .get(HEADER_LEN..kp_end)
        .ok_or_else(|| corrupt("feature set keypoints truncated"))?;
    let desc_bytes = body
        .get(kp_end..)
        .ok_or_else(|| corrupt("feature set descriptors truncated"))?;
    let mut keypoints = Vec::with_capacity(n);
    for (i, rec) in kp_bytes.chunks_exact(KEYPOINT_LEN).enumerate() {
        let f = |k: usize| {
            u32_at(rec, 4 * k)
                .map(f32::from_bits)
                .ok_or_else(|| corrupt("keypoint record truncated"))
        };
        let kp = Keypoint {
            x: f(0)?,
            y: f(1)?,
            scale: f(2)?,
            orientation: f(3)?,
            response: f(4)?,
            octave: u32_at(rec, 20)
                .map(|v| v as i32)
                .ok_or_else(|| corrupt("keypoint record truncated"))?,
        };
        if ![kp.x, kp.y, kp.scale, kp.orientation, kp.response]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(corrupt(format!("keypoint {i} has a non-finite field")));
        }
        keypoints.push(kp);
    }
    let mut descriptors = Vec::with_capacity(n);
    for chunk in desc_bytes.chunks_exact(DESCRIPTOR_LEN) {
        let d: [u8; DESCRIPTOR_LEN] = chunk
            .try_into()
            .map_err(|_| corrupt("descriptor truncated"))?;
        descriptors.push(Sift(d));
    }
    if keypoints.len() != n || descriptors.len() != n {
        return Err(corrupt("feature set records do not match the count"));
    }
    FeatureSet::new(keypoints, descriptors)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use topomap_traits::HasErrorKind;

    fn kp(x: f32, y: f32, scale: f32, orientation: f32, response: f32, octave: i32) -> Keypoint {
        Keypoint {
            x,
            y,
            scale,
            orientation,
            response,
            octave,
        }
    }

    fn random_set(n: usize, seed: u64) -> FeatureSet<Sift> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut kps = Vec::new();
        let mut ds = Vec::new();
        for _ in 0..n {
            kps.push(kp(
                rng.random_range(0.0..640.0),
                rng.random_range(0.0..480.0),
                rng.random_range(0.5..40.0),
                rng.random_range(-3.2..3.2),
                rng.random_range(0.0..0.1),
                rng.random_range(-1..8),
            ));
            let mut d = [0u8; 128];
            rng.fill(&mut d[..]);
            ds.push(Sift(d));
        }
        FeatureSet::new(kps, ds).unwrap()
    }

    fn bits(set: &FeatureSet<Sift>) -> Vec<[u32; 6]> {
        set.keypoints()
            .iter()
            .map(|k| {
                [
                    k.x.to_bits(),
                    k.y.to_bits(),
                    k.scale.to_bits(),
                    k.orientation.to_bits(),
                    k.response.to_bits(),
                    k.octave as u32,
                ]
            })
            .collect()
    }

    #[test]
    fn round_trip_is_bit_identical_with_edge_values() {
        let kps = vec![
            kp(-0.0, 0.0, f32::MIN_POSITIVE, f32::MAX, f32::MIN, i32::MIN),
            kp(1e-45, -1e-45, f32::EPSILON, -f32::MAX, 0.0, i32::MAX),
            kp(3.0, 4.0, 1.6, std::f32::consts::PI, 0.03, -1),
        ];
        let ds = vec![
            Sift([0; 128]),
            Sift([255; 128]),
            Sift(std::array::from_fn(|i| i as u8)),
        ];
        let set = FeatureSet::new(kps, ds).unwrap();
        let bytes = encode(&set);
        assert_eq!(bytes.len(), encoded_len(3).unwrap());
        let back = decode(&bytes).unwrap();
        assert_eq!(bits(&back), bits(&set));
        assert_eq!(back.descriptors(), set.descriptors());
        assert_eq!(encode(&back), bytes);
    }

    #[test]
    fn empty_set_round_trips() {
        let set = FeatureSet::<Sift>::new(vec![], vec![]).unwrap();
        let bytes = encode(&set);
        assert_eq!(bytes.len(), 28);
        assert!(decode(&bytes).unwrap().is_empty());
    }

    #[test]
    fn header_fields_are_little_endian_at_documented_offsets() {
        let set = random_set(2, 1);
        let b = encode(&set);
        assert_eq!(&b[0..4], b"TMFS");
        assert_eq!(&b[4..8], &1u32.to_le_bytes());
        assert_eq!(&b[8..12], &128u32.to_le_bytes());
        assert_eq!(&b[12..16], &0u32.to_le_bytes());
        assert_eq!(&b[16..24], &2u64.to_le_bytes());
        assert_eq!(&b[24..28], &set.keypoints()[0].x.to_le_bytes());
        assert_eq!(&b[24 + 48..24 + 48 + 128], &set.descriptors()[0].0[..]);
        let crc = crc32fast::hash(&b[..b.len() - 4]);
        assert_eq!(&b[b.len() - 4..], &crc.to_le_bytes());
    }

    #[test]
    fn encode_into_writes_the_same_bytes() {
        for n in [0, 1, 3, 500] {
            let set = random_set(n, n as u64);
            let mut out = Vec::new();
            encode_into(&set, &mut out).unwrap();
            assert_eq!(out, encode(&set), "n = {n}");
        }
    }

    #[test]
    fn encode_into_reports_writer_failure_as_io() {
        struct Failing;
        impl Write for Failing {
            fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
                Err(std::io::Error::other("disk full"))
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let err = encode_into(&random_set(2, 2), &mut Failing).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::Io);
    }

    #[test]
    fn every_single_byte_flip_is_detected() {
        let bytes = encode(&random_set(3, 3));
        for pos in 0..bytes.len() {
            for delta in [0x01u8, 0x80, 0xff] {
                let mut b = bytes.clone();
                b[pos] ^= delta;
                assert!(decode(&b).is_err(), "flip {delta:#x} at {pos} undetected");
            }
        }
    }

    #[test]
    fn every_truncation_is_detected() {
        let bytes = encode(&random_set(3, 4));
        for len in 0..bytes.len() {
            let err = decode(&bytes[..len]).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::CorruptData, "len {len}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(decode(&longer).unwrap_err().kind(), ErrorKind::CorruptData);
    }

    #[test]
    fn huge_count_is_rejected_without_allocation() {
        // If the count were trusted, these would try to allocate up to 2^64·152 bytes.
        let mut bytes = encode(&random_set(1, 5));
        for count in [u64::MAX, u64::MAX / 152, 1 << 40, 2] {
            bytes[16..24].copy_from_slice(&count.to_le_bytes());
            let err = decode(&bytes).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::CorruptData, "count {count}");
            assert!(err.message().contains(&count.to_string()), "{err}");
        }
    }

    #[test]
    fn newer_version_is_unsupported_and_names_both() {
        let mut bytes = encode(&random_set(1, 6));
        bytes[4..8].copy_from_slice(&7u32.to_le_bytes());
        let err = decode(&bytes).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::Unsupported);
        assert!(
            err.message().contains('7') && err.message().contains('1'),
            "{err}"
        );
        bytes[4..8].copy_from_slice(&0u32.to_le_bytes());
        assert_eq!(decode(&bytes).unwrap_err().kind(), ErrorKind::CorruptData);
    }

    #[test]
    fn bad_magic_says_not_a_feature_set() {
        let mut bytes = encode(&random_set(1, 7));
        bytes[0] = b'X';
        let err = decode(&bytes).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::CorruptData);
        assert!(err.message().contains("not a topomap feature set"));
    }

    #[test]
    fn wrong_checksum_is_corrupt() {
        let mut bytes = encode(&random_set(2, 8));
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        let err = decode(&bytes).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::CorruptData);
        assert!(err.message().contains("checksum"));
    }

    #[test]
    fn non_finite_keypoint_is_rejected_even_with_valid_checksum() {
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let set = FeatureSet::new(vec![kp(1.0, 2.0, bad, 0.0, 0.0, 0)], vec![Sift([1; 128])])
                .unwrap();
            let err = decode(&encode(&set)).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::CorruptData);
        }
    }

    #[test]
    fn wrong_dimension_or_flags_are_unsupported() {
        let mut bytes = encode(&random_set(1, 9));
        bytes[8..12].copy_from_slice(&64u32.to_le_bytes());
        assert_eq!(decode(&bytes).unwrap_err().kind(), ErrorKind::Unsupported);
        let mut bytes = encode(&random_set(1, 9));
        bytes[12] = 1;
        assert_eq!(decode(&bytes).unwrap_err().kind(), ErrorKind::Unsupported);
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        for len in 0..400 {
            let mut b = vec![0u8; len];
            rng.fill(&mut b[..]);
            if len >= 4 && rng.random_bool(0.5) {
                b[..4].copy_from_slice(b"TMFS");
            }
            assert!(decode(&b).is_err());
        }
    }

    fn finite() -> impl Strategy<Value = f32> {
        any::<f32>().prop_filter("finite", |v| v.is_finite())
    }

    proptest! {
        #[test]
        fn proptest_round_trip(
            records in prop::collection::vec(
                ((finite(), finite(), finite(), finite(), finite(), any::<i32>()),
                 prop::collection::vec(any::<u8>(), 128)),
                0..40)
        ) {
            let mut kps = Vec::new();
            let mut ds = Vec::new();
            for ((x, y, s, o, r, oct), d) in records {
                kps.push(kp(x, y, s, o, r, oct));
                let arr: [u8; 128] = d.try_into().unwrap();
                ds.push(Sift(arr));
            }
            let set = FeatureSet::new(kps, ds).unwrap();
            let bytes = encode(&set);
            let back = decode(&bytes).unwrap();
            prop_assert_eq!(bits(&back), bits(&set));
            prop_assert_eq!(back.descriptors(), set.descriptors());
        }
    }
}
