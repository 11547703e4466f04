//! The native module of the `topomap` Python package (`topomap._topomap`), built with PyO3 and
//! rust-numpy by maturin (`python/pyproject.toml`). The Python package re-exports it.
//!
//! Conventions, as in the Rust crates: pixels `(x, y)` with `x` to the right and `y` down, origin
//! at the centre of the top-left pixel; bearings are unit vectors in the camera frame (`x` right,
//! `y` down, `z` forward); a relative pose maps A's camera frame to B's (`x_b = R x_a + t`, `t`
//! unit length); headings are radians in A's ground plane, left positive.
//!
//! Arrays: keypoints are `(N, 4)` `float32` (x, y, scale, orientation), descriptors `(N, 128)`
//! `uint8`, pixels and bearings `float64`, grey images `(H, W)`. Errors are Python exceptions, one class per
//! `topomap` error kind, all subclasses of `TopomapError`; the heavy calls (extraction, matching,
//! verification, loading and querying a map) release the GIL.
#![allow(clippy::useless_conversion)] // PyO3's macros expand to conversions clippy flags

mod camera;
mod errors;
mod features;
mod map;
mod sim;
mod verify;

use numpy::PyReadonlyArray2;
use numpy::PyUntypedArrayMethods;
use pyo3::prelude::*;

use crate::errors::invalid;

/// An `(N, k)` array's rows, checking the width.
pub(crate) fn rows<'a, T: Copy + numpy::Element>(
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

/// The path or URL of a `str` / `os.PathLike` argument (`os.fspath`).
pub(crate) fn fspath(py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<String> {
    py.import("os")?.getattr("fspath")?.call1((x,))?.extract()
}

/// Whether `x` is a `str` or an `os.PathLike` (else an array or a sequence).
pub(crate) fn is_pathlike(x: &Bound<'_, PyAny>) -> PyResult<bool> {
    Ok(x.is_instance_of::<pyo3::types::PyString>() || x.hasattr("__fspath__")?)
}

/// The verifier names (as the CLI's `--verifier`; `build` also takes `"auto"`).
#[pyfunction]
fn verifiers() -> Vec<&'static str> {
    topomap_robust::VERIFIER_NAMES.to_vec()
}

/// The similarity measure names (as the CLI's `--similarity`; `build` also takes `"auto"`).
#[pyfunction]
fn similarities() -> Vec<&'static str> {
    topomap_graph::similarity::SIMILARITY_NAMES.to_vec()
}

/// The descriptor matcher names (`match(backend=…)`, `build(matcher=…)`).
#[pyfunction]
fn matchers() -> Vec<&'static str> {
    topomap_map::config::MATCHER_NAMES.to_vec()
}

/// The image index names (`build(index=…)`).
#[pyfunction]
fn indexes() -> Vec<&'static str> {
    topomap_map::config::INDEX_NAMES.to_vec()
}

/// The graph reducer names (`Map.reduce`).
#[pyfunction]
fn reducers() -> Vec<&'static str> {
    topomap_graph::registry::REDUCER_NAMES.to_vec()
}

/// The clusterer names (`Map.cluster`).
#[pyfunction]
fn clusterers() -> Vec<&'static str> {
    topomap_graph::registry::CLUSTERER_NAMES.to_vec()
}

/// The planner names (`Map.plan`).
#[pyfunction]
fn planners() -> Vec<&'static str> {
    topomap_graph::registry::PLANNER_NAMES.to_vec()
}

#[pymodule]
fn _topomap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<camera::Camera>()?;
    m.add_class::<features::Features>()?;
    m.add_class::<verify::Verification>()?;
    m.add_class::<map::Map>()?;
    m.add_class::<sim::Office>()?;
    m.add_function(wrap_pyfunction!(features::extract, m)?)?;
    m.add_function(wrap_pyfunction!(features::read_image, m)?)?;
    m.add_function(wrap_pyfunction!(features::match_features, m)?)?;
    m.add_function(wrap_pyfunction!(verify::verify, m)?)?;
    m.add_function(wrap_pyfunction!(map::build, m)?)?;
    m.add_function(wrap_pyfunction!(verifiers, m)?)?;
    m.add_function(wrap_pyfunction!(similarities, m)?)?;
    m.add_function(wrap_pyfunction!(matchers, m)?)?;
    m.add_function(wrap_pyfunction!(indexes, m)?)?;
    m.add_function(wrap_pyfunction!(reducers, m)?)?;
    m.add_function(wrap_pyfunction!(clusterers, m)?)?;
    m.add_function(wrap_pyfunction!(planners, m)?)?;
    errors::register(m)?;
    Ok(())
}
