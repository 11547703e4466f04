//! The index file format: header, section layout, parsing and validation.
//!
//! Little-endian throughout. A 256-byte header, then seven sections, each starting at a multiple of
//! 64 bytes (zero padding between them), so a memory map can read them as flat arrays:
//!
//! | # | section          | element                                  | count          |
//! |---|------------------|------------------------------------------|----------------|
//! | 0 | `word_offsets`   | `u64`: first posting of each word        | `words + 1`    |
//! | 1 | `postings`       | `u32`: `slot << 8 \| tf` (tf saturates at 255) | `postings` |
//! | 2 | `image_ids`      | `u64` image id of each slot              | `images`       |
//! | 3 | `inv_norms`      | `f32`: `1 / ‖tf·idf‖₁` of each slot (0 if empty) | `images` |
//! | 4 | `direct_offsets` | `u64`: first direct entry of each slot   | `images + 1`   |
//! | 5 | `direct`         | `u64`: `word << 32 \| feature`, sorted per slot | `features` |
//! | 6 | `id_order`       | `u32`: slots sorted by ascending id      | `images`       |
//!
//! Header: magic `"TMVTIDX\0"` (0..8), version `u32` (8), header length `u32` = 256 (12),
//! vocabulary hash `u64` (16), words (24), images (32), postings (40), direct entries (48), file
//! length (56), seven `(offset u64, length u64)` pairs (64..176), seven section CRC-32s (176..204),
//! zero `u32` (204), CRC-32 of bytes 0..208 (208), zeros (212..256).

use std::ops::Range;

use topomap_traits::{Error, Result};

use crate::util::{align_up, corrupt, rd_f32, rd_u32, rd_u64};

pub(crate) const MAGIC: &[u8; 8] = b"TMVTIDX\0";
pub(crate) const VERSION: u32 = 1;
pub(crate) const HEADER: usize = 256;
pub(crate) const ALIGN: u64 = 64;
pub(crate) const NSEC: usize = 7;
pub(crate) const HEADER_CRC_AT: usize = 208;
/// Largest number of slots (images, including removed ones before `compact`) of one index.
pub(crate) const MAX_SLOTS: usize = 1 << 24;

/// Section byte ranges and the total file length for the given counts.
pub(crate) fn layout(
    n_words: u64,
    n_images: u64,
    n_postings: u64,
    n_direct: u64,
) -> Option<([(u64, u64); NSEC], u64)> {
    let lens = [
        n_words.checked_add(1)?.checked_mul(8)?,
        n_postings.checked_mul(4)?,
        n_images.checked_mul(8)?,
        n_images.checked_mul(4)?,
        n_images.checked_add(1)?.checked_mul(8)?,
        n_direct.checked_mul(8)?,
        n_images.checked_mul(4)?,
    ];
    let mut out = [(0u64, 0u64); NSEC];
    let mut off = HEADER as u64;
    for (o, &l) in out.iter_mut().zip(lens.iter()) {
        off = align_up(off, ALIGN);
        *o = (off, l);
        off = off.checked_add(l)?;
    }
    Some((out, off))
}

/// The header fields written by the serializer.
pub(crate) fn header_bytes(
    hash: u64,
    counts: [u64; 4],
    secs: &[(u64, u64); NSEC],
    crcs: &[u32; NSEC],
    file_len: u64,
) -> [u8; HEADER] {
    let mut h = [0u8; HEADER];
    h[0..8].copy_from_slice(MAGIC);
    h[8..12].copy_from_slice(&VERSION.to_le_bytes());
    h[12..16].copy_from_slice(&(HEADER as u32).to_le_bytes());
    h[16..24].copy_from_slice(&hash.to_le_bytes());
    for (i, c) in counts.iter().enumerate() {
        h[24 + 8 * i..32 + 8 * i].copy_from_slice(&c.to_le_bytes());
    }
    h[56..64].copy_from_slice(&file_len.to_le_bytes());
    for (i, (o, l)) in secs.iter().enumerate() {
        h[64 + 16 * i..72 + 16 * i].copy_from_slice(&o.to_le_bytes());
        h[72 + 16 * i..80 + 16 * i].copy_from_slice(&l.to_le_bytes());
    }
    for (i, c) in crcs.iter().enumerate() {
        h[176 + 4 * i..180 + 4 * i].copy_from_slice(&c.to_le_bytes());
    }
    let crc = crc32fast::hash(&h[..HEADER_CRC_AT]);
    h[HEADER_CRC_AT..HEADER_CRC_AT + 4].copy_from_slice(&crc.to_le_bytes());
    h
}

