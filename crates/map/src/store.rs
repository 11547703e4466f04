//! The map store: the [`MapStore`] trait and its records (defined in `topomap-traits`, so that
//! other backends and the conformance suite need only the traits crate), and the SQLite schema
//! version.

pub use topomap_traits::store::*;

/// The schema version this build writes and reads. Older files are migrated on open; newer ones
/// are refused with [`ErrorKind::Unsupported`](topomap_traits::ErrorKind::Unsupported).
pub const SCHEMA_VERSION: u32 = 4;
