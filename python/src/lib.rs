//! The native module of the `topomap` Python package (`topomap._topomap`), built with PyO3 and
//! rust-numpy by maturin (`python/pyproject.toml`). The Python package re-exports it.
//!
//! Conventions, as in the Rust crates: pixels `(x, y)` with `x` to the right and `y` down, origin
//! at the centre of the top-left pixel; bearings are unit vectors in the camera frame (`x` right,
//! `y` down, `z` forward); a relative pose maps A's camera frame to B's (`x_b = R x_a + t`, `t`
//! unit length); headings are radians in A's ground plane, left positive.
//!
//! Arrays: keypoints are `(N, 4)` `float32` (x, y, scale, orientation), descriptors `(N, 128)`
//! `uint8`, pixels and bearings `float64`. Errors are Python exceptions, one class per
//! `topomap` error kind, all subclasses of `TopomapError`; the heavy calls (extraction, matching,
//! verification, loading and querying a map) release the GIL.
#![allow(clippy::useless_conversion)] // PyO3's macros expand to conversions clippy flags

use std::path::PathBuf;

use nalgebra::{Point2, Vector3};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use topomap_brute::BruteForce;
use topomap_features::image_io::{ImageLimits, load_gray_with};
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_geometry::camera::AnyCamera;
use topomap_geometry::camera_spec::CameraSpec;
use topomap_map::localize::{LocalizeParams, localize};
use topomap_map::{MapStore, SqliteStore};
use topomap_traits::store::codec::outcome_text;
use topomap_traits::two_view::Correspondences;
use topomap_traits::{
    Error, ErrorKind, FeatureExtractor, FeatureSet, GrayImage, HasErrorKind, MatchParams, Matcher,
    Space, Verifier,
};

create_exception!(
    _topomap,
    TopomapError,
    PyException,
    "Base class of every topomap error."
);
create_exception!(
    _topomap,
    TooFewSamples,
    TopomapError,
    "Fewer samples than the algorithm needs."
);
create_exception!(
    _topomap,
    Degenerate,
    TopomapError,
    "Input degenerate for the algorithm."
);
create_exception!(
    _topomap,
    NonFinite,
    TopomapError,
    "The input holds NaN or infinite values."
);
create_exception!(
    _topomap,
    InvalidParameter,
    TopomapError,
    "A parameter is out of range or inconsistent with the input."
);
create_exception!(
    _topomap,
    IoError,
    TopomapError,
    "Reading or writing a file or server failed."
);
create_exception!(
    _topomap,
    CorruptData,
    TopomapError,
    "Stored data is corrupt."
);
create_exception!(
    _topomap,
    Unsupported,
    TopomapError,
    "Not supported by this implementation."
);
create_exception!(
    _topomap,
    NotFound,
    TopomapError,
    "A requested item does not exist."
);
create_exception!(
    _topomap,
    Busy,
    TopomapError,
    "In use by another writer; try again later."
);
create_exception!(
    _topomap,
    Conflict,
    TopomapError,
    "The data changed since it was read; read again and retry."
);

/// A topomap error as the Python exception of its kind.
fn py_err(e: Error) -> PyErr {
    let m = e.message().to_string();
    match e.kind() {
        ErrorKind::TooFewSamples => TooFewSamples::new_err(m),
        ErrorKind::Degenerate => Degenerate::new_err(m),
        ErrorKind::NonFinite => NonFinite::new_err(m),
        ErrorKind::InvalidParameter => InvalidParameter::new_err(m),
        ErrorKind::Io => IoError::new_err(m),
        ErrorKind::CorruptData => CorruptData::new_err(m),
        ErrorKind::Unsupported => Unsupported::new_err(m),
        ErrorKind::NotFound => NotFound::new_err(m),
        ErrorKind::Busy => Busy::new_err(m),
        ErrorKind::Conflict => Conflict::new_err(m),
        // A kind added after this module: still a topomap error.
        _ => TopomapError::new_err(m),
    }
}

/// Any error with a kind (geometry, robust, store errors) as a topomap error.
fn kind_err<E: HasErrorKind + std::fmt::Display>(e: E) -> PyErr {
    py_err(Error::new(e.kind(), e.to_string()))
}

fn invalid(message: impl Into<String>) -> PyErr {
    InvalidParameter::new_err(message.into())
}