/// Owned or memory-mapped bytes of an index file.
pub(crate) enum Storage {
    Owned(Vec<u8>),
    Mapped(memmap2::Mmap),
}

impl Storage {
    #[inline]
    pub(crate) fn bytes(&self) -> &[u8] {
        match self {
            Storage::Owned(v) => v,
            Storage::Mapped(m) => m,
        }
    }
}

/// A parsed, validated, immutable index file (the base layer of an index).
pub(crate) struct Base {
    storage: Storage,
    pub(crate) n_images: usize,
    pub(crate) n_postings: u64,
    pub(crate) n_direct: u64,
    secs: [Range<usize>; NSEC],
}

impl Base {
    /// Parses and validates `storage`.
    ///
    /// Always checked: header checksum, magic, version, vocabulary binding, exact section layout and
    /// file length, zero padding, monotone offset tables, ids strictly ascending through `id_order`,
    /// finite non-negative norms. With `verify`, also every section's CRC-32 (full verification).
    pub(crate) fn parse(
        storage: Storage,
        vocab_hash: u64,
        n_words_vocab: usize,
        verify: bool,
    ) -> Result<Base> {
        let b = storage.bytes();
        if b.len() < HEADER {
            return Err(corrupt(format!(
                "index data truncated: {} bytes, header needs {HEADER}",
                b.len()
            )));
        }
        if b.get(0..8) != Some(MAGIC.as_slice()) {
            return Err(corrupt("not a vocabulary-tree index (bad magic)"));
        }
        let hcrc = rd_u32(b, HEADER_CRC_AT).unwrap_or(0);
        if crc32fast::hash(&b[..HEADER_CRC_AT]) != hcrc {
            return Err(corrupt("index header checksum mismatch"));
        }
        if b[204..208]
            .iter()
            .chain(b[212..HEADER].iter())
            .any(|&x| x != 0)
        {
            return Err(corrupt("index header padding is not zero"));
        }
        let version = rd_u32(b, 8).unwrap_or(0);
        if version != VERSION || rd_u32(b, 12) != Some(HEADER as u32) {
            return Err(corrupt(format!("unsupported index version {version}")));
        }
        let hash = rd_u64(b, 16).unwrap_or(0);
        let g = |o: usize| rd_u64(b, o).unwrap_or(u64::MAX);
        let (n_words, n_images, n_postings, n_direct, file_len) =
            (g(24), g(32), g(40), g(48), g(56));
        if hash != vocab_hash {
            return Err(Error::invalid(format!(
                "index was built with vocabulary {hash:016x}, given vocabulary {vocab_hash:016x}"
            )));
        }
        if n_words != n_words_vocab as u64 {
            return Err(Error::invalid(format!(
                "index has {n_words} words, vocabulary {n_words_vocab}"
            )));
        }
        if n_images > MAX_SLOTS as u64 {
            return Err(corrupt(format!(
                "index claims {n_images} images (max {MAX_SLOTS})"
            )));
        }
        let Some((secs, total)) = layout(n_words, n_images, n_postings, n_direct) else {
            return Err(corrupt("index counts overflow"));
        };
        if total != file_len || file_len != b.len() as u64 {
            return Err(corrupt(format!(
                "index length {} does not match its header ({file_len}, layout {total}): truncated or padded",
                b.len()
            )));
        }
        let mut ranges: [Range<usize>; NSEC] = Default::default();
        let mut prev_end = HEADER;
        for (i, &(o, l)) in secs.iter().enumerate() {
            if g(64 + 16 * i) != o || g(72 + 16 * i) != l {
                return Err(corrupt(format!(
                    "index section {i} is not at its expected place"
                )));
            }
            let (o, l) = (o as usize, l as usize);
            if b[prev_end..o].iter().any(|&x| x != 0) {
                return Err(corrupt(format!(
                    "padding before index section {i} is not zero"
                )));
            }
            if verify {
                let want = rd_u32(b, 176 + 4 * i).unwrap_or(0);
                if crc32fast::hash(&b[o..o + l]) != want {
                    return Err(corrupt(format!("index section {i} checksum mismatch")));
                }
            }
            ranges[i] = o..o + l;
            prev_end = o + l;
        }
        let base = Base {
            n_images: n_images as usize,
            n_postings,
            n_direct,
            secs: ranges,
            storage,
        };
        base.check_structure()?;
        Ok(base)
    }

