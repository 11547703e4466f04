//! How a map is built: the [`BuildConfig`] (stored in the map as JSON) and the run-time
//! [`Pipeline`] of components it names.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use topomap_brute::BruteForce;
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_geometry::camera_spec::CameraSpec;
use topomap_graph::build::{ImageInput, PairRecord, evaluate_pair};
use topomap_graph::similarity::similarity_by_name;
use topomap_kdtree::{KdTreeMatcher, KdTreeParams};
use topomap_traits::{Error, ErrorKind, MatchParams, Matcher, Result, Similarity, Verifier};

/// Registry names of the matchers.
pub const MATCHER_NAMES: [&str; 2] = ["brute", "kdtree"];
/// Registry names of the image indexes.
pub const INDEX_NAMES: [&str; 3] = ["vocabtree", "kdtree", "exhaustive"];
/// Meta key under which a store keeps the JSON of its [`BuildConfig`].
pub const CONFIG_KEY: &str = "build_config";

/// The verifier name that picks the verifier by the camera ([`BuildConfig::verifier_name`]).
pub const AUTO_VERIFIER: &str = "auto";

/// The similarity name that picks the measure by the camera ([`BuildConfig::similarity_name`]).
pub const AUTO_SIMILARITY: &str = "auto";

/// Everything that decides how a map is built, by registry name (stored in the map, so that
/// localization and online additions use the same components).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuildConfig {
    /// Default camera spec for the images (see [`CameraSpec`]).
    pub camera: String,
    /// Verifier registry name ([`topomap_robust::VERIFIER_NAMES`]) or [`AUTO_VERIFIER`] (chosen by
    /// the camera, [`BuildConfig::verifier_name`]).
    pub verifier: String,
    /// Matcher registry name ([`MATCHER_NAMES`]).
    pub matcher: String,
    /// Image index registry name ([`INDEX_NAMES`]).
    pub index: String,
    /// Similarity registry name ([`topomap_graph::similarity::SIMILARITY_NAMES`]) or
    /// [`AUTO_SIMILARITY`] (chosen by the camera, [`BuildConfig::similarity_name`]).
    pub similarity: String,
    /// Shortlist length per image (0: all pairs in batch builds).
    pub candidates: usize,
    /// Batch builds with a shortlist: after the shortlist's pairs, verify up to this many pairs per
    /// image that close a triangle of the graph found so far (neighbours of verified neighbours,
    /// [`topomap_graph::build::transitive_pairs`]); 0: off. Maps stored without the field read 0
    /// (what they were built with).
    #[serde(default)]
    pub transitive: usize,
    /// Lowe's ratio of the descriptor matching.
    pub ratio: f32,
    /// Seed of every random choice (vocabulary, verification).
    pub seed: u64,
    /// Online (sequence) build instead of batch.
    pub online: bool,
    /// Vocabulary tree branching factor.
    pub vocab_branching: u32,
    /// Vocabulary tree depth.
    pub vocab_depth: u32,
    /// σ_global of the map in pixels (estimated in batch builds when the measure needs it).
    pub sigma_global: Option<f64>,
    /// Online builds only: a frame **matches** a map node when its similarity to it is at least
    /// this (in the units of the similarity measure). `None`: at least
    /// [`MATCH_FRACTION`](crate::online::MATCH_FRACTION) of the frame's similarity to the
    /// previous frame of the sequence (a relative rule, see [`crate::online`]). A tiny value
    /// (`1e-9`) gives the image-collections paper's rule (any verified link is a match), which
    /// keeps a sequence to about a node per room; a large one makes the map denser. Must be
    /// finite and positive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub match_similarity: Option<f64>,
}

impl Default for BuildConfig {
    /// Panoramas (`cylindrical:f=163`), the verifier chosen by the camera (`"auto"`), brute-force
    /// matching, vocabulary tree shortlist of 12 (no transitive pairs), the similarity chosen by
    /// the camera (`"auto"`: a-contrario with support spread off its largest structure for
    /// panoramas, the navigation paper's inlier ratio for a pinhole camera;
    /// [`BuildConfig::similarity_name`]), ratio 0.8, seed 0.
    fn default() -> Self {
        BuildConfig {
            camera: "cylindrical:f=163".into(),
            verifier: AUTO_VERIFIER.into(),
            matcher: "brute".into(),
            index: "vocabtree".into(),
            similarity: AUTO_SIMILARITY.into(),
            candidates: 12,
            transitive: 0,
            ratio: topomap_traits::DEFAULT_RATIO,
            seed: 0,
            online: false,
            vocab_branching: 10,
            vocab_depth: 4,
            sigma_global: None,
            match_similarity: None,
        }
    }
}

impl BuildConfig {
    /// Checks every name and value. Errors ([`ErrorKind::InvalidParameter`]) name the bad field and
    /// list the known names.
    pub fn check(&self) -> Result<()> {
        self.pipeline().map(|_| ())
    }

