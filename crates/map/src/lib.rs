//! # topomap-map
//!
//! The map store, batch and online map building, global localization and the seed papers'
//! evaluations.
//!
//! - [`store`]: the [`MapStore`] trait and what a map holds;
//!   [`sqlite`]: the SQLite file backend (WAL mode, one transaction per insertion, schema
//!   versions with migrations; one writer at a time — a second is refused with
//!   [`ErrorKind::Busy`](topomap_traits::ErrorKind::Busy) naming the process that holds the map —
//!   and any number of readers).
//! - [`config`]: the [`BuildConfig`] stored in every map and the
//!   [`Pipeline`] of components it names.
//! - [`copy`]: a whole map copied between stores (file ⇄ server), and two maps compared.
//! - [`build`]: batch building from an unordered image collection; [`online`]: the
//!   image-collections paper's online builder for sequences.
//! - [`map`]: a map loaded for queries (features, cameras, graph, image index);
//!   [`localize`]: global localization of a new image; [`evaluate`]: leave-one-out localization
//!   against a CDS, leave-one-out cluster vote, and ground-truth statistics.
//!
//! **Conventions.** Node ids are dense `u32` in insertion order. Edges are stored once with
//! `a < b`; their relative pose maps `a`'s camera frame to `b`'s (`x_b = R x_a + t`, camera frame
//! x right, y down, z forward, unit `t`). Positions in truth files are metres in a world frame
//! (x east, y north), headings radians counter-clockwise from +x.
#![deny(missing_docs)]

pub mod build;
pub mod config;
pub mod copy;
pub mod evaluate;
pub mod index;
pub mod localize;
pub mod map;
pub mod online;
pub mod progress;
pub mod sqlite;
pub mod store;
mod writer_lock;

pub use config::{BuildConfig, Pipeline};
pub use map::Map;
pub use sqlite::SqliteStore;
pub use store::{
    EdgeKind, EdgeRecord, FrameRecord, ImageRecord, MapStore, NewFrame, NewImage, NodeId,
};