    fn check_structure(&self) -> Result<()> {
        let monotone = |sec: &[u8], last: u64, what: &str| -> Result<()> {
            let mut prev = 0u64;
            for (i, c) in sec.chunks_exact(8).enumerate() {
                let mut a = [0u8; 8];
                a.copy_from_slice(c);
                let v = u64::from_le_bytes(a);
                if (i == 0 && v != 0) || v < prev {
                    return Err(corrupt(format!("{what} offsets are not monotone")));
                }
                prev = v;
            }
            if prev != last {
                return Err(corrupt(format!("{what} offsets do not end at {last}")));
            }
            Ok(())
        };
        monotone(self.sec(0), self.n_postings, "posting")?;
        monotone(self.sec(4), self.n_direct, "direct")?;
        for c in self.sec(3).chunks_exact(4) {
            let v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            if !(v.is_finite() && v >= 0.0) {
                return Err(corrupt("image norm is negative or not finite"));
            }
        }
        let mut prev: Option<u64> = None;
        for c in self.sec(6).chunks_exact(4) {
            let slot = u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as usize;
            let Some(id) = self.id(slot) else {
                return Err(corrupt("id order names a slot out of range"));
            };
            if prev.is_some_and(|p| p >= id) {
                return Err(corrupt("image ids are not strictly ascending in id order"));
            }
            prev = Some(id);
        }
        Ok(())
    }

    #[inline]
    fn sec(&self, i: usize) -> &[u8] {
        self.secs
            .get(i)
            .and_then(|r| self.storage.bytes().get(r.clone()))
            .unwrap_or(&[])
    }

    /// Whether the bytes are a memory map.
    pub(crate) fn is_mapped(&self) -> bool {
        matches!(self.storage, Storage::Mapped(_))
    }

    /// Posting bytes of word `w` (4 bytes each).
    #[inline]
    pub(crate) fn postings(&self, w: usize) -> Result<&[u8]> {
        let wo = self.sec(0);
        let (Some(s), Some(e)) = (rd_u64(wo, 8 * w), rd_u64(wo, 8 * w + 8)) else {
            return Err(corrupt(format!("word {w} out of the index's range")));
        };
        self.sec(1)
            .get((s as usize).saturating_mul(4)..(e as usize).saturating_mul(4))
            .ok_or_else(|| corrupt("posting range out of bounds"))
    }

    /// Number of postings of word `w` (0 if out of range).
    #[inline]
    pub(crate) fn posting_len(&self, w: usize) -> u64 {
        let wo = self.sec(0);
        match (rd_u64(wo, 8 * w), rd_u64(wo, 8 * w + 8)) {
            (Some(s), Some(e)) => e.saturating_sub(s),
            _ => 0,
        }
    }

    /// The inverse-norm section (4 bytes per slot).
    #[inline]
    pub(crate) fn inv_norms(&self) -> &[u8] {
        self.sec(3)
    }

    /// Inverse norm of `slot`.
    pub(crate) fn inv_norm(&self, slot: usize) -> Option<f32> {
        rd_f32(self.sec(3), slot.checked_mul(4)?)
    }

    /// Image id of `slot`.
    #[inline]
    pub(crate) fn id(&self, slot: usize) -> Option<u64> {
        rd_u64(self.sec(2), slot.checked_mul(8)?)
    }

    /// Direct-index entries of `slot` (`word << 32 | feature`).
    pub(crate) fn direct(&self, slot: usize) -> Result<Vec<u64>> {
        let dof = self.sec(4);
        let (Some(s), Some(e)) = (rd_u64(dof, 8 * slot), rd_u64(dof, 8 * slot + 8)) else {
            return Err(corrupt(format!("slot {slot} out of the direct index")));
        };
        let bytes = self
            .sec(5)
            .get((s as usize).saturating_mul(8)..(e as usize).saturating_mul(8))
            .ok_or_else(|| corrupt("direct range out of bounds"))?;
        Ok(bytes
            .chunks_exact(8)
            .map(|c| {
                let mut a = [0u8; 8];
                a.copy_from_slice(c);
                u64::from_le_bytes(a)
            })
            .collect())
    }

    /// The slot of image `id`, by binary search over `id_order`.
    pub(crate) fn find(&self, id: u64) -> Option<usize> {
        let order = self.sec(6);
        let (mut lo, mut hi) = (0usize, self.n_images);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            let slot = rd_u32(order, 4 * mid)? as usize;
            let v = self.id(slot)?;
            match v.cmp(&id) {
                std::cmp::Ordering::Equal => return Some(slot),
                std::cmp::Ordering::Less => lo = mid + 1,
                std::cmp::Ordering::Greater => hi = mid,
            }
        }
        None
    }
}