    /// Checks every name and value (as [`BuildConfig::check`]) and returns the components the
    /// config names.
    pub fn pipeline(&self) -> Result<Pipeline> {
        self.camera_spec()?;
        if let Some(t) = self.match_similarity {
            if !(t.is_finite() && t > 0.0) {
                return Err(Error::invalid(format!(
                    "match_similarity must be finite and positive, got {t}"
                )));
            }
            if !self.online {
                return Err(Error::invalid(
                    "match_similarity is for online builds only (the batch build links every verified pair)",
                ));
            }
        }
        Pipeline::new(self)
    }

    /// The verifier's registry name: [`BuildConfig::verifier`], with [`AUTO_VERIFIER`] resolved by
    /// the camera: `"five-point"` for a pinhole camera (hand-held or driven cameras move in 3-D),
    /// `"planar"` for the panoramas (an upright robot's camera on the floor plane: the navigation
    /// paper's 4-point model, which also keeps the camera-fixed parts of a tripod panorama from
    /// passing as a general motion). Chosen on the fidelity table (benches/README.md): five-point
    /// gives no pose failures on the real hand-held pairs where planar fails 26 of 28 (TUM) and 35
    /// of 35 (Strecha castle), planar keeps the real 360° tour's poses where five-point fails.
    ///
    /// Errors: a bad camera spec.
    pub fn verifier_name(&self) -> Result<&str> {
        if self.verifier != AUTO_VERIFIER {
            return Ok(&self.verifier);
        }
        Ok(match self.camera_spec()? {
            CameraSpec::Pinhole { .. } => "five-point",
            _ => "planar",
        })
    }

    /// The similarity's registry name: [`BuildConfig::similarity`], with [`AUTO_SIMILARITY`]
    /// resolved by the camera: `"a-contrario-spread"` for the panoramas, `"inlier-ratio"` for a
    /// pinhole camera (the default). Chosen on the fidelity table (benches/README.md), batch and
    /// online: on the panoramic worlds
    /// and the real 360° tour the spread test links what the fixed ratio misses (the tour: 1
    /// edge and 31 components with the ratio) and drops the chance links and the repeated
    /// structures (unrelated pairs 1 in 1000 against 11); on pinhole views the a-contrario
    /// acceptance takes in weak links with wrong poses (Strecha castle: headings off on a quarter
    /// of the links; a generated pinhole world: 7 times the false links), which the ratio keeps out.
    ///
    /// Errors: a bad camera spec.
    pub fn similarity_name(&self) -> Result<&str> {
        if self.similarity != AUTO_SIMILARITY {
            return Ok(&self.similarity);
        }
        Ok(match self.camera_spec()? {
            CameraSpec::Pinhole { .. } => "inlier-ratio",
            _ => "a-contrario-spread",
        })
    }

    /// The parsed default camera spec.
    pub fn camera_spec(&self) -> Result<CameraSpec> {
        self.camera
            .parse::<CameraSpec>()
            .map_err(|e| Error::new(ErrorKind::InvalidParameter, e.to_string()))
    }

    /// The match parameters (ratio, no mutual check).
    pub fn match_params(&self) -> MatchParams {
        MatchParams {
            ratio: self.ratio,
            ..MatchParams::default()
        }
    }

    /// JSON text of the config.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parses the JSON of [`BuildConfig::to_json`]. Errors: [`ErrorKind::CorruptData`].
    pub fn from_json(text: &str) -> Result<BuildConfig> {
        serde_json::from_str(text).map_err(|e| {
            Error::new(
                ErrorKind::CorruptData,
                format!("stored build config is not valid: {e}"),
            )
        })
    }
}

/// The descriptor matcher called `name` ([`MATCHER_NAMES`]): `"brute"` (exact, SIMD brute force)
/// or `"kdtree"` (kiddo kd-tree, default parameters). Errors: an unknown name
/// ([`ErrorKind::InvalidParameter`], listing the known ones).
pub fn matcher_by_name(name: &str) -> Result<Box<dyn Matcher>> {
    match name {
        "brute" => Ok(Box::new(BruteForce::default())),
        "kdtree" => Ok(Box::new(KdTreeMatcher::new(KdTreeParams::default())?)),
        other => Err(Error::new(
            ErrorKind::InvalidParameter,
            format!("unknown matcher {other:?}; known: {MATCHER_NAMES:?}"),
        )),
    }
}

/// The components a [`BuildConfig`] names, ready to run.
#[derive(Clone)]
pub struct Pipeline {
    /// SIFT extractor (default parameters).
    pub extractor: Arc<SiftExtractor>,
    /// Descriptor matcher.
    pub matcher: Arc<dyn Matcher>,
    /// Geometric verifier.
    pub verifier: Arc<dyn Verifier>,
    /// Similarity measure.
    pub similarity: Arc<dyn Similarity>,
}

impl std::fmt::Debug for Pipeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline")
            .field("matcher", &self.matcher.name())
            .field("verifier", &self.verifier.name())
            .field("similarity", &self.similarity.name())
            .finish()
    }
}

