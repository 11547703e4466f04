//! The map store: what a map holds and the [`MapStore`] trait every storage backend implements
//! (the SQLite file of `topomap-map`, a server store), and whose contract
//! `topomap-conformance`'s `map_store_conformance!` checks.
//!
//! A map holds (in one file for the SQLite default, `topomap_map::SqliteStore`):
//! - **images** — node id (dense, `0, 1, 2, …` in insertion order; never reused), name (unique;
//!   for folder builds the file name), camera spec (`CameraSpec`
//!   text), image size and the SIFT feature set;
//! - **edges** — similarity, tentative matches, inliers, verification outcome and relative pose,
//!   stored once per unordered pair with `a < b` and the pose mapping `a`'s camera frame to `b`'s;
//! - **places** (named labelings, e.g. the clusters of a normalized cut), **reductions** (named
//!   kept sets, e.g. a CDS), **blobs** (the image index, the vocabulary) and **meta** (the
//!   `BuildConfig` the map was built with, as JSON, and other keys).
//!
//! Every mutating call is one transaction: after a crash the map is as it was after the last
//! completed call.

use crate::{FeatureSet, Outcome, RelativePose, Result};

/// A node of the map: the index of an image in insertion order.
pub type NodeId = u32;

/// An image of the map, without its features.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageRecord {
    /// Node id.
    pub id: NodeId,
    /// Unique name (the file name for folder builds).
    pub name: String,
    /// Camera spec text (parses as a `CameraSpec`).
    pub camera: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Number of features.
    pub n_features: u32,
}

/// An image to add: everything of an [`ImageRecord`] but the id, and the features.
#[derive(Debug, Clone, Copy)]
pub struct NewImage<'a> {
    /// Unique name.
    pub name: &'a str,
    /// Camera spec text.
    pub camera: &'a str,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The SIFT features.
    pub features: &'a FeatureSet,
}

/// A frame of an online build to record with its decision ([`MapStore::add_frame`]).
#[derive(Debug, Clone, Copy)]
pub struct NewFrame<'a> {
    /// The frame's unique name (the image's name when the frame becomes a node).
    pub name: &'a str,
    /// The node the frame matched (ignored when it is added as a new node).
    pub node: NodeId,
    /// Camera spec text of the frame.
    pub camera: &'a str,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// The features of a frame that matched, kept as the next frame's reference (only the latest
    /// frame of each track keeps them); `None` for an added frame (its image holds them).
    pub features: Option<&'a FeatureSet>,
    /// The links the frame stored, with the parallax the loop constraints weigh them by.
    pub parallax: &'a [(NodeId, NodeId, f64)],
    /// The sequence the frame belongs to: one robot's (or one camera's) stream of frames. A map
    /// many robots build at once holds one track per robot; a single robot's map uses `""`.
    pub track: &'a str,
    /// The map the writer decided on: the map as it was after frames `0 .. expected_seq`. When a
    /// frame recorded since added a node or a link (what a decision reads), the call fails with
    /// [`Conflict`](crate::ErrorKind::Conflict) and changes nothing (the writer reads the new
    /// frames and decides again); frames of other tracks that only matched a node without a link
    /// change nothing a decision reads and do not conflict. `None`: no check.
    pub expected_seq: Option<u64>,
}

/// A recorded frame of an online build ([`MapStore::frames`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    /// Position in the sequence, from 0.
    pub seq: u64,
    /// The frame's name.
    pub name: String,
    /// The node the frame became (`added`) or matched.
    pub node: NodeId,
    /// Whether the frame became a new node.
    pub added: bool,
    /// Camera spec text.
    pub camera: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// The links the frame stored, with their parallax.
    pub parallax: Vec<(NodeId, NodeId, f64)>,
    /// The frame's track ([`NewFrame::track`]).
    pub track: String,
}

/// How an edge came to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdgeKind {
    /// A verified (or scored) image pair.
    Pair,
    /// The online builder's link between consecutive frames whose pair did not verify: the robot
    /// drove from one to the other, so they are connected, but no geometry relates them.
    Sequence,
}

