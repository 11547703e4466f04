//! The image-collections paper's online builder: per frame, query the index, verify the top
//! candidates, link on a match (loop closure) or add the frame as a new node.
//!
//! Method (the image-collections paper): for each new frame, the index proposes the top
//! `config.candidates` map images (all images for 0); each is matched and verified (in parallel;
//! the map image is image `a` of [`evaluate_pair`](topomap_graph::build::evaluate_pair), the frame image `b` under the id it would get,
//! seed [`pair_seed`]`(config.seed, node, id)`), and scored with the map's similarity. The best
//! `S > 0` (ties to the lower id) is a **match** (with [`BuildConfig::match_similarity`] set, the
//! best `S ≥` that threshold): only a link from the previous frame's node to
//! the matched node is stored (its own verification gives `S` and the pose; `S = 0` makes it an
//! [`EdgeKind::Sequence`] link; nothing is stored when the previous node is the matched one) —
//! a loop closure — and the matched node becomes the current node. Otherwise the frame is
//! **added** as a new node together with its link to the previous node, in the same
//! transaction ([`MapStore::add_image`]). The index is updated in memory after each commit.
//!
//! Crash safety: every frame is one store call, so a killed process loses at most the frame in
//! flight. A resumed build (an existing online map) starts without a previous node.

use std::collections::HashSet;
use std::sync::Arc;

use rayon::prelude::*;
use serde::Serialize;
use topomap_geometry::camera::AnyCamera;
use topomap_graph::build::{ImageInput, PairRecord, pair_seed};
use topomap_traits::{Error, ErrorKind, FeatureSet, ImageIndex, Result};

use crate::build::Extracted;
use crate::config::{BuildConfig, CONFIG_KEY, Pipeline};
use crate::index::{fill, prepare_index};
use crate::map::{camera_for, cameras_of};
use crate::store::{EdgeKind, EdgeRecord, MapStore, NewImage, NodeId};

/// What happened to one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum FrameOutcome {
    /// The frame became node `id`, linked to the previous frame's node (if any).
    Added {
        /// The new node.
        id: NodeId,
        /// The previous frame's node it was linked to.
        linked_to: Option<NodeId>,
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
    edges: HashSet<(NodeId, NodeId)>,
    prev: Option<NodeId>,
    pairs_verified: usize,
}

impl std::fmt::Debug for OnlineBuilder<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnlineBuilder")
            .field("images", &self.features.len())
            .field("edges", &self.edges.len())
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

/// One verified pair of the online builder.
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
    /// assert_eq!(outcomes[0], FrameOutcome::Added { id: 0, linked_to: None });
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
        let edges = store.edges()?.iter().map(|e| (e.a, e.b)).collect();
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
        Ok(OnlineBuilder {
            store,
            config,
            pipeline,
            index,
            features,
            cameras,
            edges,
            prev: None,
            pairs_verified: 0,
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
            let id = self.store.add_image(&new, &[])?;
            self.commit_image(id, frame, camera)?;
            self.prev = Some(id);
            return Ok(FrameOutcome::Added {
                id,
                linked_to: None,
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
        let threshold = self.config.match_similarity;
        let best = scored
            .iter()
            .filter(|(_, s)| s.similarity > 0.0 && threshold.is_none_or(|t| s.similarity >= t))
            .min_by(|(na, a), (nb, b)| b.similarity.total_cmp(&a.similarity).then(na.cmp(nb)));
        if let Some(&(matched, ref s)) = best {
            let similarity = s.similarity;
            let linked_from = match self.prev {
                Some(p) if p != matched => {
                    let (a, b) = (p.min(matched), p.max(matched));
                    if !self.edges.contains(&(a, b)) {
                        let link = self.ctx().verify_stored(a, b)?;
                        self.pairs_verified += 1;
                        let rec = edge_record(a, b, &link);
                        self.store.put_edges(std::slice::from_ref(&rec))?;
                        self.edges.insert((a, b));
                    }
                    Some(p)
                }
                _ => None,
            };
            self.prev = Some(matched);
            return Ok(FrameOutcome::Matched {
                node: matched,
                similarity,
                linked_from,
            });
        }
        let mut links = Vec::new();
        if let Some(p) = self.prev {
            let link = match scored.into_iter().find(|(n, _)| *n == p) {
                Some((_, s)) => s,
                None => {
                    self.pairs_verified += 1;
                    self.ctx().verify_with_frame(p, new_id, &frame_input)?
                }
            };
            links.push(edge_record(p, new_id, &link));
        }
        let id = self.store.add_image(&new, &links)?;
        if id != new_id {
            return Err(Error::new(
                ErrorKind::CorruptData,
                format!("the store gave the new image id {id}, expected {new_id}"),
            ));
        }
        self.commit_image(id, frame, camera)?;
        if let Some(p) = self.prev {
            self.edges.insert((p, id));
        }
        let linked_to = self.prev;
        self.prev = Some(id);
        Ok(FrameOutcome::Added { id, linked_to })
    }

    /// Image pairs verified so far.
    pub fn pairs_verified(&self) -> usize {
        self.pairs_verified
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
