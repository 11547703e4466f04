//! The appearance graph: candidate pairs, matching, verification and similarity.
//!
//! A node per image, an edge where two images can be related by two-view geometry (the seed papers'
//! pipeline). [`build_appearance_graph`] runs three stages:
//!
//! 1. **Candidate pairs** ([`CandidatePairs`]): all `n(n−1)/2` pairs, the top-`k` of an
//!    [`ImageIndex`] shortlist per image (symmetrized: `{i, j}` is a candidate when either image
//!    shortlists the other), or an explicit list.
//! 2. **Evaluation** ([`evaluate_pair`], in parallel with rayon): ratio-test matching of image `a`'s
//!    descriptors (query) against image `b`'s (train) with any [`Matcher`], then, when there are at
//!    least [`Verifier::min_correspondences`] tentative matches, robust verification with any
//!    [`Verifier`] on pixels or on bearings (bearings need a camera per image). Every pair gets its
//!    own seed, a hash of `(seed, a, b)`, so the result does not depend on the thread count or on the
//!    order of the candidate list.
//! 3. **Scoring** ([`score_pairs`]): σ_global (median absolute deviation of all inlier residuals of
//!    the collection, [`topomap_robust::sigma::sigma_global`]) when the [`Similarity`] needs it, then
//!    the similarity of every pair; pairs with `S > 0` become edges.
//!
//! **Conventions.** Node `i` of the graph is image `i` of the input (node weight = `i`). A pair is
//! always stored with `a < b`; its matches are `(feature of a, feature of b)` and its model and
//! relative pose map image `a`'s camera frame to image `b`'s (`x_b = R x_a + t`, the convention of
//! [`RelativePose`]); [`PairEdge::pose_from`] gives the pose seen from either end. Residuals and
//! σ_global are in pixels.
//!
//! The [`PairRecord`]s of every evaluated pair are kept in the [`AppearanceGraph`], so the graph can
//! be re-scored with another measure without matching again ([`AppearanceGraph::rescore`]) — e.g.
//! the appearance-only measure next to a geometric one, to show perceptual aliasing.
//!
//! ```
//! use topomap_brute::BruteForce;
//! use topomap_conformance::descriptors::uniform;
//! use topomap_graph::build::{build_appearance_graph, BuildParams, ImageInput};
//! use topomap_graph::similarity::InlierCount;
//! use topomap_traits::{FeatureSet, Keypoint};
//!
//! // Two "images" that see the same 60 points, shifted by 5 px, and a third that sees other ones.
//! let kp = |x: f32, y: f32| Keypoint { x, y, scale: 2.0, orientation: 0.0, response: 1.0, octave: 0 };
//! let pts: Vec<(f32, f32)> = (0..60).map(|i| ((i * 37 % 300) as f32, (i * 91 % 200) as f32)).collect();
//! let d = uniform(120, 1);
//! let a = FeatureSet::new(pts.iter().map(|&(x, y)| kp(x, y)).collect(), d[..60].to_vec()).unwrap();
//! let b = FeatureSet::new(pts.iter().map(|&(x, y)| kp(x + 5.0, y)).collect(), d[..60].to_vec()).unwrap();
//! let c = FeatureSet::new(pts.iter().map(|&(x, y)| kp(x, y)).collect(), d[60..].to_vec()).unwrap();
//! let images = [ImageInput::new(&a), ImageInput::new(&b), ImageInput::new(&c)];
//! let verifier = topomap_robust::verifier_by_name("homography").unwrap();
//! let g = build_appearance_graph(&images, &BruteForce::default(), &*verifier,
//!                                &InlierCount::default(), &BuildParams::default()).unwrap();
//! assert_eq!(g.graph.edge_count(), 1); // only a–b
//! let e = g.graph.edge_weight(g.graph.find_edge(0.into(), 1.into()).unwrap()).unwrap();
//! assert_eq!(e.inliers, 60);
//! ```

use crate::loops::{LoopReport, check_poses};
use nalgebra::{Point2, Unit};
use petgraph::graph::{NodeIndex, UnGraph};
use petgraph::visit::EdgeRef;
use rayon::prelude::*;
use topomap_traits::{
    CameraModel, Correspondences, Descriptor, Error, ErrorKind, FeatureSet, HasErrorKind,
    ImageIndex, MatchParams, Matcher, Outcome, PairEvidence, RelativePose, Result, Sift,
    Similarity, Space, TwoViewModel, Verification, Verifier,
};

