//! The online builder: per frame, query the index, verify the top candidates, and either let
//! the frame stand on a node it sees well (a match, possibly a loop closure) or add it as a new
//! node linked to every node it was verified with.
//!
//! Method (after the image-collections paper's online builder, with a keyframe rule): for each
//! new frame, the index proposes the top `config.candidates` map images (all images for 0); each
//! is matched and verified (in parallel; the map image is image `a` of
//! [`evaluate_pair`](topomap_graph::build::evaluate_pair), the frame image `b` under the id it
//! would get, seed [`pair_seed`]`(config.seed, node, id)`), and scored with the map's similarity.
//!
//! **A match is a strong link.** The frame is also verified against the previous frame of the
//! sequence (kept in memory, not stored), whose similarity `S_prev` says how much two views a
//! step apart share here, with this camera and these features. A node `m` is a **match** when
//! `S(frame, m) > 0` and `S(frame, m) ≥` [`MATCH_FRACTION`]` · S_prev`: the frame sees at least
//! half of what a neighbouring view would. The best such node (ties to the lower id) is the
//! match; with [`BuildConfig::match_similarity`] set, `S ≥` that threshold instead. The rule is
//! relative, so it means the same for 200 or 10 000 features per image, for pinhole and
//! panoramic cameras, and for the inlier ratio and the a-contrario measures, whose `S` is the
//! same ratio. (The paper's rule, any verified link is a match, leaves a node per room linked
//! only by unverified sequence links once weak links verify: measured in benches/README.md.)
//! Without a previous frame (the first frame, or the first after a resume) or with
//! `S_prev = 0` (a gap in the sequence) any `S > 0` is a match.
//!
//! On a match only a link from the previous frame's node to the matched node is stored (its own
//! verification gives `S` and the pose; `S = 0` makes it an [`EdgeKind::Sequence`] link; nothing
//! is stored when the previous node is the matched one, or the link exists) — a loop closure —
//! and the matched node becomes the current node. Otherwise the frame is **added** as a new node
//! together with its links, in the same transaction ([`MapStore::add_image`]): to the previous
//! node (as verified; a sequence link when `S = 0`) and to every other node verified with
//! `S > 0`. Because the frame is added while its link to the current node is still there (only
//! weaker than half), consecutive nodes are linked by verified pair links with poses. The index
//! is updated in memory after each commit.
//!
//! **Loop constraints.** Before a node's links (or a loop-closure link) are stored, the loop
//! constraints of the batch builder ([`topomap_graph::loops`]) judge each new link's pose by the
//! triangles it closes with the links this builder made, whose other two legs have more than
//! twice its parallax: a contradicted rotation withdraws the pose (the link stays), a
//! contradicted direction reverses the translation. Links already stored are not changed, and
//! links loaded from a resumed map carry no parallax, so they neither judge nor are judged.
//! [`OnlineBuilder::loop_report`] says what changed.
//!
//! Crash safety and resumption: every frame is one transaction ([`MapStore::add_frame`]) holding
//! its decision (the node it became or matched), its links with their parallax, and — for a
//! matched frame — its features as the next frame's reference. A killed process loses at most
//! the frame in flight, and a resumed build (an existing online map) starts from the recorded
//! current node, previous frame and parallaxes: killed and resumed, it stores exactly the edges
//! of an uninterrupted build. (Maps recorded before schema 3 have no frames: they resume
//! without a previous node or frame.)

use std::collections::HashMap;
use std::sync::Arc;

use rayon::prelude::*;
use serde::Serialize;
use topomap_geometry::camera::AnyCamera;
use topomap_graph::build::{ImageInput, PairRecord, invert_pose, pair_seed};
use topomap_graph::loops::{LoopDecision, LoopReport, PosedLinks, decide, link_votes};
use topomap_traits::{Error, ErrorKind, FeatureSet, ImageIndex, Outcome, RelativePose, Result};

use crate::build::Extracted;
use crate::config::{BuildConfig, CONFIG_KEY, Pipeline};
use crate::index::{fill, prepare_index};
use crate::map::{camera_for, cameras_of};
use crate::store::{EdgeKind, EdgeRecord, MapStore, NewFrame, NewImage, NodeId};