/// An edge of the map (`a < b`).
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeRecord {
    /// Lower node id.
    pub a: NodeId,
    /// Higher node id.
    pub b: NodeId,
    /// Similarity `S ≥ 0` under the map's measure (0 only for [`EdgeKind::Sequence`] links).
    pub similarity: f64,
    /// Tentative (ratio-test) matches.
    pub tentative: u32,
    /// Verified inliers.
    pub inliers: u32,
    /// How the verification ended (`None`: not verified).
    pub outcome: Option<Outcome>,
    /// Relative pose from `a`'s camera frame to `b`'s (`x_b = R x_a + t`, unit `t`), if any.
    pub pose: Option<RelativePose>,
    /// Pair or sequence link.
    pub kind: EdgeKind,
}

/// The named records of a map ([`MapStore::names`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Named {
    /// Labelings ([`MapStore::places`]).
    Places,
    /// Kept sets ([`MapStore::reduction`]).
    Reductions,
    /// Blobs ([`MapStore::blob`]).
    Blobs,
    /// Meta keys ([`MapStore::meta`]).
    Meta,
}

impl Named {
    /// The table and column holding the names (the same in every SQL store).
    pub fn table_and_column(self) -> (&'static str, &'static str) {
        match self {
            Named::Places => ("place_sets", "name"),
            Named::Reductions => ("reduction_sets", "name"),
            Named::Blobs => ("blobs", "name"),
            Named::Meta => ("meta", "key"),
        }
    }
}

/// In the links given with a new image ([`MapStore::add_image`], [`MapStore::add_frame`] with an
/// image), the new image's id: the store puts the id it allocates in its place (as `b`, the higher
/// end). Writers that share a map must name the new image so, since another writer may take the id
/// they would guess from [`MapStore::image_count`] between the two calls.
pub const NEW_NODE: NodeId = NodeId::MAX;

/// Storage of a map. Implementations: `topomap_map::SqliteStore` (a file, or in memory).
///
/// Ids: a new image gets id [`MapStore::image_count`] (ids are dense and never reused), so links
/// given with it may name that id, or [`NEW_NODE`] (which a writer sharing the map must use).
/// Errors carry a kind: `NotFound` for an unknown id or name, `InvalidParameter` for a duplicate
/// name or a link to a missing node, `CorruptData` for a file that is not a map or holds
/// undecodable data, `Unsupported` for a newer schema, `Conflict` for a frame decided on a map
/// that changed since, `Io` for storage failures. A failed call changes nothing.
pub trait MapStore: Send {
    /// Short name of the backend (`"sqlite"`).
    fn backend(&self) -> &str;
    /// Schema version of the open map.
    fn schema_version(&self) -> Result<u32>;