/// One image of the collection: its features and, for verifiers on bearings, its camera.
#[derive(Clone, Copy)]
pub struct ImageInput<'a, D: Descriptor = Sift> {
    /// The image's features (keypoints in pixels).
    pub features: &'a FeatureSet<D>,
    /// The image's camera; required when the verifier reads bearings.
    pub camera: Option<&'a dyn CameraModel>,
}

impl<'a, D: Descriptor> ImageInput<'a, D> {
    /// An image without a camera (pixel verifiers only).
    pub fn new(features: &'a FeatureSet<D>) -> Self {
        ImageInput {
            features,
            camera: None,
        }
    }

    /// An image with its camera.
    pub fn with_camera(features: &'a FeatureSet<D>, camera: &'a dyn CameraModel) -> Self {
        ImageInput {
            features,
            camera: Some(camera),
        }
    }
}

impl<D: Descriptor> std::fmt::Debug for ImageInput<'_, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ImageInput")
            .field("features", &self.features.len())
            .field("camera", &self.camera.map(|c| c.name().to_string()))
            .finish()
    }
}

/// Which image pairs are matched and verified.
#[derive(Clone, Copy)]
pub enum CandidatePairs<'a, D: Descriptor = Sift> {
    /// Every pair: `n(n−1)/2` evaluations.
    All,
    /// For every image, the `k` best other images of `index`
    /// ([`ImageIndex::query_excluding`] the image itself), which must hold image `i` under
    /// [`ImageId`](topomap_traits::ImageId) `i` for every input image (see [`fill_index`]).
    /// The candidate set is symmetrized.
    Shortlist {
        /// The index to query.
        index: &'a dyn ImageIndex<D>,
        /// Shortlist length per image (not counting the image itself).
        k: usize,
    },
    /// Exactly these pairs (in any order and orientation; duplicates and self pairs are dropped).
    Given(&'a [(usize, usize)]),
}

impl<D: Descriptor> std::fmt::Debug for CandidatePairs<'_, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CandidatePairs::All => write!(f, "All"),
            CandidatePairs::Shortlist { index, k } => {
                write!(f, "Shortlist {{ index: {:?}, k: {k} }}", index.name())
            }
            CandidatePairs::Given(p) => write!(f, "Given({} pairs)", p.len()),
        }
    }
}

/// Parameters of [`build_appearance_graph`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuildParams {
    /// Ratio test (and optional mutual check) of the descriptor matching.
    pub matching: MatchParams,
    /// Base seed of the verifications; pair `(a, b)` uses [`pair_seed`]`(seed, a, b)`.
    pub seed: u64,
    /// σ_global in pixels to use instead of estimating it from the collection (`None`: estimate,
    /// when the similarity needs it).
    pub sigma_global: Option<f64>,
    /// Skip the verification of pairs whose match counts rule out an edge under the build's
    /// similarity ([`Similarity::may_link`] is `false`; e.g. fewer than 20 tentative matches for
    /// the inlier count), and let the verifier stop early on pairs without a model of
    /// [`Similarity::min_inliers`] inliers ([`Verifier::verify_at_least`]). Skipped pairs have
    /// no verification and cut-short ones may have fewer inliers than a full verification, so
    /// [`AppearanceGraph::rescore`] with a looser measure can miss edges (build with `false` to
    /// compare measures). Default `true`.
    pub skip_hopeless: bool,
}

impl Default for BuildParams {
    /// Lowe's ratio 0.8, no mutual check, seed 0, σ_global estimated, hopeless pairs skipped.
    fn default() -> Self {
        BuildParams {
            matching: MatchParams::default(),
            seed: 0,
            sigma_global: None,
            skip_hopeless: true,
        }
    }
}

/// Everything learnt about one evaluated image pair (`a < b`).
#[derive(Debug, Clone, PartialEq)]
pub struct PairRecord {
    /// The lower image index.
    pub a: u32,
    /// The higher image index.
    pub b: u32,
    /// Number of features of image `a`.
    pub features_a: u32,
    /// Number of features of image `b`.
    pub features_b: u32,
    /// Tentative (ratio-test) matches `(feature of a, feature of b)`, in `a`'s feature order.
    pub matches: Vec<(u32, u32)>,
    /// The verification of the matches; `None` when there were fewer than the verifier's minimum.
    pub verification: Option<Verification>,
}

