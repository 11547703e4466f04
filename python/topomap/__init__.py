"""topomap: appearance-based topological mapping, localization and navigation from images.

The Rust core from Python: cameras, SIFT features, ratio-test matching, two-view verification
and maps, numpy arrays in and out.

Conventions (as in the Rust crates): pixels ``(x, y)``, ``x`` right and ``y`` down, origin at the
centre of the top-left pixel; bearings are unit vectors in the camera frame (``x`` right, ``y``
down, ``z`` forward); a relative pose maps A's camera frame to B's (``x_b = R x_a + t``, ``t``
of unit length); headings are radians in A's ground plane, left positive.

Every error is a subclass of :class:`TopomapError` named after its kind
(:class:`InvalidParameter`, :class:`CorruptData`, ...); the heavy calls release the GIL.
"""

from ._topomap import (
    Busy,
    Camera,
    Conflict,
    CorruptData,
    Degenerate,
    Features,
    InvalidParameter,
    IoError,
    Map,
    NonFinite,
    NotFound,
    TooFewSamples,
    TopomapError,
    Unsupported,
    Verification,
    extract,
    verifiers,
    verify,
)
from ._topomap import match as match  # noqa: A001 (the name users expect)

__all__ = [
    "Busy",
    "Camera",
    "Conflict",
    "CorruptData",
    "Degenerate",
    "Features",
    "InvalidParameter",
    "IoError",
    "Map",
    "NonFinite",
    "NotFound",
    "TooFewSamples",
    "TopomapError",
    "Unsupported",
    "Verification",
    "extract",
    "match",
    "verifiers",
    "verify",
]