/// An `(N, k)` array's rows, checking the width.
fn rows<'a, T: Copy + numpy::Element>(
    a: &'a PyReadonlyArray2<'_, T>,
    k: usize,
    what: &str,
) -> PyResult<numpy::ndarray::ArrayView2<'a, T>> {
    let shape = a.shape();
    if shape[1] != k {
        return Err(invalid(format!(
            "{what}: expected an (N, {k}) array, got {shape:?}"
        )));
    }
    Ok(a.as_array())
}

/// A camera model with its image size: `Camera.from_spec("pinhole:fx=…", width, height)`,
/// `Camera.pinhole(…)`, `Camera.cylindrical(…)`, `Camera.equirect(…)`.
#[pyclass(module = "topomap", frozen)]
struct Camera {
    spec: CameraSpec,
    width: u32,
    height: u32,
    camera: AnyCamera,
}

impl Camera {
    fn make(spec: CameraSpec, width: u32, height: u32) -> PyResult<Camera> {
        let camera = spec
            .check_fits(width, height)
            .and_then(|()| spec.for_size(width, height))
            .map_err(kind_err)?;
        Ok(Camera {
            spec,
            width,
            height,
            camera,
        })
    }
}

#[pymethods]
impl Camera {
    /// A camera from a spec string (as the CLI's `--camera`) and the image size in pixels.
    #[staticmethod]
    fn from_spec(spec: &str, width: u32, height: u32) -> PyResult<Camera> {
        let parsed: CameraSpec = spec
            .parse()
            .map_err(|e| invalid(format!("camera spec {spec:?}: {e}")))?;
        Camera::make(parsed, width, height)
    }

    /// A pinhole camera (focal lengths and principal point in pixels) with OpenCV's
    /// Brown–Conrady distortion coefficients.
    #[staticmethod]
    #[pyo3(signature = (fx, fy, cx, cy, width, height, k1=0.0, k2=0.0, k3=0.0, p1=0.0, p2=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn pinhole(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
        k1: f64,
        k2: f64,
        k3: f64,
        p1: f64,
        p2: f64,
    ) -> PyResult<Camera> {
        Self::from_spec(
            &format!(
                "pinhole:fx={fx},fy={fy},cx={cx},cy={cy},k1={k1},k2={k2},k3={k3},p1={p1},p2={p2}"
            ),
            width,
            height,
        )
    }

    /// A 360° cylindrical panorama: vertical focal length `f` in pixels, horizon row `cy`
    /// (default: the middle), column of azimuth 0 `u0` (default 0).
    #[staticmethod]
    #[pyo3(signature = (f, width, height, cy=None, u0=None))]
    fn cylindrical(
        f: f64,
        width: u32,
        height: u32,
        cy: Option<f64>,
        u0: Option<f64>,
    ) -> PyResult<Camera> {
        let mut spec = format!("cylindrical:f={f}");
        if let Some(cy) = cy {
            spec.push_str(&format!(",cy={cy}"));
        }
        if let Some(u0) = u0 {
            spec.push_str(&format!(",u0={u0}"));
        }
        Self::from_spec(&spec, width, height)
    }

    /// An equirectangular 360° panorama (twice as wide as high).
    #[staticmethod]
    fn equirect(width: u32, height: u32) -> PyResult<Camera> {
        Self::from_spec("equirect", width, height)
    }

    /// The spec string (parses back to this camera).
    #[getter]
    fn spec(&self) -> String {
        self.spec.to_string()
    }

    /// The model name (`pinhole`, `cylindrical`, `equirectangular`).
    #[getter]
    fn model(&self) -> String {
        self.camera.as_dyn().name().to_string()
    }

    /// Image width, pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.width
    }

    /// Image height, pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.height
    }

    /// Unit bearings `(N, 3)` of pixels `(N, 2)`.
    fn bearing<'py>(
        &self,
        py: Python<'py>,
        pixels: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let p = rows(&pixels, 2, "pixels")?;
        let mut out = Array2::<f64>::zeros((p.nrows(), 3));
        for (i, r) in p.rows().into_iter().enumerate() {
            let b = self
                .camera
                .as_dyn()
                .bearing(Point2::new(r[0], r[1]))
                .map_err(|e| py_err(Error::new(e.kind(), format!("pixel {i}: {}", e.message()))))?;
            for k in 0..3 {
                out[[i, k]] = b[k];
            }
        }
        Ok(out.into_pyarray(py))
    }

    /// Pixels `(N, 2)` where directions `(N, 3)` meet the image; NaN where the camera cannot
    /// see the direction.
    fn project<'py>(
        &self,
        py: Python<'py>,
        directions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let d = rows(&directions, 3, "directions")?;
        let mut out = Array2::<f64>::from_elem((d.nrows(), 2), f64::NAN);
        for (i, r) in d.rows().into_iter().enumerate() {
            if let Some(p) = self
                .camera
                .as_dyn()
                .project(&Vector3::new(r[0], r[1], r[2]))
            {
                out[[i, 0]] = p.x;
                out[[i, 1]] = p.y;
            }
        }
        Ok(out.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        format!(
            "Camera({:?}, {}, {})",
            self.spec.to_string(),
            self.width,
            self.height
        )
    }
}