impl PairRecord {
    /// The evidence a [`Similarity`] reads, with the given σ_global.
    pub fn evidence(&self, sigma_global: Option<f64>) -> PairEvidence<'_> {
        PairEvidence {
            features_a: self.features_a as usize,
            features_b: self.features_b as usize,
            tentative: self.matches.len(),
            verification: self.verification.as_ref(),
            sigma_global,
        }
    }

    /// Number of verified inliers (0 without a verification).
    pub fn n_inliers(&self) -> usize {
        self.verification
            .as_ref()
            .map_or(0, Verification::n_inliers)
    }

    /// The inlier matches `(feature of a, feature of b)` (empty without a verification).
    pub fn inlier_matches(&self) -> Vec<(u32, u32)> {
        match &self.verification {
            Some(v) => self
                .matches
                .iter()
                .zip(&v.inliers)
                .filter(|(_, inl)| **inl)
                .map(|(m, _)| *m)
                .collect(),
            None => Vec::new(),
        }
    }
}

/// The weight of an appearance-graph edge.
#[derive(Debug, Clone, PartialEq)]
pub struct PairEdge {
    /// The similarity `S > 0` of the pair.
    pub similarity: f64,
    /// Number of tentative matches.
    pub tentative: u32,
    /// Number of verified inliers.
    pub inliers: u32,
    /// How the verification ended (`None`: not verified, e.g. for the appearance-only measure).
    pub outcome: Option<Outcome>,
    /// The verified model, mapping the lower image index to the higher (`None` without one).
    pub model: Option<TwoViewModel>,
    /// Index into [`AppearanceGraph::records`] of the pair's record.
    pub record: usize,
    /// The verification's [`Verification::parallax`] (pixels): how well the support determines
    /// the translation.
    pub parallax: Option<f64>,
}

impl PairEdge {
    /// The relative pose from the lower-index image to the higher, when the verifier gave one.
    pub fn pose(&self) -> Option<RelativePose> {
        self.model.as_ref().and_then(|m| m.pose)
    }

    /// The relative pose from image `from` to the other end of the edge: the stored pose when
    /// `from` is the lower index of the pair (`from_is_lower`), its inverse otherwise.
    pub fn pose_from(&self, from_is_lower: bool) -> Option<RelativePose> {
        let p = self.pose()?;
        Some(if from_is_lower { p } else { invert_pose(&p) })
    }
}

/// The inverse of a relative pose (B to A): `R' = Rᵀ`, `t' = −Rᵀ t` (unit length is kept).
pub fn invert_pose(p: &RelativePose) -> RelativePose {
    let r = p.rotation.inverse();
    RelativePose {
        rotation: r,
        translation: Unit::new_normalize(-(r * p.translation.into_inner())),
    }
}

/// An appearance graph with the records it was built from.
#[derive(Debug, Clone)]
pub struct AppearanceGraph {
    /// Node `i` is image `i` (weight `i`); an edge per pair with `S > 0`.
    pub graph: UnGraph<u32, PairEdge>,
    /// Every evaluated pair, sorted by `(a, b)`.
    pub records: Vec<PairRecord>,
    /// The σ_global used for scoring (pixels), if the similarity needed one.
    pub sigma_global: Option<f64>,
    /// Name of the similarity measure of the edges.
    pub similarity: String,
    /// The poses the loop constraints of the graph reversed or withdrew ([`crate::loops`]).
    pub loops: LoopReport,
}

impl AppearanceGraph {
    /// The same records scored with another measure (σ_global is re-estimated from the records when
    /// the measure needs it and `sigma_global` is `None`). A measure that
    /// [needs the structure test](Similarity::needs_structure) links nothing on records verified
    /// without it (their off-plane significance is `None`).
    ///
    /// Errors: as [`score_pairs`].
    pub fn rescore(
        &self,
        similarity: &dyn Similarity,
        sigma_global: Option<f64>,
    ) -> Result<AppearanceGraph> {
        score_pairs(
            self.graph.node_count(),
            self.records.clone(),
            similarity,
            sigma_global,
        )
    }

