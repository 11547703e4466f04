//! Two-view verification of correspondences with any registered verifier.

use nalgebra::Point2;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use topomap_traits::store::codec::outcome_text;
use topomap_traits::two_view::Correspondences;
use topomap_traits::{Error, HasErrorKind, Space, Verifier};

use crate::camera::Camera;
use crate::errors::{invalid, py_err};
use crate::rows;

/// The result of [`verify`]: `outcome` (`"verified"`, `"planar"`, `"pure_rotation"`,
/// `"too_few_inliers"`, `"degenerate"`), `model` (`"essential"`, `"fundamental"`,
/// `"homography"`, … or None), `R` (3×3) and `t` (unit 3-vector) of the pose from A's camera
/// frame to B's when the model has one, `heading` (radians, left positive) towards B in A's
/// ground plane, `inliers` (bool, one per correspondence), `residuals` (pixels), `score`.
#[pyclass(module = "topomap", frozen, get_all)]
pub(crate) struct Verification {
    /// `"verified"`, `"planar"`, `"pure_rotation"`, `"too_few_inliers"` or `"degenerate"`.
    outcome: String,
    /// The model kind (`"essential"`, `"fundamental"`, `"homography"`, …), or None.
    model: Option<String>,
    /// Rotation (3×3) from A's camera frame to B's, when the model has a pose.
    #[pyo3(name = "R")]
    rotation: Option<Py<PyArray2<f64>>>,
    /// Unit translation (3,) from A's camera frame to B's, when the model has a pose.
    t: Option<Py<PyArray1<f64>>>,
    /// Heading towards B in A's ground plane, radians, left positive; None without a pose.
    heading: Option<f64>,
    /// One bool per correspondence: an inlier of the model.
    inliers: Py<PyArray1<bool>>,
    /// One residual per correspondence, pixels.
    residuals: Py<PyArray1<f64>>,
    /// The verifier's score (MSAC or inlier count).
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

/// Verifies correspondences `pixels_a` ↔ `pixels_b` (`(N, 2)` each) of two images seen by
/// `camera_a` and `camera_b` with the verifier called `verifier` (see `verifiers()`), seeded by
/// `seed`.
#[pyfunction]
#[pyo3(signature = (pixels_a, pixels_b, camera_a, camera_b, verifier="five-point", seed=0))]
pub(crate) fn verify<'py>(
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
