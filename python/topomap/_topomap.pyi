"""Type stubs of the native module (see the package docs for the conventions)."""

import os
from typing import Any, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

class TopomapError(Exception): ...
class TooFewSamples(TopomapError): ...
class Degenerate(TopomapError): ...
class NonFinite(TopomapError): ...
class InvalidParameter(TopomapError): ...
class IoError(TopomapError): ...
class CorruptData(TopomapError): ...
class Unsupported(TopomapError): ...
class NotFound(TopomapError): ...
class Busy(TopomapError): ...
class Conflict(TopomapError): ...

class Camera:
    """A camera model with its image size."""

    @staticmethod
    def from_spec(spec: str, width: int, height: int) -> "Camera": ...
    @staticmethod
    def pinhole(
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        k1: float = 0.0,
        k2: float = 0.0,
        k3: float = 0.0,
        p1: float = 0.0,
        p2: float = 0.0,
    ) -> "Camera": ...
    @staticmethod
    def cylindrical(
        f: float, width: int, height: int, cy: Optional[float] = None, u0: Optional[float] = None
    ) -> "Camera": ...
    @staticmethod
    def equirect(width: int, height: int) -> "Camera": ...
    @property
    def spec(self) -> str: ...
    @property
    def model(self) -> str: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    def bearing(self, pixels: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Unit bearings (N, 3) of pixels (N, 2)."""
    def project(self, directions: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Pixels (N, 2) of directions (N, 3); NaN where the camera cannot see them."""

class Features:
    """SIFT features of an image."""

    @property
    def keypoints(self) -> npt.NDArray[np.float32]:
        """(N, 4): x, y, scale (pixels), orientation (radians)."""
    @property
    def descriptors(self) -> npt.NDArray[np.uint8]:
        """(N, 128)."""
    def __len__(self) -> int: ...

class Verification:
    outcome: str
    model: Optional[str]
    R: Optional[npt.NDArray[np.float64]]
    t: Optional[npt.NDArray[np.float64]]
    heading: Optional[float]
    inliers: npt.NDArray[np.bool_]
    residuals: npt.NDArray[np.float64]
    score: float

class Map:
    """A map: opened from a file or a postgresql:// URL (one snapshot), or made by build()."""

    @staticmethod
    def open(path_or_url: Union[str, "os.PathLike[str]"]) -> "Map": ...
    def __len__(self) -> int: ...
    @property
    def location(self) -> Optional[str]: ...
    @property
    def skipped(self) -> list[tuple[str, str]]: ...
    def names(self) -> list[str]: ...
    def node(self, name: Union[str, int]) -> int: ...
    def edges(self, arrays: bool = False) -> Any:
        """A list of edge records (dicts), or with arrays=True a dict of numpy arrays."""
    def to_networkx(self) -> Any:
        """A networkx.Graph (needs networkx)."""
    def localize(
        self, features: Features, camera: Camera, exclude: Optional[Union[str, int]] = None
    ) -> dict[str, Any]: ...
    def plan(
        self, start: Union[str, int], goal: Union[str, int], planner: str = "dijkstra"
    ) -> dict[str, Any]: ...
    def reduce(self, reducer: str = "greedy-pruned", save: bool = False) -> dict[str, Any]: ...
    def cluster(
        self,
        k: Optional[int] = None,
        clusterer: str = "ncut-recursive",
        seed: int = 0,
        save: bool = False,
    ) -> dict[str, Any]: ...

class Office:
    """The simulator's built-in office: render(x, y, theta) -> (image, pose)."""

    def __init__(self) -> None: ...
    @property
    def rooms(self) -> list[dict[str, Any]]: ...
    @property
    def camera(self) -> Camera: ...
    def room_at(self, x: float, y: float) -> Optional[int]: ...
    def survey(
        self, spacing: float = 1.0, margin: float = 0.4, seed: Optional[int] = None
    ) -> list[tuple[float, float, float, int]]: ...
    def render(
        self,
        x: float,
        y: float,
        theta: float,
        camera: Optional[Camera] = None,
        supersample: int = 2,
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]: ...

def build(
    images: Union[
        str,
        "os.PathLike[str]",
        Sequence[Union[str, "os.PathLike[str]"]],
        Sequence[tuple[str, npt.NDArray[Any]]],
    ],
    camera: Optional[Union[Camera, str]] = None,
    map: Optional[Union[str, "os.PathLike[str]"]] = None,
    *,
    verifier: str = "auto",
    similarity: str = "auto",
    matcher: str = "brute",
    index: str = "vocabtree",
    candidates: int = 12,
    transitive: int = 0,
    ratio: float = 0.8,
    seed: int = 0,
    progress: bool = True,
) -> Map:
    """Builds a map of a folder, a list of image paths or (name, grey array) pairs."""

def extract(
    image: Union[npt.NDArray[Any], str, "os.PathLike[str]"], panorama: bool = False
) -> Features:
    """SIFT features of a grey image (uint8, uint16 or float32 in [0, 1]) or an image file."""

def read_image(path: Union[str, "os.PathLike[str]"]) -> npt.NDArray[np.float32]:
    """The grey image of a file (float32 (H, W) in [0, 1]), loaded as extract() loads it."""

def match(
    a: Features, b: Features, ratio: float = 0.8, mutual: bool = False, backend: str = "brute"
) -> npt.NDArray[np.uint32]:
    """Ratio-test matches (M, 2): index in a, index in b."""

def verify(
    pixels_a: npt.NDArray[np.float64],
    pixels_b: npt.NDArray[np.float64],
    camera_a: Camera,
    camera_b: Camera,
    verifier: str = "five-point",
    seed: int = 0,
) -> Verification:
    """Verifies correspondences (N, 2) ↔ (N, 2) of two images."""

def verifiers() -> list[str]:
    """The verifier names."""

def similarities() -> list[str]:
    """The similarity measure names."""

def matchers() -> list[str]:
    """The descriptor matcher names."""

def indexes() -> list[str]:
    """The image index names."""

def reducers() -> list[str]:
    """The graph reducer names."""

def clusterers() -> list[str]:
    """The clusterer names."""

def planners() -> list[str]:
    """The planner names."""