/// A node is a match for a frame when the frame's similarity to it is at least this fraction of
/// the frame's similarity to the previous frame of the sequence (see the module docs). Chosen on
/// the online table of the fidelity harness (benches/README.md).
pub const MATCH_FRACTION: f64 = 0.5;

/// What happened to one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum FrameOutcome {
    /// The frame became node `id`, linked to the previous frame's node (if any) and to the
    /// other nodes it was verified with.
    Added {
        /// The new node.
        id: NodeId,
        /// The previous frame's node it was linked to.
        linked_to: Option<NodeId>,
        /// The other nodes it was linked to (verified, `S > 0`), ascending.
        also_linked_to: Vec<NodeId>,
    },
    /// The frame matched node `node` (similarity `similarity`); only a link from the previous
    /// frame's node to `node` was added (a loop closure), and `node` is now the current node.
    Matched {
        /// The matched node.
        node: NodeId,
        /// Its similarity.
        similarity: f64,
        /// The previous frame's node that was linked to it.
        linked_from: Option<NodeId>,
    },
}

/// The online builder over a store (see the module docs). Every frame is one transaction.
pub struct OnlineBuilder<'s> {
    store: &'s mut dyn MapStore,
    config: BuildConfig,
    pipeline: Pipeline,
    index: Arc<dyn ImageIndex>,
    features: Vec<FeatureSet>,
    cameras: Vec<AnyCamera>,
    edges: LinkSet,
    prev: Option<NodeId>,
    /// The previous frame of the sequence (features and camera), the reference of a match.
    last_frame: Option<(FeatureSet, AnyCamera)>,
    pairs_verified: usize,
    loops: LoopReport,
}

impl std::fmt::Debug for OnlineBuilder<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnlineBuilder")
            .field("images", &self.features.len())
            .field("edges", &self.edges.links.len())
            .field("prev", &self.prev)
            .field("pairs_verified", &self.pairs_verified)
            .finish()
    }
}

/// What the verifications read (borrowed apart from the store, which is not `Sync`).
struct Ctx<'a> {
    pipeline: &'a Pipeline,
    config: &'a BuildConfig,
    features: &'a [FeatureSet],
    cameras: &'a [AnyCamera],
}

/// Mixed into the seed of a frame's verification against the previous frame.
const PREVIOUS_FRAME_SEED: u64 = 0x7072_6576_6672_616d;

/// One verified pair of the online builder.
#[derive(Clone)]
struct Scored {
    record: PairRecord,
    similarity: f64,
}

