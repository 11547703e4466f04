//! The one place with `unsafe`: memory-mapping an index file read-only.
//!
//! Why it is sound enough: `memmap2::Mmap::map` is unsafe because the mapped bytes can change (or
//! disappear, raising `SIGBUS`) if another process modifies or truncates the file while it is mapped,
//! which would break the immutability `&[u8]` promises. The index therefore documents, as a
//! requirement of [`VocabTreeIndex::open`](crate::VocabTreeIndex::open), that the file is not modified
//! in place while an index maps it. This crate never does so itself: [`save`](crate::VocabTreeIndex::save)
//! writes a temporary file and renames it over the target, which leaves an existing mapping of the
//! old file intact. Callers who cannot guarantee this use
//! [`open_in_memory`](crate::VocabTreeIndex::open_in_memory), which copies the file instead.
//! The mapped bytes are further only read through bounds-checked accessors, and the content is
//! verified (checksums, structure) when opening.
#![allow(unsafe_code)]

use std::fs::File;

/// Maps `file` read-only.
pub(crate) fn map_readonly(file: &File) -> std::io::Result<memmap2::Mmap> {
    // SAFETY: the mapping is read-only and private to this process; the documented requirement of
    // `VocabTreeIndex::open` is that nobody modifies or truncates the file while it is mapped (see
    // the module docs), so the bytes behind the returned slice stay valid and unchanged.
    unsafe { memmap2::MmapOptions::new().map(file) }
}
