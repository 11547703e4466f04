//! The shared error type of the pipeline traits and the [`ErrorKind`] every crate maps its errors to.

use std::fmt;

/// What went wrong, independent of which crate noticed it.
///
/// Every crate has its own error enum (thiserror); each variant maps to one of these kinds so that a
/// caller can react to a class of failure without knowing the crate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// Fewer samples (correspondences, descriptors, images, nodes) than the algorithm needs.
    TooFewSamples,
    /// The input is degenerate for the algorithm (all points identical, collinear, zero-length
    /// bearings, a singular system).
    Degenerate,
    /// The input contains NaN or infinite values.
    NonFinite,
    /// A parameter is out of range or inconsistent with the input.
    InvalidParameter,
    /// Reading or writing a file or other resource failed.
    Io,
    /// Stored data is corrupt: bad checksum, bad version, truncated.
    CorruptData,
    /// The operation is not supported by this implementation (for example a pixel-space verifier given
    /// bearings only).
    Unsupported,
    /// A requested item (image, node, file) does not exist.
    NotFound,
    /// The resource is in use by someone else (a map another writer holds); trying again later
    /// may succeed.
    Busy,
    /// The data changed since the caller read it (another writer committed first): read again
    /// and retry.
    Conflict,
}

impl ErrorKind {
    /// The kind of a failed file or folder operation: [`ErrorKind::NotFound`] when it does not
    /// exist, [`ErrorKind::Io`] otherwise. (`From<std::io::Error>` keeps every I/O error `Io`.)
    ///
    /// ```
    /// use topomap_traits::ErrorKind;
    /// let missing = std::fs::File::open("/no/such/file").unwrap_err();
    /// assert_eq!(ErrorKind::of_io(&missing), ErrorKind::NotFound);
    /// ```
    pub fn of_io(e: &std::io::Error) -> ErrorKind {
        if e.kind() == std::io::ErrorKind::NotFound {
            ErrorKind::NotFound
        } else {
            ErrorKind::Io
        }
    }

    /// A stable snake_case name for machine-readable reports (`"invalid_parameter"`,
    /// `"corrupt_data"`, …).
    pub fn name(&self) -> &'static str {
        match self {
            ErrorKind::TooFewSamples => "too_few_samples",
            ErrorKind::Degenerate => "degenerate",
            ErrorKind::NonFinite => "non_finite",
            ErrorKind::InvalidParameter => "invalid_parameter",
            ErrorKind::Io => "io",
            ErrorKind::CorruptData => "corrupt_data",
            ErrorKind::Unsupported => "unsupported",
            ErrorKind::NotFound => "not_found",
            ErrorKind::Busy => "busy",
            ErrorKind::Conflict => "conflict",
        }
    }
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            ErrorKind::TooFewSamples => "too few samples",
            ErrorKind::Degenerate => "degenerate input",
            ErrorKind::NonFinite => "non-finite value",
            ErrorKind::InvalidParameter => "invalid parameter",
            ErrorKind::Io => "I/O error",
            ErrorKind::CorruptData => "corrupt data",
            ErrorKind::Unsupported => "unsupported",
            ErrorKind::NotFound => "not found",
            ErrorKind::Busy => "busy",
            ErrorKind::Conflict => "conflict",
        };
        f.write_str(s)
    }
}

/// Anything that can say which [`ErrorKind`] it is.
pub trait HasErrorKind {
    /// The kind of this error.
    fn kind(&self) -> ErrorKind;
}

/// The error type of the object-safe pipeline traits: a kind, a message naming the bad input, and the
/// lower-level error it came from (if any).
#[derive(Debug)]
pub struct Error {
    kind: ErrorKind,
    message: String,
    input: Option<String>,
    source: Option<Box<dyn std::error::Error + Send + Sync + 'static>>,
}

impl Error {
    /// A new error of `kind` with a message that names the bad input.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Error {
            kind,
            message: message.into(),
            input: None,
            source: None,
        }
    }

    /// Wraps a lower-level error, keeping its kind and message.
    pub fn wrap<E>(err: E) -> Self
    where
        E: std::error::Error + HasErrorKind + Send + Sync + 'static,
    {
        Error {
            kind: err.kind(),
            message: err.to_string(),
            input: None,
            source: Some(Box::new(err)),
        }
    }

    /// Shorthand for [`ErrorKind::TooFewSamples`].
    pub fn too_few(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::TooFewSamples, message)
    }

    /// Shorthand for [`ErrorKind::NonFinite`].
    pub fn non_finite(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::NonFinite, message)
    }

    /// Shorthand for [`ErrorKind::InvalidParameter`].
    pub fn invalid(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidParameter, message)
    }

    /// Shorthand for [`ErrorKind::Degenerate`].
    pub fn degenerate(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Degenerate, message)
    }

    /// The message (without the kind).
    pub fn message(&self) -> &str {
        &self.message
    }

    /// The same error, naming `input` as the bad input (a file path, a flag with its value, an
    /// image name) for machine-readable reports; the message is unchanged. A later call replaces
    /// an earlier one only when there was none (the innermost input wins).
    pub fn with_input(mut self, input: impl Into<String>) -> Self {
        if self.input.is_none() {
            self.input = Some(input.into());
        }
        self
    }

    /// The bad input, if the code that raised or passed on the error named one
    /// ([`Error::with_input`]).
    pub fn input(&self) -> Option<&str> {
        self.input.as_deref()
    }
}

impl HasErrorKind for Error {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.kind, self.message)
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_ref()
            .map(|e| e.as_ref() as &(dyn std::error::Error + 'static))
    }
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error {
            kind: ErrorKind::Io,
            message: e.to_string(),
            input: None,
            source: Some(Box::new(e)),
        }
    }
}

/// Result with the shared [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_kind_and_message() {
        let e = Error::too_few("3 correspondences, need 5");
        assert_eq!(e.kind(), ErrorKind::TooFewSamples);
        assert_eq!(e.to_string(), "too few samples: 3 correspondences, need 5");
    }

    #[test]
    fn the_innermost_input_is_kept() {
        let e = Error::invalid("ratio 2")
            .with_input("--ratio 2")
            .with_input("build");
        assert_eq!(e.input(), Some("--ratio 2"));
        assert_eq!(e.kind().name(), "invalid_parameter");
        assert_eq!(Error::invalid("x").input(), None);
    }

    #[test]
    fn io_errors_keep_their_source() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "map.sqlite");
        let e: Error = io.into();
        assert_eq!(e.kind(), ErrorKind::Io);
        assert!(std::error::Error::source(&e).is_some());
    }
}
