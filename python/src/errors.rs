//! The Python exceptions: one class per topomap error kind, all subclasses of `TopomapError`.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use topomap_traits::{Error, ErrorKind, HasErrorKind};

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
pub(crate) fn py_err(e: Error) -> PyErr {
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
pub(crate) fn kind_err<E: HasErrorKind + std::fmt::Display>(e: E) -> PyErr {
    py_err(Error::new(e.kind(), e.to_string()))
}

pub(crate) fn invalid(message: impl Into<String>) -> PyErr {
    InvalidParameter::new_err(message.into())
}

/// Adds every exception class to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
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