impl Pipeline {
    /// The components of `config`. Errors ([`ErrorKind::InvalidParameter`]): unknown names, a
    /// ratio outside `(0, 1]`, an index name outside [`INDEX_NAMES`].
    pub fn new(config: &BuildConfig) -> Result<Pipeline> {
        let invalid = |m: String| Error::new(ErrorKind::InvalidParameter, m);
        config.match_params().check()?;
        if !INDEX_NAMES.contains(&config.index.as_str()) {
            return Err(invalid(format!(
                "unknown index {:?}; known: {INDEX_NAMES:?}",
                config.index
            )));
        }
        let matcher: Arc<dyn Matcher> = matcher_by_name(&config.matcher)?.into();
        let similarity: Arc<dyn Similarity> = similarity_by_name(config.similarity_name()?)
            .map_err(|e| {
                invalid(format!(
                    "{}; or {AUTO_SIMILARITY:?} (by the camera)",
                    e.message()
                ))
            })?
            .into();
        // The structure test only where the similarity reads its result.
        let verifier: Arc<dyn Verifier> = topomap_robust::verifier_by_name_with(
            config.verifier_name()?,
            similarity.needs_structure(),
        )
        .map_err(|e| {
            invalid(format!(
                "{e}; known: {AUTO_VERIFIER:?}, {:?}",
                topomap_robust::VERIFIER_NAMES
            ))
        })?
        .into();
        Ok(Pipeline {
            extractor: Arc::new(SiftExtractor::new(SiftParams::default())?),
            matcher,
            verifier,
            similarity,
        })
    }

    /// Matches and verifies image `a` against image `b` (seed `seed`) and scores the pair with
    /// the similarity (σ_global `sigma`); a non-finite or negative similarity counts as 0.
    ///
    /// Errors: those of [`evaluate_pair`] and of the similarity.
    pub fn score_pair(
        &self,
        a: (usize, &ImageInput<'_>),
        b: (usize, &ImageInput<'_>),
        matching: &MatchParams,
        sigma: Option<f64>,
        seed: u64,
    ) -> Result<(PairRecord, f64)> {
        let similarity = &*self.similarity;
        let record = evaluate_pair(
            a,
            b,
            &*self.matcher,
            &*self.verifier,
            matching,
            Some(similarity),
            seed,
        )?;
        let s = similarity.similarity(&record.evidence(sigma))?;
        Ok((record, if s.is_finite() && s > 0.0 { s } else { 0.0 }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use topomap_traits::HasErrorKind;

    #[test]
    fn the_structure_test_runs_only_for_a_similarity_that_reads_it() {
        use topomap_conformance::scene::{SceneKind, SceneParams, generate};
        let s = generate(&SceneParams::new(SceneKind::General, 200, 0.3, 0.5), 5);
        let off_plane = |similarity: &str| {
            let config = BuildConfig {
                camera: "pinhole:fx=500,fy=500,cx=320,cy=240".into(),
                similarity: similarity.into(),
                ..BuildConfig::default()
            };
            let p = config.pipeline().unwrap();
            assert_eq!(
                p.similarity.needs_structure(),
                similarity == "a-contrario-spread"
            );
            let v = p.verifier.verify(&s.correspondences, 1).unwrap();
            assert_eq!(v.outcome, topomap_traits::Outcome::Verified);
            assert!(v.log10_nfa.is_some());
            v.log10_nfa_off_plane
        };
        assert!(off_plane("a-contrario-spread").is_some());
        assert_eq!(off_plane("inlier-ratio"), None);
        assert_eq!(off_plane("a-contrario"), None);
    }

    #[test]
    fn auto_names_resolve_by_the_camera() {
        let pano = BuildConfig {
            similarity: AUTO_SIMILARITY.into(),
            ..BuildConfig::default()
        };
        let pinhole = BuildConfig {
            camera: "pinhole:fx=500,fy=500,cx=320,cy=240".into(),
            ..pano.clone()
        };
        assert_eq!(pano.verifier_name().unwrap(), "planar");
        assert_eq!(pano.similarity_name().unwrap(), "a-contrario-spread");
        assert_eq!(pinhole.verifier_name().unwrap(), "five-point");
        assert_eq!(pinhole.similarity_name().unwrap(), "inlier-ratio");
        assert_eq!(
            pano.pipeline().unwrap().similarity.name(),
            "a-contrario-spread"
        );
        assert_eq!(
            pinhole.pipeline().unwrap().similarity.name(),
            "inlier-ratio"
        );
        // A named measure passes through; the default is the camera's.
        let named = BuildConfig {
            similarity: "a-contrario".into(),
            ..pinhole
        };
        assert_eq!(named.similarity_name().unwrap(), "a-contrario");
        assert_eq!(BuildConfig::default().similarity, AUTO_SIMILARITY);
        assert_eq!(
            BuildConfig::default().similarity_name().unwrap(),
            "a-contrario-spread"
        );
        let bad = BuildConfig {
            similarity: "nope".into(),
            ..BuildConfig::default()
        };
        let e = bad.pipeline().unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
        assert!(e.message().contains("auto"), "{}", e.message());
    }
}
