//! Images, keypoints, descriptors, feature sets, and the extractor, matcher and image-index traits.

use crate::{Error, Result};

/// A grey image, row-major, intensities in `[0, 1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    width: u32,
    height: u32,
    pixels: Vec<f32>,
    wraps_horizontally: bool,
}

impl GrayImage {
    /// A grey image from row-major pixels.
    ///
    /// Errors: zero size, `pixels.len() != width·height`, non-finite intensity.
    pub fn new(width: u32, height: u32, pixels: Vec<f32>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(Error::invalid(format!("empty image {width}×{height}")));
        }
        if pixels.len() as u64 != width as u64 * height as u64 {
            return Err(Error::invalid(format!(
                "{}×{} image needs {} pixels, got {}",
                width,
                height,
                width as u64 * height as u64,
                pixels.len()
            )));
        }
        if let Some(i) = pixels.iter().position(|v| !v.is_finite()) {
            return Err(Error::non_finite(format!("pixel {i} is not finite")));
        }
        Ok(GrayImage {
            width,
            height,
            pixels,
            wraps_horizontally: false,
        })
    }

    /// Marks the image as a 360° panorama whose columns wrap around (feature extractors then sample
    /// across the left/right edge).
    pub fn with_horizontal_wrap(mut self, wraps: bool) -> Self {
        self.wraps_horizontally = wraps;
        self
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Row-major intensities.
    pub fn pixels(&self) -> &[f32] {
        &self.pixels
    }

    /// Whether columns wrap around.
    pub fn wraps_horizontally(&self) -> bool {
        self.wraps_horizontally
    }
}

/// A keypoint in pixel coordinates (`(column, row)`, centre of the top-left pixel at `(0, 0)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    /// Column, pixels.
    pub x: f32,
    /// Row, pixels.
    pub y: f32,
    /// Scale (Gaussian σ of the detection) in pixels of the input image.
    pub scale: f32,
    /// Dominant orientation, radians, counter-clockwise in the image (x right, y down).
    pub orientation: f32,
    /// Detector response (absolute DoG value for SIFT); larger is stronger.
    pub response: f32,
    /// Octave of the detection (−1 for an up-sampled first octave).
    pub octave: i32,
}

/// A fixed-length feature descriptor.
///
/// Contract (`topomap-conformance::descriptor`): `distance_sq` is symmetric, zero on equal
/// descriptors, non-negative, never NaN, and equals the squared Euclidean distance of
/// [`components`](Descriptor::components) converted to `f32`.
pub trait Descriptor: Copy + Send + Sync + std::fmt::Debug + PartialEq + 'static {
    /// Number of components.
    const DIM: usize;
    /// Component type.
    type Elem: Copy + Into<f32>;
    /// The components (length `DIM`).
    fn components(&self) -> &[Self::Elem];
    /// Squared Euclidean distance.
    fn distance_sq(&self, other: &Self) -> f32;
}

/// A SIFT descriptor quantized to bytes (0…255), as the seed papers use it.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Sift(pub [u8; 128]);

impl std::fmt::Debug for Sift {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Sift({:?}…)", &self.0[..8])
    }
}

impl Descriptor for Sift {
    const DIM: usize = 128;
    type Elem = u8;
    fn components(&self) -> &[u8] {
        &self.0
    }
    fn distance_sq(&self, other: &Self) -> f32 {
        let mut acc: u32 = 0;
        for (a, b) in self.0.iter().zip(other.0.iter()) {
            let d = *a as i32 - *b as i32;
            acc += (d * d) as u32;
        }
        acc as f32
    }
}

/// Keypoints with one descriptor each (same index).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureSet<D: Descriptor = Sift> {
    keypoints: Vec<Keypoint>,
    descriptors: Vec<D>,
}

impl<D: Descriptor> FeatureSet<D> {
    /// Errors: different lengths.
    pub fn new(keypoints: Vec<Keypoint>, descriptors: Vec<D>) -> Result<Self> {
        if keypoints.len() != descriptors.len() {
            return Err(Error::invalid(format!(
                "{} keypoints but {} descriptors",
                keypoints.len(),
                descriptors.len()
            )));
        }
        Ok(FeatureSet {
            keypoints,
            descriptors,
        })
    }

