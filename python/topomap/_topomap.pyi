"""Type stubs of the native module (see the package docs for the conventions)."""

import os
from typing import Any, Optional, Union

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
    """A map opened for queries (a file, or a postgresql:// URL), read as one snapshot."""

    @staticmethod
    def open(path_or_url: Union[str, "os.PathLike[str]"]) -> "Map": ...
    def __len__(self) -> int: ...
    def names(self) -> list[str]: ...
    def edges(self) -> list[dict[str, Any]]: ...
    def localize(self, features: Features, camera: Camera) -> dict[str, Any]: ...

def extract(
    image: Union[npt.NDArray[Any], str, "os.PathLike[str]"], panorama: bool = False
) -> Features:
    """SIFT features of a grey image (uint8, uint16 or float32 in [0, 1]) or an image file."""

def match(
    a: Features, b: Features, ratio: float = 0.8, mutual: bool = False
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
