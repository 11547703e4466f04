//! The error type of the geometry crate.

use topomap_traits::{ErrorKind, HasErrorKind};

/// Errors of camera models and solvers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// A non-finite input value.
    #[error("non-finite input: {0}")]
    NonFinite(String),
    /// A parameter out of range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// An iteration did not converge or the input has no solution.
    #[error("degenerate: {0}")]
    Degenerate(String),
    /// Too few points.
    #[error("too few points: {0}")]
    TooFew(String),
}

impl HasErrorKind for GeometryError {
    fn kind(&self) -> ErrorKind {
        match self {
            GeometryError::NonFinite(_) => ErrorKind::NonFinite,
            GeometryError::InvalidParameter(_) => ErrorKind::InvalidParameter,
            GeometryError::Degenerate(_) => ErrorKind::Degenerate,
            GeometryError::TooFew(_) => ErrorKind::TooFewSamples,
        }
    }
}

impl From<GeometryError> for topomap_traits::Error {
    fn from(e: GeometryError) -> Self {
        topomap_traits::Error::wrap(e)
    }
}