impl<'s> OnlineBuilder<'s> {
    /// Starts (or continues) an online build into `store`. A new map stores `config`; an existing
    /// one must have been built online and its stored config is used. `training` feeds the index
    /// training when the store has none (e.g. the first frames of the sequence).
    ///
    /// The stored config has `online = true`. A measure that needs σ_global needs it in the
    /// config (an online build cannot estimate it from the whole collection).
    ///
    /// Errors: an invalid config; an existing map built in batch (`InvalidParameter`) or without
    /// a config (`CorruptData`); a measure needing σ_global without one (`InvalidParameter`);
    /// index training errors (e.g. a vocabulary tree without training features of 2 images);
    /// store errors.
    ///
    /// ```
    /// use topomap_map::build::extract_gray;
    /// use topomap_map::online::{FrameOutcome, OnlineBuilder};
    /// use topomap_map::progress::Progress;
    /// use topomap_map::{BuildConfig, MapStore, Pipeline, SqliteStore};
    /// use topomap_sim::{floorplan::FloorPlan, pose::Pose2, render::*, world::*};
    ///
    /// // A robot drives 4 m east along the corridor, a frame every 0.5 m.
    /// let world = World::new(&FloorPlan::office(), &WorldParams::default())?;
    /// let camera = default_panorama()?;
    /// let mut images = Vec::new();
    /// for i in 0..9 {
    ///     let pose = Pose2::new(1.0 + 0.5 * i as f64, 1.0, 0.0);
    ///     let view = world.render(&pose, &camera, &Scene::default(), &RenderParams::default())?;
    ///     images.push((format!("f{i}"), view.image));
    /// }
    /// let config = BuildConfig { candidates: 4, ..BuildConfig::default() };
    /// let pipeline = Pipeline::new(&config)?;
    /// let (frames, _) = extract_gray(images, &config.camera, &pipeline, &Progress::new(true));
    ///
    /// let mut store = SqliteStore::in_memory()?;
    /// let training: Vec<_> = frames.iter().map(|f| &f.features).collect();
    /// let mut builder = OnlineBuilder::new(&mut store, &config, &training)?;
    /// let outcomes: Vec<FrameOutcome> =
    ///     frames.iter().map(|f| builder.push(f)).collect::<Result<_, _>>()?;
    /// assert_eq!(outcomes[0], FrameOutcome::Added { id: 0, linked_to: None, also_linked_to: vec![] });
    /// // The next frame sees the same place: it matches node 0 and adds nothing.
    /// assert!(matches!(outcomes[1], FrameOutcome::Matched { node: 0, .. }));
    /// drop(builder);
    /// assert!(store.image_count()? < frames.len());
    /// # Ok::<(), topomap_traits::Error>(())
    /// ```
    pub fn new(
        store: &'s mut dyn MapStore,
        config: &BuildConfig,
        training: &[&FeatureSet],
    ) -> Result<OnlineBuilder<'s>> {
        let count = store.image_count()?;
        let stored_config = store.meta(CONFIG_KEY)?;
        let fresh = stored_config.is_none();
        let config = match stored_config {
            Some(text) => {
                let stored = BuildConfig::from_json(&text)?;
                if !stored.online {
                    return Err(Error::invalid(
                        "the map was built in batch; online additions need an online map",
                    ));
                }
                stored
            }
            None if count > 0 => {
                return Err(Error::new(
                    ErrorKind::CorruptData,
                    format!("the map holds {count} images but has no build config"),
                ));
            }
            None => BuildConfig {
                online: true,
                ..config.clone()
            },
        };
        let pipeline = config.pipeline()?;
        if pipeline.similarity.needs_sigma_global() && config.sigma_global.is_none() {
            return Err(Error::invalid(format!(
                "the similarity {:?} needs sigma_global, which an online build cannot estimate; \
                 set it in the config",
                pipeline.similarity.name()
            )));
        }
        let images = store.images()?;
        let mut features = Vec::with_capacity(images.len());
        for im in &images {
            features.push(store.features(im.id)?);
        }
        let cameras = cameras_of(&images)?;
        let mut edges = LinkSet::default();
        for e in store.edges()? {
            // A stored link's parallax is not kept: it judges no new link, and is not judged.
            edges.insert(&e, 0.0);
        }
        // A new map trains on `training`; a resumed one on its stored images (when the index
        // is not stored itself).
        let stored: Vec<&FeatureSet> = features.iter().collect();
        let train = if features.is_empty() {
            training
        } else {
            &stored
        };
        let index = prepare_index(&config, train, store)?;
        fill(&*index, &features)?;
        if fresh {
            store.set_meta(CONFIG_KEY, &config.to_json())?;
        }
        // A resumed build goes on where it stopped: the parallax of the links its frames stored,
        // the current node and the previous frame (its image, or the kept features of a match).
        let frames = store.frames()?;
        for f in &frames {
            for &(a, b, p) in &f.parallax {
                edges.set_parallax(a, b, p);
            }
        }
        let (prev, last_frame) = match frames.last() {
            None => (None, None),
            Some(f) => {
                let kept = if f.added {
                    features.get(f.node as usize).cloned()
                } else {
                    store.frame_features(f.seq)?
                };
                let last = match kept {
                    Some(feats) => Some((feats, camera_for(&f.camera, f.width, f.height)?)),
                    None => None,
                };
                (Some(f.node), last)
            }
        };
        Ok(OnlineBuilder {
            store,
            config,
            pipeline,
            index,
            features,
            cameras,
            edges,
            prev,
            last_frame,
            pairs_verified: 0,
            loops: LoopReport::default(),
        })
    }

    /// The config in use (the stored one for a resumed map).
    pub fn config(&self) -> &BuildConfig {
        &self.config
    }

    /// The current node (the previous frame's node or the one it matched), if any.
    pub fn current(&self) -> Option<NodeId> {
        self.prev
    }

    /// Number of images in the map.
    pub fn image_count(&self) -> usize {
        self.features.len()
    }

    /// Processes the next frame of the sequence (see the module docs): one store transaction at
    /// most.
    ///
    /// Errors: a frame without features, a non-finite keypoint, a camera spec that does not fit
    /// the frame (`InvalidParameter` / `NonFinite`); a duplicate name (from the store); index,
    /// matcher, verifier and similarity errors; store errors. A failed frame changes nothing.
    pub fn push(&mut self, frame: &Extracted) -> Result<FrameOutcome> {
        if frame.features.is_empty() {
            return Err(Error::invalid(format!(
                "frame {:?} has no features",
                frame.name
            )));
        }
        frame
            .features
            .check_finite(&format!("frame {:?}", frame.name))?;
        let camera = camera_for(&frame.camera, frame.width, frame.height)?;
        let new_id = self.features.len() as NodeId;
        let new = NewImage {
            name: &frame.name,
            camera: &frame.camera,
            width: frame.width,
            height: frame.height,
            features: &frame.features,
        };
        if new_id == 0 {
            let id = self.store_frame(frame, new_id, None, Some(&new), &[], &[])?;
            self.commit_image(id, frame, camera.clone())?;
            self.prev = Some(id);
            self.last_frame = Some((frame.features.clone(), camera));
            return Ok(FrameOutcome::Added {
                id,
                linked_to: None,
                also_linked_to: Vec::new(),
            });
        }
        let k = if self.config.candidates == 0 {
            self.features.len()
        } else {
            self.config.candidates
        };
        let shortlist: Vec<NodeId> = self
            .index
            .query(&frame.features, k)?
            .into_iter()
            .filter(|c| c.image < u64::from(new_id))
            .map(|c| c.image as NodeId)
            .collect();
        let frame_input = ImageInput::with_camera(&frame.features, camera.as_dyn());
        let ctx = self.ctx();
        let scored: Vec<Result<(NodeId, Scored)>> = shortlist
            .par_iter()
            .map(|&node| Ok((node, ctx.verify_with_frame(node, new_id, &frame_input)?)))
            .collect();
        let scored = scored.into_iter().collect::<Result<Vec<_>>>()?;
        self.pairs_verified += scored.len();
        // The reference: how much this frame shares with the previous frame of the sequence.
        let reference = match &self.last_frame {
            Some((f, c)) if self.config.match_similarity.is_none() => {
                self.pairs_verified += 1;
                let last = ImageInput::with_camera(f, c.as_dyn());
                let (_, s) = self.pipeline.score_pair(
                    (new_id as usize, &last),
                    (new_id as usize, &frame_input),
                    &self.config.match_params(),
                    self.config.sigma_global,
                    pair_seed(self.config.seed ^ PREVIOUS_FRAME_SEED, new_id as usize, 0),
                )?;
                Some(s)
            }
            _ => None,
        };
        let threshold = match (self.config.match_similarity, reference) {
            (Some(t), _) => Some(t),
            (None, Some(r)) if r > 0.0 => Some(MATCH_FRACTION * r),
            _ => None,
        };
        let best = scored
            .iter()
            .filter(|(_, s)| s.similarity > 0.0 && threshold.is_none_or(|t| s.similarity >= t))
            .min_by(|(na, a), (nb, b)| b.similarity.total_cmp(&a.similarity).then(na.cmp(nb)));
        if let Some(&(matched, ref s)) = best {
            let similarity = s.similarity;
            let mut links = Vec::new();
            let mut parallax = Vec::new();
            let mut report = None;
            let linked_from = match self.prev {
                Some(p) if p != matched => {
                    let (a, b) = (p.min(matched), p.max(matched));
                    if !self.edges.contains(a, b) {
                        let link = self.ctx().verify_stored(a, b)?;
                        self.pairs_verified += 1;
                        links.push(edge_record(a, b, &link));
                        parallax.push(parallax_of(&link));
                        report = Some(self.edges.judge(&mut links, &parallax));
                    }
                    Some(p)
                }
                _ => None,
            };
            // The frame with its decision and its link, in one transaction.
            self.store_frame(
                frame,
                matched,
                Some(&frame.features),
                None,
                &links,
                &parallax,
            )?;
            if let Some(r) = report {
                self.loops.add(r);
            }
            self.prev = Some(matched);
            self.last_frame = Some((frame.features.clone(), camera));
            return Ok(FrameOutcome::Matched {
                node: matched,
                similarity,
                linked_from,
            });
        }
        let mut links = Vec::new();
        let mut parallaxes = Vec::new();
        if let Some(p) = self.prev {
            let link = match scored.iter().find(|(n, _)| *n == p) {
                Some((_, s)) => s.clone(),
                None => {
                    self.pairs_verified += 1;
                    self.ctx().verify_with_frame(p, new_id, &frame_input)?
                }
            };
            links.push(edge_record(p, new_id, &link));
            parallaxes.push(parallax_of(&link));
        }
        let mut also: Vec<NodeId> = scored
            .iter()
            .filter(|(n, s)| Some(*n) != self.prev && s.similarity > 0.0)
            .map(|(n, _)| *n)
            .collect();
        also.sort_unstable();
        for n in &also {
            if let Some((_, s)) = scored.iter().find(|(m, _)| m == n) {
                links.push(edge_record(*n, new_id, s));
                parallaxes.push(parallax_of(s));
            }
        }
        let report = self.edges.judge(&mut links, &parallaxes);
        let id = self.store_frame(frame, new_id, None, Some(&new), &links, &parallaxes)?;
        if id != new_id {
            return Err(Error::new(
                ErrorKind::CorruptData,
                format!("the store gave the new image id {id}, expected {new_id}"),
            ));
        }
        self.commit_image(id, frame, camera.clone())?;
        self.loops.add(report);
        let linked_to = self.prev;
        self.prev = Some(id);
        self.last_frame = Some((frame.features.clone(), camera));
        Ok(FrameOutcome::Added {
            id,
            linked_to,
            also_linked_to: also,
        })
    }

    /// What the loop constraints did to this builder's new links so far (see the module docs).
    pub fn loop_report(&self) -> &LoopReport {
        &self.loops
    }

    /// Image pairs verified so far.
    pub fn pairs_verified(&self) -> usize {
        self.pairs_verified
    }

    /// Records `frame` with its decision (`node`; `image` when it becomes a new node, `features`
    /// kept for a match) and its `links` (one parallax each) in one transaction, then takes the
    /// links into the in-memory link set. Returns the frame's node as the store gave it.
    fn store_frame(
        &mut self,
        frame: &Extracted,
        node: NodeId,
        features: Option<&FeatureSet>,
        image: Option<&NewImage<'_>>,
        links: &[EdgeRecord],
        parallax: &[f64],
    ) -> Result<NodeId> {
        let with_parallax: Vec<(NodeId, NodeId, f64)> = links
            .iter()
            .zip(parallax)
            .map(|(l, &p)| (l.a, l.b, p))
            .collect();
        let record = NewFrame {
            name: &frame.name,
            node,
            camera: &frame.camera,
            width: frame.width,
            height: frame.height,
            features,
            parallax: &with_parallax,
        };
        let id = self.store.add_frame(&record, image, links)?;
        for (l, &p) in links.iter().zip(parallax) {
            self.edges.insert(l, p);
        }
        Ok(id)
    }

    /// In-memory state after the store committed image `id`.
    fn commit_image(&mut self, id: NodeId, frame: &Extracted, camera: AnyCamera) -> Result<()> {
        self.index.insert(u64::from(id), &frame.features)?;
        self.features.push(frame.features.clone());
        self.cameras.push(camera);
        Ok(())
    }

    fn ctx(&self) -> Ctx<'_> {
        Ctx {
            pipeline: &self.pipeline,
            config: &self.config,
            features: &self.features,
            cameras: &self.cameras,
        }
    }
}