/// SIFT features of an image: `keypoints` `(N, 4)` float32 (x, y, scale, orientation) and
/// `descriptors` `(N, 128)` uint8.
#[pyclass(module = "topomap", frozen)]
struct Features {
    inner: FeatureSet,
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
fn gray_of(image: &Bound<'_, PyAny>) -> PyResult<GrayImage> {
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

/// SIFT features of `image`: a 2-D numpy array (uint8, uint16 or float32 in [0, 1]) or a path
/// (str or os.PathLike) to an image file. `panorama=True` wraps the image around horizontally
/// (360° panoramas).
#[pyfunction]
#[pyo3(signature = (image, panorama=false))]
fn extract(py: Python<'_>, image: &Bound<'_, PyAny>, panorama: bool) -> PyResult<Features> {
    let gray = if image.hasattr("__fspath__")? || image.is_instance_of::<pyo3::types::PyString>() {
        let os = py.import("os")?;
        let path: PathBuf = os.getattr("fspath")?.call1((image,))?.extract()?;
        let name = path.display().to_string();
        py.detach(|| load_gray_with(&path, &ImageLimits::default()))
            .map_err(|e| {
                py_err(Error::new(
                    e.kind(),
                    format!("image {name}: {}", e.message()),
                ))
            })?
    } else {
        gray_of(image)?
    }
    .with_horizontal_wrap(panorama);
    let inner = py
        .detach(|| SiftExtractor::new(SiftParams::default()).and_then(|sift| sift.extract(&gray)))
        .map_err(py_err)?;
    Ok(Features { inner })
}

/// Ratio-test matches `(M, 2)` uint32 (index in `a`, index in `b`), exact nearest neighbours;
/// `mutual=True` keeps only matches that are also `b`'s nearest in `a`.
#[pyfunction(name = "match")]
#[pyo3(signature = (a, b, ratio=0.8, mutual=false))]
fn match_features<'py>(
    py: Python<'py>,
    a: &Features,
    b: &Features,
    ratio: f32,
    mutual: bool,
) -> PyResult<Bound<'py, PyArray2<u32>>> {
    let params = MatchParams { ratio, mutual };
    let found = py
        .detach(|| {
            BruteForce::default().match_descriptors(
                a.inner.descriptors(),
                b.inner.descriptors(),
                &params,
            )
        })
        .map_err(py_err)?;
    let mut out = Array2::<u32>::zeros((found.len(), 2));
    for (i, m) in found.iter().enumerate() {
        out[[i, 0]] = m.query;
        out[[i, 1]] = m.train;
    }
    Ok(out.into_pyarray(py))
}

/// The result of [`verify`]: `outcome` (`"verified"`, `"planar"`, `"pure_rotation"`,
/// `"too_few_inliers"`, `"degenerate"`), `model` (`"essential"`, `"fundamental"`,
/// `"homography"`, … or None), `R` (3×3) and `t` (unit 3-vector) of the pose from A's camera
/// frame to B's when the model has one, `heading` (radians, left positive) towards B in A's
/// ground plane, `inliers` (bool, one per correspondence), `residuals` (pixels), `score`.
#[pyclass(module = "topomap", frozen, get_all)]
struct Verification {
    outcome: String,
    model: Option<String>,
    #[pyo3(name = "R")]
    rotation: Option<Py<PyArray2<f64>>>,
    t: Option<Py<PyArray1<f64>>>,
    heading: Option<f64>,
    inliers: Py<PyArray1<bool>>,
    residuals: Py<PyArray1<f64>>,
    score: f64,
}

