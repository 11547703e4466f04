//! SIFT features of an image (numpy in and out) and descriptor matching.

use std::path::PathBuf;
use std::sync::OnceLock;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use topomap_features::image_io::{ImageLimits, load_gray_with};
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_map::config::matcher_by_name;
use topomap_traits::{Error, FeatureExtractor, FeatureSet, GrayImage, HasErrorKind, MatchParams};

use crate::errors::{invalid, py_err};
use crate::{fspath, is_pathlike};

/// The module's SIFT extractor, made once: its buffer pool keeps the scale space's planes between
/// extractions, so they are neither re-allocated nor re-faulted on every call.
static SIFT: OnceLock<SiftExtractor> = OnceLock::new();

/// [`SIFT`], made on first use.
fn sift() -> topomap_traits::Result<&'static SiftExtractor> {
    if let Some(s) = SIFT.get() {
        return Ok(s);
    }
    let made = SiftExtractor::new(SiftParams::default())?;
    Ok(SIFT.get_or_init(|| made))
}

/// SIFT features of an image: `keypoints` `(N, 4)` float32 (x, y, scale, orientation) and
/// `descriptors` `(N, 128)` uint8.
#[pyclass(module = "topomap", frozen)]
pub(crate) struct Features {
    pub(crate) inner: FeatureSet,
}

#[pymethods]
impl Features {
    /// Keypoints `(N, 4)`: x, y (pixels), scale (pixels), orientation (radians).
    #[getter]
    fn keypoints<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let k = self.inner.keypoints();
        let mut out = Array2::<f32>::zeros((k.len(), 4));
        for (i, p) in k.iter().enumerate() {
            out[[i, 0]] = p.x;
            out[[i, 1]] = p.y;
            out[[i, 2]] = p.scale;
            out[[i, 3]] = p.orientation;
        }
        out.into_pyarray(py)
    }

    /// Descriptors `(N, 128)` uint8.
    #[getter]
    fn descriptors<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<u8>> {
        let d = self.inner.descriptors();
        let flat: Vec<u8> = d.iter().flat_map(|s| s.0).collect();
        Array2::from_shape_vec((d.len(), 128), flat)
            .unwrap_or_else(|_| Array2::zeros((0, 128)))
            .into_pyarray(py)
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!("Features({} keypoints)", self.inner.len())
    }
}

/// The grey image of a numpy array (uint8 0–255, uint16 0–65535, float32 0–1; `(H, W)`).
pub(crate) fn gray_of(image: &Bound<'_, PyAny>) -> PyResult<GrayImage> {
    let (h, w, pixels): (usize, usize, Vec<f32>) =
        if let Ok(a) = image.extract::<PyReadonlyArray2<'_, u8>>() {
            let v = a.as_array();
            let (h, w) = v.dim();
            (h, w, v.iter().map(|&x| f32::from(x) / 255.0).collect())
        } else if let Ok(a) = image.extract::<PyReadonlyArray2<'_, u16>>() {
            let v = a.as_array();
            let (h, w) = v.dim();
            (h, w, v.iter().map(|&x| f32::from(x) / 65535.0).collect())
        } else if let Ok(a) = image.extract::<PyReadonlyArray2<'_, f32>>() {
            let v = a.as_array();
            let (h, w) = v.dim();
            (h, w, v.iter().copied().collect())
        } else {
            return Err(invalid(
                "image: expected a 2-D numpy array of uint8, uint16 or float32 (grey, (H, W)), \
                 or a path",
            ));
        };
    let (w, h) = (
        u32::try_from(w).map_err(|_| invalid("image too wide"))?,
        u32::try_from(h).map_err(|_| invalid("image too high"))?,
    );
    GrayImage::new(w, h, pixels).map_err(py_err)
}

/// The grey image of a path (str or os.PathLike), loaded as `extract` and `build` load it
/// (PNG, JPEG, PGM/PPM, TIFF; colour converted to grey): float32 `(H, W)` in [0, 1].
#[pyfunction]
pub(crate) fn read_image<'py>(
    py: Python<'py>,
    path: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let gray = load_path(py, path)?;
    let (w, h) = (gray.width() as usize, gray.height() as usize);
    Array2::from_shape_vec((h, w), gray.pixels().to_vec())
        .map(|a| a.into_pyarray(py))
        .map_err(|e| invalid(format!("image: {e}")))
}

/// The grey image at the path `image` (str or os.PathLike); errors name it.
fn load_path(py: Python<'_>, image: &Bound<'_, PyAny>) -> PyResult<GrayImage> {
    let path = PathBuf::from(fspath(py, image)?);
    let name = path.display().to_string();
    py.detach(|| load_gray_with(&path, &ImageLimits::default()))
        .map_err(|e| {
            py_err(Error::new(
                e.kind(),
                format!("image {name}: {}", e.message()),
            ))
        })
}

/// SIFT features of `image`: a 2-D numpy array (uint8, uint16 or float32 in [0, 1]) or a path
/// (str or os.PathLike) to an image file. `panorama=True` wraps the image around horizontally
/// (360° panoramas).
#[pyfunction]
#[pyo3(signature = (image, panorama=false))]
pub(crate) fn extract(
    py: Python<'_>,
    image: &Bound<'_, PyAny>,
    panorama: bool,
) -> PyResult<Features> {
    let gray = if is_pathlike(image)? {
        load_path(py, image)?
    } else {
        gray_of(image)?
    }
    .with_horizontal_wrap(panorama);
    let inner = py
        .detach(|| sift().and_then(|sift| sift.extract(&gray)))
        .map_err(py_err)?;
    Ok(Features { inner })
}

/// Ratio-test matches `(M, 2)` uint32 (index in `a`, index in `b`) with the matcher called
/// `backend` (`"brute"`: exact nearest neighbours; `"kdtree"`: kiddo kd-tree; see `matchers()`);
/// `mutual=True` keeps only matches that are also `b`'s nearest in `a`.
#[pyfunction(name = "match")]
#[pyo3(signature = (a, b, ratio=0.8, mutual=false, backend="brute"))]
pub(crate) fn match_features<'py>(
    py: Python<'py>,
    a: &Features,
    b: &Features,
    ratio: f32,
    mutual: bool,
    backend: &str,
) -> PyResult<Bound<'py, PyArray2<u32>>> {
    let params = MatchParams { ratio, mutual };
    params.check().map_err(py_err)?;
    let matcher = matcher_by_name(backend).map_err(py_err)?;
    let found = py
        .detach(|| matcher.match_descriptors(a.inner.descriptors(), b.inner.descriptors(), &params))
        .map_err(py_err)?;
    let mut out = Array2::<u32>::zeros((found.len(), 2));
    for (i, m) in found.iter().enumerate() {
        out[[i, 0]] = m.query;
        out[[i, 1]] = m.train;
    }
    Ok(out.into_pyarray(py))
}