impl Ctx<'_> {
    /// Verifies stored node `node` (image `a`) against the frame (image `b`, id `frame_id`).
    fn verify_with_frame(
        &self,
        node: NodeId,
        frame_id: NodeId,
        frame: &ImageInput<'_>,
    ) -> Result<Scored> {
        let (Some(f), Some(c)) = (
            self.features.get(node as usize),
            self.cameras.get(node as usize),
        ) else {
            return Err(Error::invalid(format!("node {node} outside the map")));
        };
        let stored = ImageInput::with_camera(f, c.as_dyn());
        self.score(node as usize, &stored, frame_id as usize, frame)
    }

    /// Verifies two stored nodes `a < b`.
    fn verify_stored(&self, a: NodeId, b: NodeId) -> Result<Scored> {
        let get = |i: NodeId| -> Result<ImageInput<'_>> {
            match (self.features.get(i as usize), self.cameras.get(i as usize)) {
                (Some(f), Some(c)) => Ok(ImageInput::with_camera(f, c.as_dyn())),
                _ => Err(Error::invalid(format!("node {i} outside the map"))),
            }
        };
        let (ia, ib) = (get(a)?, get(b)?);
        self.score(a as usize, &ia, b as usize, &ib)
    }

    fn score(
        &self,
        a: usize,
        ia: &ImageInput<'_>,
        b: usize,
        ib: &ImageInput<'_>,
    ) -> Result<Scored> {
        let (record, similarity) = self.pipeline.score_pair(
            (a, ia),
            (b, ib),
            &self.config.match_params(),
            self.config.sigma_global,
            pair_seed(self.config.seed, a, b),
        )?;
        Ok(Scored { record, similarity })
    }
}

