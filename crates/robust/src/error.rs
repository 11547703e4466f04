//! The error type of the robust estimators.

use topomap_traits::{ErrorKind, HasErrorKind};

/// Errors of robust estimation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RobustError {
    /// Fewer correspondences than the solver needs.
    #[error("{got} correspondences, {what} needs at least {need}")]
    TooFew {
        /// What needed them.
        what: String,
        /// How many there were.
        got: usize,
        /// How many are needed.
        need: usize,
    },
    /// A non-finite coordinate.
    #[error("correspondence {index} has a non-finite {space} coordinate")]
    NonFinite {
        /// Index of the first bad correspondence.
        index: usize,
        /// `"pixel"` or `"bearing"`.
        space: &'static str,
    },
    /// The data lacks what the solver reads.
    #[error("{what} needs {space} coordinates, which the correspondences lack")]
    MissingSpace {
        /// Which verifier.
        what: String,
        /// `"pixel"` or `"bearing"`.
        space: &'static str,
    },
    /// The data has no angular resolution to convert a pixel threshold.
    #[error(
        "{0} works on bearings and needs the angular resolution (radians per pixel) of the correspondences"
    )]
    MissingResolution(String),
    /// A parameter out of range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// An unknown verifier name.
    #[error(
        "unknown verifier '{0}' (known: eight-point, eight-point-essential, planar, homography, five-point)"
    )]
    UnknownVerifier(String),
}

impl HasErrorKind for RobustError {
    fn kind(&self) -> ErrorKind {
        match self {
            RobustError::TooFew { .. } => ErrorKind::TooFewSamples,
            RobustError::NonFinite { .. } => ErrorKind::NonFinite,
            RobustError::MissingSpace { .. } | RobustError::MissingResolution(_) => {
                ErrorKind::Unsupported
            }
            RobustError::InvalidParameter(_) | RobustError::UnknownVerifier(_) => {
                ErrorKind::InvalidParameter
            }
        }
    }
}

impl From<RobustError> for topomap_traits::Error {
    fn from(e: RobustError) -> Self {
        topomap_traits::Error::wrap(e)
    }
}
