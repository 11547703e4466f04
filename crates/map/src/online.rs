//! The online builder: per frame, query the index, verify the top candidates, and either let
//! the frame stand on a node it sees well (a match, possibly a loop closure) or add it as a new
//! node linked to every node it was verified with.
//!
//! Method (after the image-collections paper's online builder, with a keyframe rule): for each
//! new frame, the index proposes the top `config.candidates` map images (all images for 0); each
//! is matched and verified (in parallel; the map image is image `a` of
//! [`evaluate_pair`](topomap_graph::build::evaluate_pair), the frame image `b` under the id it
//! would get, seed [`pair_seed`]`(`[`frame_seed`]`(config.seed, frame name), node, usize::MAX)`:
//! the frame's verifications do not depend on the id it gets), and scored with the map's
//! similarity.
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
//! the frame in flight, and a resumed build (an existing online map) starts from its track's
//! recorded current node and previous frame, and the recorded parallaxes: killed and resumed, it stores exactly the edges
//! of an uninterrupted build. (Maps recorded before schema 3 have no frames: they resume
//! without a previous node or frame.)
//!
//! **Many robots.** Several builders may add frames to one map at once, each robot with its own
//! **track** ([`OnlineBuilder::with_track`]; the frames' [`NewFrame::track`]): the previous
//! frame and current node are per track, the nodes and links are everybody's. Before every
//! decision a builder takes in the frames other writers recorded ([`OnlineBuilder::sync`]: their
//! nodes join its index, so a robot matches and links to the places another robot mapped — a loop
//! closure between robots), and it stores the frame with [`NewFrame::expected_seq`]: when
//! another writer's frame added a node or a link in between, the store refuses it with
//! `Conflict`, and the builder takes in the new frames and decides again (verifications already
//! made are reused). Frames of other tracks that matched a node without a link change nothing a
//! decision reads (nodes, links; a track's own state is its own) and do not conflict. Every
//! frame was therefore decided on the nodes and links of all frames before it, exactly as one
//! builder would have decided it: **one builder replaying the frames of all tracks in the order the map
//! recorded them ([`OnlineBuilder::push_as`]) stores the same images, edges and frames**, bit for
//! bit — which is how the fleet test checks that nothing was lost, duplicated or misattributed.
//! A track must have one writer at a time (a killed robot's builder, restarted, resumes its track
//! from its latest recorded frame); the server store's `lock_track` enforces it.

use std::collections::HashMap;
use std::sync::Arc;

use rayon::prelude::*;
use serde::Serialize;
use topomap_geometry::camera::AnyCamera;
use topomap_graph::build::{ImageInput, PairRecord, invert_pose, pair_seed};
use topomap_graph::loops::{LoopDecision, LoopReport, PosedLinks, decide, link_votes};
use topomap_traits::{
    Error, ErrorKind, FeatureSet, HasErrorKind, ImageIndex, Outcome, RelativePose, Result,
};

use crate::build::Extracted;
use crate::config::{BuildConfig, CONFIG_KEY, Pipeline};
use crate::index::{fill, has_training_state, prepare_index};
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
    /// The track [`push`](OnlineBuilder::push) adds frames to.
    track: String,
    /// Where every track of the map is: its current node and its previous frame.
    tracks: HashMap<String, TrackState>,
    /// The frames of the map this builder has taken in (the next frame's sequence number).
    next_seq: u64,
    /// Frames this builder stored that [`sync`](OnlineBuilder::sync) has not passed yet (their
    /// sequence numbers are not known: frames of other tracks that change nothing may precede
    /// them).
    own: std::collections::HashSet<String>,
    pairs_verified: usize,
    loops: LoopReport,
    conflicts: usize,
    followed: usize,
}

impl std::fmt::Debug for OnlineBuilder<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnlineBuilder")
            .field("images", &self.features.len())
            .field("edges", &self.edges.links.len())
            .field("track", &self.track)
            .field("next_seq", &self.next_seq)
            .field("pairs_verified", &self.pairs_verified)
            .finish()
    }
}