/// The stored link `a < b` of a verified pair: a [`EdgeKind::Pair`] with its similarity and pose
/// when `S > 0`, else a [`EdgeKind::Sequence`] link (similarity 0, no pose).
fn edge_record(a: NodeId, b: NodeId, s: &Scored) -> EdgeRecord {
    let v = s.record.verification.as_ref();
    let linked = s.similarity > 0.0;
    EdgeRecord {
        a,
        b,
        similarity: s.similarity,
        tentative: s.record.matches.len() as u32,
        inliers: s.record.n_inliers() as u32,
        outcome: v.map(|v| v.outcome),
        pose: if linked {
            v.and_then(|v| v.model.as_ref()).and_then(|m| m.pose)
        } else {
            None
        },
        kind: if linked {
            EdgeKind::Pair
        } else {
            EdgeKind::Sequence
        },
    }
}

/// The verification's parallax of a scored pair (0 when unknown).
fn parallax_of(s: &Scored) -> f64 {
    s.record
        .verification
        .as_ref()
        .and_then(|v| v.parallax)
        .filter(|p| p.is_finite())
        .unwrap_or(0.0)
}

/// The links of the map as the loop constraints read them: verified poses from the lower node
/// to the higher, with their parallax (pixels; 0 when unknown).
#[derive(Debug, Default)]
struct LinkSet {
    adjacency: HashMap<NodeId, Vec<NodeId>>,
    links: HashMap<(NodeId, NodeId), (Option<RelativePose>, f64)>,
}