    /// The graph with the similarity as the only edge weight (what reducers, clusterers and planners
    /// read).
    pub fn similarity_graph(&self) -> UnGraph<u32, f64> {
        self.graph.map(|_, &n| n, |_, e| e.similarity)
    }

    /// The similarity graph of the edges a robot can drive along: those whose verification ended
    /// [`Outcome::Verified`] with a relative pose. Edges without a pose (a pure rotation, a planar
    /// scene, an appearance-only measure) stay out: no heading leads along them, and a pure
    /// rotation between distant images is a symmetric look-alike (a corridor whose two walls are
    /// alike seen from opposite sides), not a place. Node `i` is still image `i`.
    pub fn posed_similarity_graph(&self) -> UnGraph<u32, f64> {
        self.graph.filter_map(
            |_, &n| Some(n),
            |_, e| {
                (e.outcome == Some(Outcome::Verified) && e.pose().is_some()).then_some(e.similarity)
            },
        )
    }

    /// The record of the pair `{i, j}`, if it was evaluated.
    pub fn record(&self, i: usize, j: usize) -> Option<&PairRecord> {
        let (a, b) = (i.min(j) as u32, i.max(j) as u32);
        self.records
            .binary_search_by(|r| (r.a, r.b).cmp(&(a, b)))
            .ok()
            .and_then(|k| self.records.get(k))
    }
}