#[pymethods]
impl Verification {
    fn __repr__(&self) -> String {
        format!(
            "Verification(outcome={:?}, model={:?}, heading={:?}, score={})",
            self.outcome, self.model, self.heading, self.score
        )
    }
}

/// The verifier names (as the CLI's `--verifier`).
#[pyfunction]
fn verifiers() -> Vec<&'static str> {
    topomap_robust::VERIFIER_NAMES.to_vec()
}

/// Verifies correspondences `pixels_a` ↔ `pixels_b` (`(N, 2)` each) of two images seen by
/// `camera_a` and `camera_b` with the verifier called `verifier` (see `verifiers()`), seeded by
/// `seed`.
#[pyfunction]
#[pyo3(signature = (pixels_a, pixels_b, camera_a, camera_b, verifier="five-point", seed=0))]
fn verify<'py>(
    py: Python<'py>,
    pixels_a: PyReadonlyArray2<'py, f64>,
    pixels_b: PyReadonlyArray2<'py, f64>,
    camera_a: &Camera,
    camera_b: &Camera,
    verifier: &str,
    seed: u64,
) -> PyResult<Verification> {
    let pa: Vec<Point2<f64>> = rows(&pixels_a, 2, "pixels_a")?
        .rows()
        .into_iter()
        .map(|r| Point2::new(r[0], r[1]))
        .collect();
    let pb: Vec<Point2<f64>> = rows(&pixels_b, 2, "pixels_b")?
        .rows()
        .into_iter()
        .map(|r| Point2::new(r[0], r[1]))
        .collect();
    if pa.len() != pb.len() {
        return Err(invalid(format!(
            "pixels_a has {} rows, pixels_b {}",
            pa.len(),
            pb.len()
        )));
    }
    let v = topomap_robust::verifier_by_name(verifier).map_err(|e| {
        py_err(Error::new(
            e.kind(),
            format!(
                "verifier: {e}; known: {}",
                topomap_robust::VERIFIER_NAMES.join(", ")
            ),
        ))
    })?;
    let (ca, cb) = (&camera_a.camera, &camera_b.camera);
    let result = py.detach(|| {
        let data = match v.space() {
            Space::Bearings => Correspondences::from_cameras(ca.as_dyn(), cb.as_dyn(), pa, pb),
            Space::Pixels => Correspondences::from_pixels(pa, pb),
        }?;
        v.verify(&data, seed)
    });
    let result = result.map_err(py_err)?;
    let model = result.model.as_ref();
    let pose = model.and_then(|m| m.pose.as_ref());
    let rotation = pose.map(|p| {
        let m = p.rotation.matrix();
        let a = Array2::from_shape_fn((3, 3), |(i, j)| m[(i, j)]);
        a.into_pyarray(py).unbind()
    });
    let t = pose.map(|p| {
        PyArray1::from_vec(py, vec![p.translation.x, p.translation.y, p.translation.z]).unbind()
    });
    Ok(Verification {
        outcome: outcome_text(result.outcome).to_string(),
        model: model.map(|m| format!("{:?}", m.kind).to_lowercase()),
        rotation,
        t,
        heading: pose.map(|p| p.ground_heading()),
        inliers: PyArray1::from_vec(py, result.inliers.clone()).unbind(),
        residuals: PyArray1::from_vec(py, result.residuals.clone()).unbind(),
        score: result.score,
    })
}

/// A map opened for queries: a map file (SQLite) or `postgresql://…` URL, read as one snapshot.
#[pyclass(module = "topomap", frozen)]
struct Map {
    map: topomap_map::Map,
    edges: Vec<topomap_map::EdgeRecord>,
}