/// A verified pose of a stored link, if it has one.
fn verified_pose(e: &EdgeRecord) -> Option<RelativePose> {
    e.pose
        .filter(|_| e.outcome == Some(Outcome::Verified) && e.kind == EdgeKind::Pair)
}

impl LinkSet {
    fn contains(&self, a: NodeId, b: NodeId) -> bool {
        self.links.contains_key(&(a.min(b), a.max(b)))
    }

    /// Sets the parallax of a link already in the set (a resumed build's stored links).
    fn set_parallax(&mut self, a: NodeId, b: NodeId, parallax: f64) {
        if let Some(l) = self.links.get_mut(&(a.min(b), a.max(b))) {
            l.1 = parallax;
        }
    }

    fn insert(&mut self, e: &EdgeRecord, parallax: f64) {
        let key = (e.a.min(e.b), e.a.max(e.b));
        if self
            .links
            .insert(key, (verified_pose(e), parallax))
            .is_none()
        {
            self.adjacency.entry(key.0).or_default().push(key.1);
            self.adjacency.entry(key.1).or_default().push(key.0);
        }
    }

    /// Judges the poses of `new` links (not yet in the set; `parallax` one per link) by the
    /// triangles they close with the set and with each other, all read before any change, and
    /// corrects them in place.
    fn judge(&self, new: &mut [EdgeRecord], parallax: &[f64]) -> LoopReport {
        let view = WithNew {
            base: self,
            new,
            parallax,
        };
        let decisions: Vec<LoopDecision> = new
            .iter()
            .map(|e| {
                link_votes(&view, e.a as usize, e.b as usize)
                    .map_or(LoopDecision::Unjudged, |v| decide(&v))
            })
            .collect();
        let mut report = LoopReport::default();
        for (e, d) in new.iter_mut().zip(decisions) {
            let key = (e.a.min(e.b), e.a.max(e.b));
            match d {
                LoopDecision::Unjudged => continue,
                LoopDecision::Keep => {}
                LoopDecision::Withdraw => {
                    e.pose = None;
                    report.withdrawn.push(key);
                }
                LoopDecision::Reverse => {
                    if let Some(p) = e.pose.as_mut() {
                        p.translation = -p.translation;
                        report.reversed.push(key);
                    }
                }
            }
            report.checked += 1;
        }
        report
    }
}