/// The seed of pair `(a, b)` (order-free): SplitMix64 of the base seed and the pair.
pub fn pair_seed(seed: u64, a: usize, b: usize) -> u64 {
    let (a, b) = (a.min(b) as u64, a.max(b) as u64);
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Inserts image `i` of `images` into `index` under id `i` (for [`CandidatePairs::Shortlist`]).
///
/// Errors: those of [`ImageIndex::insert`] (e.g. an id already present).
pub fn fill_index<D: Descriptor>(
    index: &dyn ImageIndex<D>,
    images: &[ImageInput<'_, D>],
) -> Result<()> {
    for (i, im) in images.iter().enumerate() {
        index.insert(i as u64, im.features)?;
    }
    Ok(())
}

/// The candidate pairs `(a, b)`, `a < b`, sorted and deduplicated.
///
/// Errors: a shortlist index whose size differs from `n`, or that returns an id `≥ n`; a given pair
/// with an index `≥ n` ([`ErrorKind::InvalidParameter`]); index query errors.
pub fn candidate_pairs<D: Descriptor>(
    images: &[ImageInput<'_, D>],
    candidates: &CandidatePairs<'_, D>,
) -> Result<Vec<(u32, u32)>> {
    let n = images.len();
    let mut pairs: Vec<(u32, u32)> = match candidates {
        CandidatePairs::All => {
            let mut p = Vec::with_capacity(n * n.saturating_sub(1) / 2);
            for a in 0..n {
                for b in a + 1..n {
                    p.push((a as u32, b as u32));
                }
            }
            p
        }
        CandidatePairs::Given(list) => {
            let mut p = Vec::with_capacity(list.len());
            for &(i, j) in list.iter() {
                if i >= n || j >= n {
                    return Err(Error::invalid(format!(
                        "candidate pair ({i}, {j}) names an image outside 0..{n}"
                    )));
                }
                if i != j {
                    p.push((i.min(j) as u32, i.max(j) as u32));
                }
            }
            p
        }
        CandidatePairs::Shortlist { index, k } => {
            if index.len() != n {
                return Err(Error::invalid(format!(
                    "shortlist index {:?} holds {} images, the collection has {n} (use fill_index)",
                    index.name(),
                    index.len()
                )));
            }
            let lists: Vec<Result<Vec<u64>>> = images
                .par_iter()
                .enumerate()
                .map(|(i, im)| {
                    Ok(index
                        .query_excluding(im.features, *k, i as u64)?
                        .into_iter()
                        .map(|c| c.image)
                        .collect())
                })
                .collect();
            let mut p = Vec::with_capacity(n * k);
            for (i, list) in lists.into_iter().enumerate() {
                let mut taken = 0;
                for id in list? {
                    if id >= n as u64 {
                        return Err(Error::invalid(format!(
                            "shortlist index {:?} returned image id {id}, outside 0..{n}",
                            index.name()
                        )));
                    }
                    let j = id as usize;
                    if j != i && taken < *k {
                        taken += 1;
                        p.push((i.min(j) as u32, i.max(j) as u32));
                    }
                }
            }
            p
        }
    };
    pairs.sort_unstable();
    pairs.dedup();
    Ok(pairs)
}

/// Pairs that close a triangle of the graph: for every image `i`, up to `per_image` images `j`
/// two links away (`i – m – j`) whose pair is not in `evaluated` (sorted `(a, b)`, `a < b`),
/// ranked by the number of common neighbours `m`, then by the larger of
/// `min(S(i, m), S(m, j))` over them, then by index. Sorted `(a, b)`, `a < b`, deduplicated.
///
/// A shortlist misses pairs that see one place from far apart viewpoints (the words they share are
/// few against those of look-alike images); their common neighbours, verified, point at them.
/// Verifying those pairs is the image-collections paper's densification step (its match graph
/// grows by the neighbours of verified neighbours).
pub fn transitive_pairs(
    graph: &UnGraph<u32, f64>,
    evaluated: &[(u32, u32)],
    per_image: usize,
) -> Vec<(u32, u32)> {
    use std::collections::BTreeMap;
    if per_image == 0 {
        return Vec::new();
    }
    let n = graph.node_count();
    let mut out: Vec<(u32, u32)> = (0..n)
        .into_par_iter()
        .flat_map_iter(|i| {
            let ni = NodeIndex::new(i);
            // j → (common neighbours, best min-similarity along i – m – j)
            let mut two_hop: BTreeMap<usize, (usize, f64)> = BTreeMap::new();
            for e in graph.edges(ni) {
                let m = if e.source() == ni {
                    e.target()
                } else {
                    e.source()
                };
                let s_im = *e.weight();
                for f in graph.edges(m) {
                    let j = if f.source() == m {
                        f.target()
                    } else {
                        f.source()
                    };
                    if j == ni || j == m {
                        continue;
                    }
                    let key = (i.min(j.index()) as u32, i.max(j.index()) as u32);
                    if evaluated.binary_search(&key).is_ok() {
                        continue;
                    }
                    let entry = two_hop.entry(j.index()).or_insert((0, 0.0));
                    entry.0 += 1;
                    entry.1 = entry.1.max(s_im.min(*f.weight()));
                }
            }
            let mut ranked: Vec<(usize, (usize, f64))> = two_hop.into_iter().collect();
            ranked.sort_by(|x, y| {
                y.1.0
                    .cmp(&x.1.0)
                    .then(y.1.1.total_cmp(&x.1.1))
                    .then(x.0.cmp(&y.0))
            });
            ranked
                .into_iter()
                .take(per_image)
                .map(move |(j, _)| (i.min(j) as u32, i.max(j) as u32))
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// Checks that every keypoint is finite and, for a bearing verifier, that every image has a camera.
fn check_images<D: Descriptor>(images: &[ImageInput<'_, D>], space: Space) -> Result<()> {
    for (i, im) in images.iter().enumerate() {
        im.features.check_finite(&format!("image {i}"))?;
        if space == Space::Bearings && im.camera.is_none() {
            return Err(Error::invalid(format!(
                "image {i} has no camera, and the verifier works on bearings"
            )));
        }
    }
    Ok(())
}

/// Matches image `a` (query) against image `b` (train) and verifies the matches.
///
/// Fewer tentative matches than [`Verifier::min_correspondences`] give a record without a
/// verification (not an error), and so do pairs for which `gate` (when given) says no
/// verification could link them ([`Similarity::may_link`]); otherwise the verification runs with
/// [`Verifier::verify_at_least`] the gate's [`Similarity::min_inliers`] (0 without a gate). `seed`
/// is used as is (the builder passes [`pair_seed`]).
///
/// Errors: matcher errors; a camera that cannot turn a keypoint into a bearing; verifier errors
/// other than too few samples. Messages name the pair.
pub fn evaluate_pair<D: Descriptor>(
    a: (usize, &ImageInput<'_, D>),
    b: (usize, &ImageInput<'_, D>),
    matcher: &dyn Matcher<D>,
    verifier: &dyn Verifier,
    matching: &MatchParams,
    gate: Option<&dyn Similarity>,
    seed: u64,
) -> Result<PairRecord> {
    let ((ia, ima), (ib, imb)) = (a, b);
    let name = |e: Error| Error::new(e.kind(), format!("pair ({ia}, {ib}): {}", e.message()));
    let found = matcher
        .match_descriptors(
            ima.features.descriptors(),
            imb.features.descriptors(),
            matching,
        )
        .map_err(name)?;
    let matches: Vec<(u32, u32)> = found.iter().map(|m| (m.query, m.train)).collect();
    let mut record = PairRecord {
        a: ia as u32,
        b: ib as u32,
        features_a: ima.features.len() as u32,
        features_b: imb.features.len() as u32,
        matches,
        verification: None,
    };
    if record.matches.len() < verifier.min_correspondences()
        || gate.is_some_and(|g| !g.may_link(&record.evidence(None)))
    {
        return Ok(record);
    }
    let (ka, kb) = (ima.features.keypoints(), imb.features.keypoints());
    let mut pa = Vec::with_capacity(record.matches.len());
    let mut pb = Vec::with_capacity(record.matches.len());
    for &(q, t) in &record.matches {
        let (Some(p), Some(r)) = (ka.get(q as usize), kb.get(t as usize)) else {
            return Err(Error::new(
                ErrorKind::InvalidParameter,
                format!(
                    "pair ({ia}, {ib}): matcher returned match ({q}, {t}) outside the feature sets"
                ),
            ));
        };
        pa.push(Point2::new(p.x as f64, p.y as f64));
        pb.push(Point2::new(r.x as f64, r.y as f64));
    }
    let data = match (verifier.space(), ima.camera, imb.camera) {
        (Space::Bearings, Some(ca), Some(cb)) => Correspondences::from_cameras(ca, cb, pa, pb),
        (Space::Bearings, _, _) => Err(Error::invalid(
            "the verifier works on bearings and an image has no camera",
        )),
        (Space::Pixels, _, _) => Correspondences::from_pixels(pa, pb),
    }
    .map_err(name)?;
    let min_inliers = gate.map_or(0, |g| g.min_inliers(&record.evidence(None)));
    match verifier.verify_at_least(&data, seed, min_inliers) {
        Ok(v) => record.verification = Some(v),
        Err(e) if e.kind() == ErrorKind::TooFewSamples => {}
        Err(e) => return Err(name(e)),
    }
    Ok(record)
}

/// Scores evaluated pairs into an appearance graph of `n` images.
///
/// σ_global: `sigma_global` when given, else (when `similarity` needs it) estimated from the
/// inlier residuals of all records ([`topomap_robust::sigma::sigma_global`]); a collection without
/// any inlier then has no σ_global and no edge under a measure that needs one.
///
/// The poses of the edges are then checked against the graph's triangles
/// ([`crate::loops::check_poses`]: a weakly determined pose that better-determined links
/// contradict is reversed or withdrawn); what changed is in [`AppearanceGraph::loops`].
///
/// Errors: a record naming an image `≥ n`, or records not strictly sorted by `(a, b)` with `a < b`
/// ([`ErrorKind::InvalidParameter`]); a non-finite or negative σ_global; similarity errors;
/// a similarity that is negative or not finite ([`ErrorKind::NonFinite`]).
pub fn score_pairs(
    n: usize,
    mut records: Vec<PairRecord>,
    similarity: &dyn Similarity,
    sigma_global: Option<f64>,
) -> Result<AppearanceGraph> {
    records.sort_by_key(|r| (r.a, r.b));
    for w in records.windows(2) {
        if let [x, y] = w
            && (x.a, x.b) == (y.a, y.b)
        {
            return Err(Error::invalid(format!(
                "pair ({}, {}) is recorded twice",
                x.a, x.b
            )));
        }
    }
    if let Some(r) = records.iter().find(|r| r.a >= r.b || r.b as usize >= n) {
        return Err(Error::invalid(format!(
            "record ({}, {}) is not a pair a < b of images in 0..{n}",
            r.a, r.b
        )));
    }
    if let Some(s) = sigma_global
        && !(s.is_finite() && s >= 0.0)
    {
        return Err(Error::invalid(format!(
            "sigma_global must be finite and non-negative, got {s}"
        )));
    }
    let sigma = match sigma_global {
        Some(s) => Some(s),
        None if similarity.needs_sigma_global() => topomap_robust::sigma::sigma_global(
            records.iter().filter_map(|r| r.verification.as_ref()),
        ),
        None => None,
    };
    let scores: Vec<Result<f64>> = records
        .par_iter()
        .map(|r| {
            if similarity.needs_sigma_global() && sigma.is_none() {
                return Ok(0.0);
            }
            let s = similarity.similarity(&r.evidence(sigma)).map_err(|e| {
                Error::new(
                    e.kind(),
                    format!("pair ({}, {}): {}", r.a, r.b, e.message()),
                )
            })?;
            if !(s.is_finite() && s >= 0.0) {
                return Err(Error::non_finite(format!(
                    "similarity {:?} of pair ({}, {}) is {s}",
                    similarity.name(),
                    r.a,
                    r.b
                )));
            }
            Ok(s)
        })
        .collect();
    let mut graph = UnGraph::with_capacity(n, records.len() / 4);
    for i in 0..n {
        graph.add_node(i as u32);
    }
    for (k, (r, s)) in records.iter().zip(scores).enumerate() {
        let s = s?;
        if s > 0.0 {
            let v = r.verification.as_ref();
            graph.add_edge(
                NodeIndex::new(r.a as usize),
                NodeIndex::new(r.b as usize),
                PairEdge {
                    similarity: s,
                    tentative: r.matches.len() as u32,
                    inliers: r.n_inliers() as u32,
                    outcome: v.map(|v| v.outcome),
                    model: v.and_then(|v| v.model.clone()),
                    record: k,
                    parallax: v.and_then(|v| v.parallax),
                },
            );
        }
    }
    let mut out = AppearanceGraph {
        graph,
        records,
        sigma_global: sigma,
        similarity: similarity.name().to_string(),
        loops: LoopReport::default(),
    };
    out.loops = check_poses(&mut out);
    Ok(out)
}

/// Builds the appearance graph of `images` with all candidate pairs (see the module docs).
///
/// Equivalent to [`build_appearance_graph_with`] and [`CandidatePairs::All`].
pub fn build_appearance_graph<D: Descriptor>(
    images: &[ImageInput<'_, D>],
    matcher: &dyn Matcher<D>,
    verifier: &dyn Verifier,
    similarity: &dyn Similarity,
    params: &BuildParams,
) -> Result<AppearanceGraph> {
    build_appearance_graph_with(
        images,
        &CandidatePairs::All,
        matcher,
        verifier,
        similarity,
        params,
    )
}

/// Builds the appearance graph of `images` over the given candidate pairs: candidates, parallel
/// evaluation, scoring (see the module docs). The result is identical for any rayon thread count.
///
/// Errors: invalid match parameters; a non-finite keypoint or a missing camera for a bearing
/// verifier (naming the image); the errors of [`candidate_pairs`], [`evaluate_pair`] and
/// [`score_pairs`]. No partial graph is returned on error.
///
/// Complexity: one matching per candidate pair plus one verification per pair with enough matches;
/// memory: the records of all pairs (matches and verifications).
pub fn build_appearance_graph_with<D: Descriptor>(
    images: &[ImageInput<'_, D>],
    candidates: &CandidatePairs<'_, D>,
    matcher: &dyn Matcher<D>,
    verifier: &dyn Verifier,
    similarity: &dyn Similarity,
    params: &BuildParams,
) -> Result<AppearanceGraph> {
    params.matching.check()?;
    check_images(images, verifier.space())?;
    let pairs = candidate_pairs(images, candidates)?;
    let records: Vec<Result<PairRecord>> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let (a, b) = (a as usize, b as usize);
            let (Some(ia), Some(ib)) = (images.get(a), images.get(b)) else {
                return Err(Error::invalid(format!(
                    "pair ({a}, {b}) outside the collection"
                )));
            };
            evaluate_pair(
                (a, ia),
                (b, ib),
                matcher,
                verifier,
                &params.matching,
                params.skip_hopeless.then_some(similarity),
                pair_seed(params.seed, a, b),
            )
        })
        .collect();
    let records = records.into_iter().collect::<Result<Vec<_>>>()?;
    score_pairs(images.len(), records, similarity, params.sigma_global)
}