/// Where one track (one robot's sequence) is.
#[derive(Default)]
struct TrackState {
    /// The node of the track's latest frame (the node it became or matched).
    prev: Option<NodeId>,
    /// The track's latest frame, the reference of a match.
    last: LastFrame,
}

/// A track's latest frame: in memory, or still in the store.
#[derive(Default)]
enum LastFrame {
    /// No frame (or its features are lost: a map recorded before frames were).
    #[default]
    Unknown,
    /// Its features and camera.
    Kept(FeatureSet, AnyCamera),
    /// Recorded by another writer (or before this builder started): frame `seq`, whose
    /// features are those of `node` when it was added, else kept with the frame.
    Stored {
        seq: u64,
        node: NodeId,
        added: bool,
        camera: String,
        width: u32,
        height: u32,
    },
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

/// How many times in a row a frame may lose the race to other writers before
/// [`OnlineBuilder::push`] gives up with `Conflict`.
pub const MAX_CONFLICTS: usize = 1000;

/// One verified pair of the online builder.
#[derive(Clone)]
struct Scored {
    record: PairRecord,
    similarity: f64,
}

/// The verifications of one frame, kept across its attempts (their seeds do not depend on the
/// id the frame will get, so a frame that lost a race reuses them).
#[derive(Default)]
struct FrameCache {
    with_node: HashMap<NodeId, Scored>,
    reference: Option<f64>,
    stored: HashMap<(NodeId, NodeId), Scored>,
}

/// A frame's decision, before it is stored.
struct Decision {
    outcome: FrameOutcome,
    links: Vec<EdgeRecord>,
    parallax: Vec<f64>,
    report: Option<LoopReport>,
}

/// The seed of a frame's verifications: the build seed mixed with the frame's name (FNV-1a),
/// so that it does not depend on the id the frame gets, nor on who else writes the map.
pub fn frame_seed(seed: u64, name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    seed ^ h
}

impl<'s> OnlineBuilder<'s> {
    /// Starts (or continues) an online build into `store`, of the track `""` (one robot's map;
    /// see [`with_track`](Self::with_track) for a map several robots build). A new map stores
    /// `config`; an existing one must have been built online and its stored config is used.
    /// `training` feeds the index training when the store has none (e.g. the first frames of
    /// the sequence).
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
        Self::with_track(store, config, training, "")
    }