/// A [`LinkSet`] with new links on top.
struct WithNew<'a> {
    base: &'a LinkSet,
    new: &'a [EdgeRecord],
    parallax: &'a [f64],
}

impl PosedLinks for WithNew<'_> {
    fn neighbours(&self, a: usize) -> Vec<usize> {
        let mut out: Vec<usize> = self
            .base
            .adjacency
            .get(&(a as NodeId))
            .map_or_else(Vec::new, |v| v.iter().map(|&n| n as usize).collect());
        for e in self.new {
            if e.a as usize == a {
                out.push(e.b as usize);
            } else if e.b as usize == a {
                out.push(e.a as usize);
            }
        }
        out
    }

    fn link(&self, from: usize, to: usize) -> Option<(Option<RelativePose>, f64)> {
        let key = (from.min(to) as NodeId, from.max(to) as NodeId);
        let (pose, parallax) = match self.base.links.get(&key) {
            Some(&(p, x)) => (p, x),
            None => {
                let i = self
                    .new
                    .iter()
                    .position(|e| (e.a.min(e.b), e.a.max(e.b)) == key)?;
                (
                    verified_pose(&self.new[i]),
                    self.parallax.get(i).copied().unwrap_or(0.0),
                )
            }
        };
        // Poses map the lower node to the higher.
        let pose = pose.map(|p| if from < to { p } else { invert_pose(&p) });
        Some((pose, parallax))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use topomap_sim::pose::Pose2;

    /// The true pose from camera `a` to camera `b` (ground `(x, y)`, heading).
    fn relative(a: (f64, f64, f64), b: (f64, f64, f64)) -> RelativePose {
        Pose2::new(a.0, a.1, a.2)
            .relative_pose_to(&Pose2::new(b.0, b.1, b.2))
            .unwrap()
    }

    fn link(a: NodeId, b: NodeId, pose: RelativePose) -> EdgeRecord {
        EdgeRecord {
            a,
            b,
            similarity: 0.2,
            tentative: 100,
            inliers: 50,
            outcome: Some(Outcome::Verified),
            pose: Some(pose),
            kind: EdgeKind::Pair,
        }
    }

    /// A new node's weak link with a reversed translation is mended by the triangle of two
    /// better-determined links; the strong new link is not judged by the weak one; a stored link
    /// without parallax judges nothing.
    #[test]
    fn new_links_are_judged_by_the_triangles_of_better_links() {
        let cams = [(0.0, 0.0, 0.1), (1.0, 0.8, -0.3), (2.0, 0.1, 0.4)];
        let mut set = LinkSet::default();
        set.insert(&link(0, 1, relative(cams[0], cams[1])), 50.0);
        let truth_02 = relative(cams[0], cams[2]);
        let mut reversed = truth_02;
        reversed.translation = -reversed.translation;
        let mut new = [link(1, 2, relative(cams[1], cams[2])), link(0, 2, reversed)];
        let report = set.judge(&mut new, &[40.0, 4.0]);
        assert_eq!(report.reversed, vec![(0, 2)]);
        assert!(report.withdrawn.is_empty());
        assert_eq!(report.checked, 1);
        let mended = new[1].pose.unwrap();
        assert!(mended.translation_error(&truth_02) < 1e-9);
        assert_eq!(new[0].pose, Some(relative(cams[1], cams[2])));

        // The same triangle with the first link loaded from a store (parallax unknown): no
        // judgement.
        let mut stored = LinkSet::default();
        stored.insert(&link(0, 1, relative(cams[0], cams[1])), 0.0);
        let mut new = [link(1, 2, relative(cams[1], cams[2])), link(0, 2, reversed)];
        let report = stored.judge(&mut new, &[40.0, 4.0]);
        assert_eq!(report, LoopReport::default());
        assert_eq!(new[1].pose, Some(reversed));
    }
}