#[pymethods]
impl Map {
    /// Opens and loads the map at `path_or_url` (str or os.PathLike).
    #[staticmethod]
    fn open(py: Python<'_>, path_or_url: &Bound<'_, PyAny>) -> PyResult<Map> {
        let os = py.import("os")?;
        let location: String = os.getattr("fspath")?.call1((path_or_url,))?.extract()?;
        py.detach(|| -> topomap_traits::Result<Map> {
            let store: Box<dyn MapStore> = if topomap_postgres::is_url(&location) {
                Box::new(topomap_postgres::PostgresStore::open_snapshot(&location)?)
            } else {
                let path = std::path::Path::new(&location);
                if !path.exists() {
                    return Err(Error::new(
                        ErrorKind::NotFound,
                        format!("map {location}: no such file"),
                    ));
                }
                Box::new(SqliteStore::open_snapshot(path)?)
            };
            let map = topomap_map::Map::load(&*store)?;
            let edges = store.edges()?;
            Ok(Map { map, edges })
        })
        .map_err(|e| {
            py_err(Error::new(
                e.kind(),
                format!("map {location}: {}", e.message()),
            ))
        })
    }

    fn __len__(&self) -> usize {
        self.map.len()
    }

    /// The images' names, by node id.
    fn names(&self) -> Vec<String> {
        (0..self.map.len() as u32)
            .map(|i| self.map.name(i).to_string())
            .collect()
    }

    /// The edges as records: dicts with `a`, `b` (node ids, a < b), `similarity`, `inliers`,
    /// `tentative`, `outcome`, `kind` and, for a posed edge, `R` and `t`.
    fn edges<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.edges
            .iter()
            .map(|e| {
                let d = PyDict::new(py);
                d.set_item("a", e.a)?;
                d.set_item("b", e.b)?;
                d.set_item("similarity", e.similarity)?;
                d.set_item("tentative", e.tentative)?;
                d.set_item("inliers", e.inliers)?;
                d.set_item("outcome", e.outcome.map(outcome_text))?;
                d.set_item("kind", topomap_traits::store::codec::kind_text(e.kind))?;
                if let Some(p) = &e.pose {
                    let m = p.rotation.matrix();
                    d.set_item(
                        "R",
                        Array2::from_shape_fn((3, 3), |(i, j)| m[(i, j)]).into_pyarray(py),
                    )?;
                    d.set_item(
                        "t",
                        PyArray1::from_vec(
                            py,
                            vec![p.translation.x, p.translation.y, p.translation.z],
                        ),
                    )?;
                }
                Ok(d)
            })
            .collect()
    }

    /// Localizes `features` (seen by `camera`) in the map: a dict with `node` (id or None),
    /// `name`, `similarity` and `inliers`.
    fn localize<'py>(
        &self,
        py: Python<'py>,
        features: &Features,
        camera: &Camera,
    ) -> PyResult<Bound<'py, PyDict>> {
        let found = py
            .detach(|| {
                localize(
                    &self.map,
                    &features.inner,
                    camera.camera.as_dyn(),
                    None,
                    None,
                    None,
                    &LocalizeParams::default(),
                )
            })
            .map_err(py_err)?;
        let d = PyDict::new(py);
        d.set_item("node", found.node)?;
        d.set_item("name", found.node.map(|n| self.map.name(n).to_string()))?;
        d.set_item("similarity", found.similarity)?;
        d.set_item("inliers", found.inliers)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!("Map({} images, {} edges)", self.map.len(), self.edges.len())
    }
}

#[pymodule]
fn _topomap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<Camera>()?;
    m.add_class::<Features>()?;
    m.add_class::<Verification>()?;
    m.add_class::<Map>()?;
    m.add_function(wrap_pyfunction!(extract, m)?)?;
    m.add_function(wrap_pyfunction!(match_features, m)?)?;
    m.add_function(wrap_pyfunction!(verify, m)?)?;
    m.add_function(wrap_pyfunction!(verifiers, m)?)?;
    m.add("TopomapError", py.get_type::<TopomapError>())?;
    m.add("TooFewSamples", py.get_type::<TooFewSamples>())?;
    m.add("Degenerate", py.get_type::<Degenerate>())?;
    m.add("NonFinite", py.get_type::<NonFinite>())?;
    m.add("InvalidParameter", py.get_type::<InvalidParameter>())?;
    m.add("IoError", py.get_type::<IoError>())?;
    m.add("CorruptData", py.get_type::<CorruptData>())?;
    m.add("Unsupported", py.get_type::<Unsupported>())?;
    m.add("NotFound", py.get_type::<NotFound>())?;
    m.add("Busy", py.get_type::<Busy>())?;
    m.add("Conflict", py.get_type::<Conflict>())?;
    Ok(())
}