    /// [`new`](Self::new) for the frames of `track`: one robot of several that build one map at
    /// once, each with its own track name (see the module docs, "Many robots"). A resumed build
    /// goes on from the track's latest frame. The caller makes sure only one builder writes a
    /// track at a time (the server store's `lock_track`).
    ///
    /// Errors: as [`new`](Self::new).
    pub fn with_track(
        store: &'s mut dyn MapStore,
        config: &BuildConfig,
        training: &[&FeatureSet],
        track: &str,
    ) -> Result<OnlineBuilder<'s>> {
        let count = store.image_count()?;
        let stored_config = store.meta(CONFIG_KEY)?;
        let text = match stored_config {
            Some(text) => text,
            None if count > 0 => {
                return Err(Error::new(
                    ErrorKind::CorruptData,
                    format!("the map holds {count} images but has no build config"),
                ));
            }
            // A new map: this config, unless another builder starting at the same time stored
            // its own first.
            None => {
                let ours = BuildConfig {
                    online: true,
                    ..config.clone()
                };
                store.set_meta_if_absent(CONFIG_KEY, &ours.to_json())?
            }
        };
        let config = BuildConfig::from_json(&text)?;
        if !config.online {
            return Err(Error::invalid(
                "the map was built in batch; online additions need an online map",
            ));
        }
        let pipeline = config.pipeline()?;
        if pipeline.similarity.needs_sigma_global() && config.sigma_global.is_none() {
            return Err(Error::invalid(format!(
                "the similarity {:?} needs sigma_global, which an online build cannot estimate; \
                 set it in the config",
                pipeline.similarity.name()
            )));
        }
        // Maps recorded before frames were (schema < 3) have images without frames: those are
        // read as they are (no other writer can add to them); every other map is read frame by
        // frame, as another writer's frames are followed.
        let old = count > 0 && store.frames_from(0)?.is_empty();
        let mut features = Vec::new();
        let mut cameras = Vec::new();
        let mut edges = LinkSet::default();
        if old {
            let images = store.images()?;
            for im in &images {
                features.push(store.features(im.id)?);
            }
            cameras = cameras_of(&images)?;
            for e in store.edges()? {
                edges.insert(&e, 0.0);
            }
        }
        let index = {
            // A new map trains on `training`; a resumed one on its stored images (when the
            // index's training state is not stored itself).
            let loaded: Vec<FeatureSet>;
            let train: Vec<&FeatureSet> = if count == 0 {
                training.to_vec()
            } else if has_training_state(&config, store)? {
                Vec::new()
            } else if old {
                features.iter().collect()
            } else {
                loaded = store.features_of(&(0..count as NodeId).collect::<Vec<_>>())?;
                loaded.iter().collect()
            };
            prepare_index(&config, &train, store)?
        };
        fill(&*index, &features)?;
        let mut builder = OnlineBuilder {
            store,
            config,
            pipeline,
            index,
            features,
            cameras,
            edges,
            track: track.to_string(),
            tracks: HashMap::new(),
            next_seq: 0,
            own: Default::default(),
            pairs_verified: 0,
            loops: LoopReport::default(),
            conflicts: 0,
            followed: 0,
        };
        builder.sync()?;
        builder.followed = 0;
        Ok(builder)
    }

    /// The config in use (the stored one for a resumed map).
    pub fn config(&self) -> &BuildConfig {
        &self.config
    }

    /// The current node of this builder's track (its previous frame's node or the one it
    /// matched), if any.
    pub fn current(&self) -> Option<NodeId> {
        self.tracks.get(&self.track).and_then(|t| t.prev)
    }

    /// The track [`push`](Self::push) adds frames to.
    pub fn track(&self) -> &str {
        &self.track
    }

    /// Number of images in the map (as far as this builder has followed it).
    pub fn image_count(&self) -> usize {
        self.features.len()
    }

    /// Frames whose first decision lost the race to another writer's frame and were decided
    /// again (see the module docs, "Many robots").
    pub fn conflicts(&self) -> usize {
        self.conflicts
    }

    /// Nodes other writers added that this builder took into its index since it started.
    pub fn followed(&self) -> usize {
        self.followed
    }

    /// Takes in the frames other writers recorded since this builder last looked: their new
    /// nodes join the index, their links the loop constraints, their tracks move on. Called by
    /// [`push`](Self::push) before every decision; a process that only reads (a localizer beside
    /// the robots) may call it to follow the map. Returns the number of frames taken in.
    ///
    /// Errors: store errors; `CorruptData` when the store's frames and images disagree.
    pub fn sync(&mut self) -> Result<usize> {
        let mut frames = self.store.frames_from(self.next_seq)?;
        let Some(last_seq) = frames.last().map(|f| f.seq) else {
            return Ok(0);
        };
        // This builder's own frames are in memory already.
        frames.retain(|f| !self.own.remove(&f.name));
        self.next_seq = last_seq + 1;
        let first_new = self.features.len() as NodeId;
        let added = frames.iter().filter(|f| f.added).count();
        let records = if added > 0 {
            self.store.images_from(first_new)?
        } else {
            Vec::new()
        };
        let ids: Vec<NodeId> = frames.iter().filter(|f| f.added).map(|f| f.node).collect();
        let mut feature_sets = self.store.features_of(&ids)?.into_iter();
        let mut records = records.into_iter();
        for f in frames.iter().filter(|f| f.added) {
            let expected = self.features.len() as NodeId;
            let record = records.next();
            let Some(im) = record.filter(|im| im.id == expected && im.id == f.node) else {
                return Err(Error::new(
                    ErrorKind::CorruptData,
                    format!(
                        "frame {} `{}` added node {}, but the map's next image is not it \
                         (expected id {expected})",
                        f.seq, f.name, f.node
                    ),
                ));
            };
            if im.name != f.name {
                return Err(Error::new(
                    ErrorKind::CorruptData,
                    format!("frame {} `{}` added image `{}`", f.seq, f.name, im.name),
                ));
            }
            let Some(feats) = feature_sets.next() else {
                return Err(Error::new(
                    ErrorKind::CorruptData,
                    format!("the features of image {} are missing", im.id),
                ));
            };
            let camera = camera_for(&im.camera, im.width, im.height)?;
            self.index.insert(u64::from(im.id), &feats)?;
            self.features.push(feats);
            self.cameras.push(camera);
            self.followed += 1;
        }
        let pairs: Vec<(NodeId, NodeId)> = frames
            .iter()
            .flat_map(|f| f.parallax.iter().map(|&(a, b, _)| (a.min(b), a.max(b))))
            .collect();
        let stored: HashMap<(NodeId, NodeId), EdgeRecord> = self
            .store
            .edges_of(&pairs)?
            .into_iter()
            .map(|e| ((e.a, e.b), e))
            .collect();
        for f in &frames {
            // In the frame's own order, as its writer took them in.
            for &(a, b, p) in &f.parallax {
                let Some(e) = stored.get(&(a.min(b), a.max(b))) else {
                    return Err(Error::new(
                        ErrorKind::CorruptData,
                        format!(
                            "frame {} `{}` stored link ({a}, {b}), which is missing",
                            f.seq, f.name
                        ),
                    ));
                };
                self.edges.insert(e, p);
            }
            let state = self.tracks.entry(f.track.clone()).or_default();
            state.prev = Some(f.node);
            state.last = LastFrame::Stored {
                seq: f.seq,
                node: f.node,
                added: f.added,
                camera: f.camera.clone(),
                width: f.width,
                height: f.height,
            };
        }
        Ok(frames.len())
    }

    /// Processes the next frame of this builder's track (see the module docs): one store
    /// transaction at most.
    ///
    /// Errors: a frame without features, a non-finite keypoint, a camera spec that does not fit
    /// the frame (`InvalidParameter` / `NonFinite`); a duplicate name (from the store); index,
    /// matcher, verifier and similarity errors; store errors; `Conflict` after
    /// [`MAX_CONFLICTS`] lost races in a row. A failed frame changes nothing.
    pub fn push(&mut self, frame: &Extracted) -> Result<FrameOutcome> {
        let track = self.track.clone();
        self.push_as(&track, frame)
    }

    /// [`push`](Self::push) for the frame of another track: one builder replaying the frames of
    /// several robots in the order a shared map recorded them builds the same map (see the
    /// module docs). Errors: as [`push`](Self::push).
    pub fn push_as(&mut self, track: &str, frame: &Extracted) -> Result<FrameOutcome> {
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
        let mut cache = FrameCache::default();
        let mut lost = 0;
        loop {
            self.sync()?;
            self.load_last(track)?;
            let decision = self.decide(track, frame, &camera, &mut cache)?;
            match self.commit(track, frame, &camera, decision) {
                Err(e) if e.kind() == ErrorKind::Conflict && lost < MAX_CONFLICTS => {
                    lost += 1;
                    self.conflicts += 1;
                }
                other => return other,
            }
        }
    }

    /// Reads the latest frame of `track` from the store when it is not in memory.
    fn load_last(&mut self, track: &str) -> Result<()> {
        let Some(state) = self.tracks.get_mut(track) else {
            return Ok(());
        };
        let LastFrame::Stored {
            seq,
            node,
            added,
            ref camera,
            width,
            height,
        } = state.last
        else {
            return Ok(());
        };
        let kept = if added {
            self.features.get(node as usize).cloned()
        } else {
            self.store.frame_features(seq)?
        };
        state.last = match kept {
            Some(f) => LastFrame::Kept(f, camera_for(camera, width, height)?),
            None => LastFrame::Unknown,
        };
        Ok(())
    }

    /// The decision for `frame` of `track` on the map as this builder knows it.
    fn decide(
        &mut self,
        track: &str,
        frame: &Extracted,
        camera: &AnyCamera,
        cache: &mut FrameCache,
    ) -> Result<Decision> {
        let new_id = self.features.len() as NodeId;
        let prev = self.tracks.get(track).and_then(|t| t.prev);
        if new_id == 0 {
            return Ok(Decision {
                outcome: FrameOutcome::Added {
                    id: 0,
                    linked_to: None,
                    also_linked_to: Vec::new(),
                },
                links: Vec::new(),
                parallax: Vec::new(),
                report: None,
            });
        }
        let seed = frame_seed(self.config.seed, &frame.name);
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
        let todo: Vec<NodeId> = shortlist
            .iter()
            .copied()
            .filter(|n| !cache.with_node.contains_key(n))
            .collect();
        let ctx = self.ctx();
        let fresh: Vec<Result<(NodeId, Scored)>> = todo
            .par_iter()
            .map(|&node| {
                Ok((
                    node,
                    ctx.verify_with_frame(node, new_id, seed, &frame_input)?,
                ))
            })
            .collect();
        for r in fresh {
            let (n, s) = r?;
            cache.with_node.insert(n, s);
            self.pairs_verified += 1;
        }
        let scored: Vec<(NodeId, Scored)> = shortlist
            .iter()
            .filter_map(|n| cache.with_node.get(n).map(|s| (*n, s.clone())))
            .collect();
        // The reference: how much this frame shares with the previous frame of the sequence.
        let last = self.tracks.get(track).and_then(|t| match &t.last {
            LastFrame::Kept(f, c) => Some((f, c)),
            _ => None,
        });
        let reference = match last {
            Some((f, c)) if self.config.match_similarity.is_none() => match cache.reference {
                Some(r) => Some(r),
                None => {
                    self.pairs_verified += 1;
                    let last = ImageInput::with_camera(f, c.as_dyn());
                    let (_, s) = self.pipeline.score_pair(
                        (new_id as usize, &last),
                        (new_id as usize, &frame_input),
                        &self.config.match_params(),
                        self.config.sigma_global,
                        pair_seed(seed ^ PREVIOUS_FRAME_SEED, usize::MAX, usize::MAX),
                    )?;
                    cache.reference = Some(s);
                    Some(s)
                }
            },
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
            let linked_from = match prev {
                Some(p) if p != matched => {
                    let (a, b) = (p.min(matched), p.max(matched));
                    if !self.edges.contains(a, b) {
                        let link = match cache.stored.get(&(a, b)) {
                            Some(l) => l.clone(),
                            None => {
                                let l = self.ctx().verify_stored(a, b)?;
                                self.pairs_verified += 1;
                                cache.stored.insert((a, b), l.clone());
                                l
                            }
                        };
                        links.push(edge_record(a, b, &link));
                        parallax.push(parallax_of(&link));
                        report = Some(self.edges.judge(&mut links, &parallax));
                    }
                    Some(p)
                }
                _ => None,
            };
            return Ok(Decision {
                outcome: FrameOutcome::Matched {
                    node: matched,
                    similarity,
                    linked_from,
                },
                links,
                parallax,
                report,
            });
        }
        let mut links = Vec::new();
        let mut parallax = Vec::new();
        if let Some(p) = prev {
            let link = match scored.iter().find(|(n, _)| *n == p) {
                Some((_, s)) => s.clone(),
                None => match cache.with_node.get(&p) {
                    Some(s) => s.clone(),
                    None => {
                        self.pairs_verified += 1;
                        let s = self
                            .ctx()
                            .verify_with_frame(p, new_id, seed, &frame_input)?;
                        cache.with_node.insert(p, s.clone());
                        s
                    }
                },
            };
            links.push(edge_record(p, new_id, &link));
            parallax.push(parallax_of(&link));
        }
        let mut also: Vec<NodeId> = scored
            .iter()
            .filter(|(n, s)| Some(*n) != prev && s.similarity > 0.0)
            .map(|(n, _)| *n)
            .collect();
        also.sort_unstable();
        for n in &also {
            if let Some((_, s)) = scored.iter().find(|(m, _)| m == n) {
                links.push(edge_record(*n, new_id, s));
                parallax.push(parallax_of(s));
            }
        }
        let report = self.edges.judge(&mut links, &parallax);
        Ok(Decision {
            outcome: FrameOutcome::Added {
                id: new_id,
                linked_to: prev,
                also_linked_to: also,
            },
            links,
            parallax,
            report: Some(report),
        })
    }

    /// Stores a decision (one transaction, refused with `Conflict` when another writer stored a
    /// node or a link since this builder's last look) and takes it into memory.
    fn commit(
        &mut self,
        track: &str,
        frame: &Extracted,
        camera: &AnyCamera,
        decision: Decision,
    ) -> Result<FrameOutcome> {
        let Decision {
            outcome,
            links,
            parallax,
            report,
        } = decision;
        let with_parallax: Vec<(NodeId, NodeId, f64)> = links
            .iter()
            .zip(&parallax)
            .map(|(l, &p)| (l.a, l.b, p))
            .collect();
        let (node, added) = match &outcome {
            FrameOutcome::Added { id, .. } => (*id, true),
            FrameOutcome::Matched { node, .. } => (*node, false),
        };
        let image = NewImage {
            name: &frame.name,
            camera: &frame.camera,
            width: frame.width,
            height: frame.height,
            features: &frame.features,
        };
        let record = NewFrame {
            name: &frame.name,
            node,
            camera: &frame.camera,
            width: frame.width,
            height: frame.height,
            features: (!added).then_some(&frame.features),
            parallax: &with_parallax,
            track,
            expected_seq: Some(self.next_seq),
        };
        let id = self
            .store
            .add_frame(&record, added.then_some(&image), &links)?;
        if id != node {
            return Err(Error::new(
                ErrorKind::CorruptData,
                format!(
                    "the store gave frame `{}` node {id}, expected {node}",
                    frame.name
                ),
            ));
        }
        self.own.insert(frame.name.clone());
        for (l, &p) in links.iter().zip(&parallax) {
            self.edges.insert(l, p);
        }
        if added {
            self.index.insert(u64::from(id), &frame.features)?;
            self.features.push(frame.features.clone());
            self.cameras.push(camera.clone());
        }
        if let Some(r) = report {
            self.loops.add(r);
        }
        let state = self.tracks.entry(track.to_string()).or_default();
        state.prev = Some(node);
        state.last = LastFrame::Kept(frame.features.clone(), camera.clone());
        Ok(outcome)
    }

    /// What the loop constraints did to this builder's new links so far (see the module docs).
    pub fn loop_report(&self) -> &LoopReport {
        &self.loops
    }

    /// Image pairs verified so far.
    pub fn pairs_verified(&self) -> usize {
        self.pairs_verified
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
    /// Verifies stored node `node` (image `a`) against the frame (image `b`, id `frame_id`), with
    /// the frame's seed `seed` ([`frame_seed`]).
    fn verify_with_frame(
        &self,
        node: NodeId,
        frame_id: NodeId,
        seed: u64,
        frame: &ImageInput<'_>,
    ) -> Result<Scored> {
        let (Some(f), Some(c)) = (
            self.features.get(node as usize),
            self.cameras.get(node as usize),
        ) else {
            return Err(Error::invalid(format!("node {node} outside the map")));
        };
        let stored = ImageInput::with_camera(f, c.as_dyn());
        self.score(
            node as usize,
            &stored,
            frame_id as usize,
            frame,
            pair_seed(seed, node as usize, usize::MAX),
        )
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
        self.score(
            a as usize,
            &ia,
            b as usize,
            &ib,
            pair_seed(self.config.seed, a as usize, b as usize),
        )
    }

    fn score(
        &self,
        a: usize,
        ia: &ImageInput<'_>,
        b: usize,
        ib: &ImageInput<'_>,
        seed: u64,
    ) -> Result<Scored> {
        let (record, similarity) = self.pipeline.score_pair(
            (a, ia),
            (b, ib),
            &self.config.match_params(),
            self.config.sigma_global,
            seed,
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