    /// The keypoints.
    pub fn keypoints(&self) -> &[Keypoint] {
        &self.keypoints
    }

    /// The descriptors.
    pub fn descriptors(&self) -> &[D] {
        &self.descriptors
    }

    /// Number of features.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    /// Whether there are no features.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }

    /// Checks that every keypoint position is finite; `what` names the set in the message.
    /// Errors ([`ErrorKind::NonFinite`](crate::ErrorKind::NonFinite)): `"{what}: keypoint {k} has
    /// a non-finite position"` for the first bad keypoint `k`.
    pub fn check_finite(&self, what: &str) -> Result<()> {
        match self
            .keypoints
            .iter()
            .position(|k| !(k.x.is_finite() && k.y.is_finite()))
        {
            Some(k) => Err(Error::non_finite(format!(
                "{what}: keypoint {k} has a non-finite position"
            ))),
            None => Ok(()),
        }
    }
}

/// Detects keypoints and computes descriptors.
///
/// Contract (`topomap-conformance::features`): deterministic (same image → identical set, any thread
/// count); every keypoint lies inside the image; on an image marked
/// [`wraps_horizontally`](GrayImage::wraps_horizontally) a circular column shift of the image shifts
/// the keypoints by the same amount (modulo width); a constant image yields no features.
pub trait FeatureExtractor<D: Descriptor = Sift>: Send + Sync {
    /// Name of the extractor.
    fn name(&self) -> &str;
    /// Extracts the features of `image`.
    fn extract(&self, image: &GrayImage) -> Result<FeatureSet<D>>;
}

/// A tentative match from a query descriptor to a train descriptor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Index in the query set.
    pub query: u32,
    /// Index in the train set.
    pub train: u32,
    /// Squared distance to the nearest train descriptor.
    pub distance_sq: f32,
    /// Squared distance to the second nearest (infinite when there is only one).
    pub second_distance_sq: f32,
}

/// The two nearest train descriptors of one query descriptor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbors2 {
    /// Nearest: (train index, squared distance).
    pub first: Option<(u32, f32)>,
    /// Second nearest.
    pub second: Option<(u32, f32)>,
}

/// Parameters of descriptor matching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchParams {
    /// Lowe's ratio: accept when `d1 < ratio · d2` (distances, not squared). Default 0.8.
    pub ratio: f32,
    /// Keep a match only if the query is also the train descriptor's nearest query. Default off.
    pub mutual: bool,
}

/// Lowe's ratio used by the seed papers.
pub const DEFAULT_RATIO: f32 = 0.8;

impl Default for MatchParams {
    fn default() -> Self {
        MatchParams {
            ratio: DEFAULT_RATIO,
            mutual: false,
        }
    }
}

impl MatchParams {
    /// Errors: ratio outside `(0, 1]`.
    pub fn check(&self) -> Result<()> {
        if !(self.ratio > 0.0 && self.ratio <= 1.0) {
            return Err(Error::invalid(format!(
                "ratio must be in (0, 1], got {}",
                self.ratio
            )));
        }
        Ok(())
    }
}

/// Finds nearest train descriptors of query descriptors.
///
/// Contract (`topomap-conformance::matcher`, oracle: brute force): exact backends return the true two
/// nearest neighbours (ties broken by lower train index); approximate backends state their recall;
/// output is in query order and deterministic; empty inputs give empty outputs, not errors.
pub trait Matcher<D: Descriptor = Sift>: Send + Sync {
    /// Name of the backend.
    fn name(&self) -> &str;

    /// The two nearest train descriptors of every query descriptor.
    fn knn2(&self, query: &[D], train: &[D]) -> Result<Vec<Neighbors2>>;

    /// Ratio-test matches in query order, optionally mutual.
    fn match_descriptors(
        &self,
        query: &[D],
        train: &[D],
        params: &MatchParams,
    ) -> Result<Vec<Match>> {
        params.check()?;
        let fwd = self.knn2(query, train)?;
        let back = if params.mutual {
            Some(self.knn2(train, query)?)
        } else {
            None
        };
        let r2 = params.ratio * params.ratio;
        let mut out = Vec::new();
        for (q, n) in fwd.iter().enumerate() {
            let Some((t, d1)) = n.first else { continue };
            let d2 = n.second.map_or(f32::INFINITY, |s| s.1);
            if d1 >= r2 * d2 {
                continue;
            }
            if let Some(back) = &back
                && back.get(t as usize).and_then(|n| n.first).map(|f| f.0) != Some(q as u32)
            {
                continue;
            }
            out.push(Match {
                query: q as u32,
                train: t,
                distance_sq: d1,
                second_distance_sq: d2,
            });
        }
        Ok(out)
    }
}

