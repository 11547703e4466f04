"""topomap: appearance-based topological mapping, localization and navigation from images.

The Rust core from Python: cameras, SIFT features, ratio-test matching, two-view verification,
maps (build, open, localize, plan, reduce, cluster, networkx) and the simulator's office, numpy
arrays in and out. Every component is chosen by its registry name, as in the command-line tool:
``verifiers()``, ``similarities()``, ``matchers()``, ``indexes()``, ``reducers()``,
``clusterers()``, ``planners()``.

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
    Office,
    TooFewSamples,
    TopomapError,
    Unsupported,
    Verification,
    build,
    clusterers,
    extract,
    indexes,
    matchers,
    planners,
    read_image,
    reducers,
    similarities,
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
    "Office",
    "TooFewSamples",
    "TopomapError",
    "Unsupported",
    "Verification",
    "build",
    "clusterers",
    "extract",
    "indexes",
    "match",
    "matchers",
    "planners",
    "read_image",
    "reducers",
    "similarities",
    "verifiers",
    "verify",
]
