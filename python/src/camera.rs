//! Cameras: a model with its image size, from a spec string or keyword arguments.

use nalgebra::{Point2, Vector3};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use topomap_geometry::camera::AnyCamera;
use topomap_geometry::camera_spec::CameraSpec;
use topomap_traits::{Error, HasErrorKind};

use crate::errors::{invalid, kind_err, py_err};
use crate::rows;

/// A camera model with its image size: `Camera.from_spec("pinhole:fx=…", width, height)`,
/// `Camera.pinhole(…)`, `Camera.cylindrical(…)`, `Camera.equirect(…)`.
#[pyclass(module = "topomap", frozen)]
pub(crate) struct Camera {
    pub(crate) spec: CameraSpec,
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) camera: AnyCamera,
}

impl Camera {
    pub(crate) fn make(spec: CameraSpec, width: u32, height: u32) -> PyResult<Camera> {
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