/// Identifier of an image in an index or map.
pub type ImageId = u64;

/// An image an index proposes for a query.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The stored image.
    pub image: ImageId,
    /// Index score (higher is more similar; the index documents its definition).
    pub score: f32,
    /// Candidate correspondences `(query feature, stored feature)` from the index's direct file, when
    /// it has one; empty otherwise.
    pub correspondences: Vec<(u32, u32)>,
}

/// A database of images for global localization: which stored images look like this query?
///
/// Implementations synchronize internally: [`query`](ImageIndex::query) may run on several threads
/// while one thread inserts or removes.
///
/// Contract (`topomap-conformance::index`, oracle: exhaustive index): a stored image queried with its
/// own features ranks first; removed images never appear; results are sorted by descending score,
/// ties by ascending id, at most `k` long; inserting an existing id is an error.
pub trait ImageIndex<D: Descriptor = Sift>: Send + Sync {
    /// Name of the index.
    fn name(&self) -> &str;
    /// Adds an image.
    fn insert(&self, id: ImageId, features: &FeatureSet<D>) -> Result<()>;
    /// Removes an image; returns whether it was present.
    fn remove(&self, id: ImageId) -> Result<bool>;
    /// The `k` best stored images for `features`.
    fn query(&self, features: &FeatureSet<D>, k: usize) -> Result<Vec<Candidate>>;
    /// The `k` best stored images other than `exclude`, as if `exclude` were not stored — what a
    /// map build asks for each of its own images, and a leave-one-out test for the left-out one.
    ///
    /// The default queries `k + 1` and drops `exclude`, which is exact for indexes that score each
    /// stored image on its own (inverted files, exhaustive scoring). Indexes that vote with the
    /// nearest stored descriptor must override it: a stored copy of the query takes every vote
    /// (distance 0), so the other images would get none.
    fn query_excluding(
        &self,
        features: &FeatureSet<D>,
        k: usize,
        exclude: ImageId,
    ) -> Result<Vec<Candidate>> {
        let mut found = self.query(features, k.saturating_add(1))?;
        found.retain(|c| c.image != exclude);
        found.truncate(k);
        Ok(found)
    }
    /// Number of stored images.
    fn len(&self) -> usize;
    /// Whether no image is stored.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sift_distance_is_squared_euclidean() {
        let mut a = [0u8; 128];
        let mut b = [0u8; 128];
        a[0] = 255;
        b[1] = 3;
        assert_eq!(Sift(a).distance_sq(&Sift(b)), 255.0 * 255.0 + 9.0);
    }

    #[test]
    fn check_finite_names_the_first_bad_keypoint() {
        let kp = |x: f32, y: f32| Keypoint {
            x,
            y,
            scale: 1.0,
            orientation: 0.0,
            response: 1.0,
            octave: 0,
        };
        let good = FeatureSet::new(vec![kp(1.0, 2.0), kp(3.0, 4.0)], vec![Sift([0; 128]); 2]);
        assert!(good.unwrap().check_finite("a").is_ok());
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let set = FeatureSet::new(
                vec![kp(1.0, 2.0), kp(3.0, bad), kp(bad, 0.0)],
                vec![Sift([0; 128]); 3],
            )
            .unwrap();
            let err = set.check_finite("image x").unwrap_err();
            assert_eq!(crate::HasErrorKind::kind(&err), crate::ErrorKind::NonFinite);
            assert!(
                err.to_string()
                    .contains("image x: keypoint 1 has a non-finite position"),
                "{err}"
            );
        }
    }

    #[test]
    fn empty_image_is_error() {
        assert!(GrayImage::new(0, 5, vec![]).is_err());
        assert!(GrayImage::new(2, 2, vec![0.0; 3]).is_err());
        assert!(GrayImage::new(1, 1, vec![f32::NAN]).is_err());
    }
}