    /// Adds an image and the `links` that touch it (the new id is the current
    /// [`image_count`](MapStore::image_count)), in one transaction; returns the new id.
    fn add_image(&mut self, image: &NewImage<'_>, links: &[EdgeRecord]) -> Result<NodeId>;
    /// Adds images in one transaction (batch builds); returns their ids in order.
    fn add_images(&mut self, images: &[NewImage<'_>]) -> Result<Vec<NodeId>>;
    /// Inserts or replaces edges (keyed by `(a, b)`), in one transaction.
    fn put_edges(&mut self, edges: &[EdgeRecord]) -> Result<()>;

    /// Records an online frame with its decision, in one transaction: the frame as a new node
    /// (`image`, its id the current [`image_count`](MapStore::image_count)) or as a match of
    /// `frame.node` (`image` `None`), the `links` it stored, and the frame row (its sequence
    /// number the next one). The kept features of the track's previous frame are dropped.
    /// Returns the frame's node.
    ///
    /// Errors: `Conflict` when a frame recorded from `frame.expected_seq` on added a node or a
    /// link;
    /// `InvalidParameter` for a frame name already recorded, a matched node that does not
    /// exist, an image named otherwise than the frame, a bad link; `Unsupported` on a store
    /// without frames.
    fn add_frame(
        &mut self,
        frame: &NewFrame<'_>,
        image: Option<&NewImage<'_>>,
        links: &[EdgeRecord],
    ) -> Result<NodeId>;
    /// The recorded frames in sequence order (empty for maps built in batch or before frames
    /// were recorded).
    fn frames(&self) -> Result<Vec<FrameRecord>>;
    /// The recorded frames from sequence number `seq` on, in order: what other writers added
    /// since a writer last looked. The default filters [`frames`](MapStore::frames).
    fn frames_from(&self, seq: u64) -> Result<Vec<FrameRecord>> {
        let mut all = self.frames()?;
        all.retain(|f| f.seq >= seq);
        Ok(all)
    }
    /// The kept features of frame `seq` (a matched frame, the latest of its track), if any.
    fn frame_features(&self, seq: u64) -> Result<Option<FeatureSet>>;

    /// A whole batch map into an empty store: the images (ids `0, 1, …` in order), the edges
    /// between them and the meta values, so that a reader (or a crash) sees either no images or
    /// the finished map. Backends should do it in one transaction (the SQLite store does); this
    /// default runs the three steps one after another.
    ///
    /// Errors: `InvalidParameter` when the store already holds images; those of the steps.
    fn add_map(
        &mut self,
        images: &[NewImage<'_>],
        edges: &[EdgeRecord],
        meta: &[(&str, &str)],
    ) -> Result<Vec<NodeId>> {
        let n = self.image_count()?;
        if n > 0 {
            return Err(crate::Error::invalid(format!(
                "the map already holds {n} images; a batch map goes into an empty one"
            )));
        }
        let ids = self.add_images(images)?;
        self.put_edges(edges)?;
        for (k, v) in meta {
            self.set_meta(k, v)?;
        }
        Ok(ids)
    }

    /// Number of images.
    fn image_count(&self) -> Result<usize>;
    /// All images, by id.
    fn images(&self) -> Result<Vec<ImageRecord>>;
    /// The image called `name`, if any.
    fn image_by_name(&self, name: &str) -> Result<Option<ImageRecord>>;
    /// The features of image `id`.
    fn features(&self, id: NodeId) -> Result<FeatureSet>;
    /// The features of the images `ids`, in that order (loading a whole map). The default calls
    /// [`features`](MapStore::features) for each; a server store reads them in a few round
    /// trips. Errors: as [`features`](MapStore::features).
    fn features_of(&self, ids: &[NodeId]) -> Result<Vec<FeatureSet>> {
        ids.iter().map(|&id| self.features(id)).collect()
    }
    /// All edges, sorted by `(a, b)`.
    fn edges(&self) -> Result<Vec<EdgeRecord>>;
    /// The images from id `first` on, by id (what other writers added since). The default
    /// filters [`images`](MapStore::images).
    fn images_from(&self, first: NodeId) -> Result<Vec<ImageRecord>> {
        let mut all = self.images()?;
        all.retain(|im| im.id >= first);
        Ok(all)
    }
    /// The stored edges of the pairs `pairs` (each `(a, b)` with `a < b`), sorted by `(a, b)`;
    /// pairs without an edge are left out. The default filters [`edges`](MapStore::edges).
    fn edges_of(&self, pairs: &[(NodeId, NodeId)]) -> Result<Vec<EdgeRecord>> {
        let wanted: std::collections::HashSet<(NodeId, NodeId)> = pairs.iter().copied().collect();
        let mut all = self.edges()?;
        all.retain(|e| wanted.contains(&(e.a, e.b)));
        Ok(all)
    }

    /// Replaces the labeling called `name` (one label per listed node).
    fn set_places(&mut self, name: &str, labels: &[(NodeId, u32)]) -> Result<()>;
    /// The labeling called `name`, sorted by node, if stored.
    fn places(&self, name: &str) -> Result<Option<Vec<(NodeId, u32)>>>;
    /// Replaces the kept set called `name`.
    fn set_reduction(&mut self, name: &str, kept: &[NodeId]) -> Result<()>;
    /// The kept set called `name`, ascending, if stored.
    fn reduction(&self, name: &str) -> Result<Option<Vec<NodeId>>>;

    /// Stores a named binary blob (the image index, the vocabulary), replacing any old one.
    fn put_blob(&mut self, name: &str, bytes: &[u8]) -> Result<()>;
    /// The blob called `name`, if stored.
    fn blob(&self, name: &str) -> Result<Option<Vec<u8>>>;
    /// Stores the blob `name` unless one is stored already; returns the stored blob (`bytes`, or
    /// the one another writer stored first). Writers that start a map at the same time agree on
    /// one index this way. The default reads then writes, which is atomic only for a single
    /// writer; the stores of this project override it with one transaction.
    fn put_blob_if_absent(&mut self, name: &str, bytes: &[u8]) -> Result<Vec<u8>> {
        match self.blob(name)? {
            Some(stored) => Ok(stored),
            None => {
                self.put_blob(name, bytes)?;
                Ok(bytes.to_vec())
            }
        }
    }
    /// Sets a text value (e.g. `"build_config"`, JSON).
    fn set_meta(&mut self, key: &str, value: &str) -> Result<()>;
    /// The text value of `key`, if set.
    fn meta(&self, key: &str) -> Result<Option<String>>;
    /// Sets `key` unless it is set already; returns the stored value (`value`, or the one
    /// another writer set first). Atomicity as [`put_blob_if_absent`](MapStore::put_blob_if_absent).
    fn set_meta_if_absent(&mut self, key: &str, value: &str) -> Result<String> {
        match self.meta(key)? {
            Some(stored) => Ok(stored),
            None => {
                self.set_meta(key, value)?;
                Ok(value.to_string())
            }
        }
    }

    /// The names of the stored records of one kind, sorted: labelings, kept sets, blobs or meta
    /// keys (for copying and listing a whole map).
    fn names(&self, kind: Named) -> Result<Vec<String>>;

    /// Who else is writing this map now, described for a message (`process 1234 (topomap build
    /// …)`), where the backend can tell; `None` when nobody is (or the backend cannot say). Lets a
    /// reader tell a map under construction from a damaged one.
    fn writer(&self) -> Option<String> {
        None
    }
}

/// The text and byte forms of edge fields that every store writes the same way (the SQLite file
/// and a server store share them, so a copied map is bit-identical).
pub mod codec {
    use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

    use super::{EdgeKind, EdgeRecord, NEW_NODE, NewImage, NodeId};
    use crate::{Error, ErrorKind, Outcome, RelativePose, Result};

    /// Size of an encoded relative pose: 12 little-endian `f64`.
    pub const POSE_BYTES: usize = 96;

    /// The stored name of an outcome (`"verified"`, `"planar"`, `"pure_rotation"`,
    /// `"too_few_inliers"`, `"degenerate"`).
    pub fn outcome_text(o: Outcome) -> &'static str {
        match o {
            Outcome::Verified => "verified",
            Outcome::Planar => "planar",
            Outcome::PureRotation => "pure_rotation",
            Outcome::TooFewInliers => "too_few_inliers",
            Outcome::Degenerate => "degenerate",
        }
    }

    /// The outcome of a stored name ([`outcome_text`]); `None` for another text.
    pub fn outcome_from(s: &str) -> Option<Outcome> {
        Some(match s {
            "verified" => Outcome::Verified,
            "planar" => Outcome::Planar,
            "pure_rotation" => Outcome::PureRotation,
            "too_few_inliers" => Outcome::TooFewInliers,
            "degenerate" => Outcome::Degenerate,
            _ => return None,
        })
    }

    /// The stored name of an edge kind (`"pair"`, `"sequence"`).
    pub fn kind_text(k: EdgeKind) -> &'static str {
        match k {
            EdgeKind::Pair => "pair",
            EdgeKind::Sequence => "sequence",
        }
    }

    /// The edge kind of a stored name ([`kind_text`]); `None` for another text.
    pub fn kind_from(s: &str) -> Option<EdgeKind> {
        match s {
            "pair" => Some(EdgeKind::Pair),
            "sequence" => Some(EdgeKind::Sequence),
            _ => None,
        }
    }

    /// The 96-byte encoding of a pose: `R` row-major, then `t`, little-endian `f64`.
    pub fn encode_pose(p: &RelativePose) -> Vec<u8> {
        let r = p.rotation.matrix();
        let t = p.translation.as_ref();
        let mut out = Vec::with_capacity(POSE_BYTES);
        for i in 0..3 {
            for j in 0..3 {
                out.extend_from_slice(&r[(i, j)].to_le_bytes());
            }
        }
        for i in 0..3 {
            out.extend_from_slice(&t[i].to_le_bytes());
        }
        out
    }

    /// Decodes [`encode_pose`] bit-exactly; `None` for a wrong length or a non-finite entry.
    pub fn decode_pose(bytes: &[u8]) -> Option<RelativePose> {
        if bytes.len() != POSE_BYTES {
            return None;
        }
        let mut v = [0.0f64; 12];
        for (k, chunk) in bytes.chunks_exact(8).enumerate() {
            let arr: [u8; 8] = chunk.try_into().ok()?;
            let x = f64::from_le_bytes(arr);
            if !x.is_finite() {
                return None;
            }
            *v.get_mut(k)? = x;
        }
        let r = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
        Some(RelativePose {
            // Stored exactly as written; no re-orthonormalization, so the round trip is bit-exact.
            rotation: Rotation3::from_matrix_unchecked(r),
            translation: Unit::new_unchecked(Vector3::new(v[9], v[10], v[11])),
        })
    }

    /// The `Conflict` error of a frame decided after `after` frames when `changed` frames since
    /// added nodes or links ([`NewFrame::expected_seq`](super::NewFrame::expected_seq)), for map
    /// `label`.
    pub fn conflict(
        label: &str,
        frame: &str,
        after: impl std::fmt::Display,
        changed: i64,
    ) -> Error {
        Error::new(
            ErrorKind::Conflict,
            format!(
                "map {label}: frame `{frame}` was decided after {after} frames; {changed} frames \
                 since added nodes or links (another writer)"
            ),
        )
    }

    /// The links of a new image with [`NEW_NODE`] (as the higher end) replaced by its id `id`.
    pub fn with_new_node(links: &[EdgeRecord], id: NodeId) -> Vec<EdgeRecord> {
        links
            .iter()
            .map(|l| EdgeRecord {
                b: if l.b == NEW_NODE { id } else { l.b },
                ..l.clone()
            })
            .collect()
    }

    /// Checks an edge against the nodes `0..n_nodes`; `label` names the map in messages.
    pub fn validate_edge(label: &str, e: &EdgeRecord, n_nodes: u32) -> Result<()> {
        let (a, b) = (e.a, e.b);
        if a >= b {
            return Err(Error::invalid(format!(
                "map {label}: edge ({a}, {b}): must have a < b (store each pair once, lower id first)"
            )));
        }
        if b >= n_nodes {
            return Err(Error::invalid(format!(
                "map {label}: edge ({a}, {b}): node {b} does not exist (the map has {n_nodes} images)"
            )));
        }
        if !e.similarity.is_finite() {
            return Err(Error::non_finite(format!(
                "map {label}: edge ({a}, {b}): similarity {} is not finite",
                e.similarity
            )));
        }
        if e.similarity < 0.0 {
            return Err(Error::invalid(format!(
                "map {label}: edge ({a}, {b}): similarity {} is negative",
                e.similarity
            )));
        }
        if let Some(p) = &e.pose {
            let finite = p.rotation.matrix().iter().all(|x| x.is_finite())
                && p.translation.iter().all(|x| x.is_finite());
            if !finite {
                return Err(Error::non_finite(format!(
                    "map {label}: edge ({a}, {b}): the relative pose is not finite"
                )));
            }
        }
        Ok(())
    }

    /// Checks an image to add (a non-empty name, a feature count that fits `u32`); returns its
    /// feature count. `label` names the map in messages.
    pub fn validate_image(label: &str, image: &NewImage<'_>) -> Result<u32> {
        if image.name.is_empty() {
            return Err(Error::invalid(format!(
                "map {label}: an image needs a non-empty name"
            )));
        }
        u32::try_from(image.features.len()).map_err(|_| {
            Error::invalid(format!(
                "map {label}: image `{}`: {} features is more than a map stores",
                image.name,
                image.features.len()
            ))
        })
    }
}
