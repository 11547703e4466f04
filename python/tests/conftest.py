"""Shared helpers of the Python tests: paths, a PNG writer (no imaging library needed), and a
synthetic textured image."""

import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "data"


def shared(sub: str) -> Path:
    """The folder ``sub`` of ``../shared/data``; skips the test (with a message) when absent."""
    d = SHARED / sub
    if not d.is_dir():
        pytest.skip(f"../shared/data/{sub} is absent")
    return d


def topomap_bin() -> Path:
    """The ``topomap`` command-line tool of this workspace (``TOPOMAP_BIN``, else
    ``target/release/topomap``); the tests that compare with it fail without it."""
    p = Path(os.environ.get("TOPOMAP_BIN", ROOT / "target" / "release" / "topomap"))
    assert p.is_file(), f"{p} not found: build it with `cargo build --release -p topomap-cli`"
    return p


def write_png(path: Path, image: np.ndarray) -> None:
    """Writes a 2-D uint8 array as an 8-bit grey PNG."""
    h, w = image.shape
    raw = b"".join(b"\x00" + image[y].astype(np.uint8).tobytes() for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )
    path.write_bytes(png)


def texture(height: int, width: int, seed: int) -> np.ndarray:
    """A blob texture (uint8) with corners and blobs SIFT finds: random squares and discs."""
    rng = np.random.default_rng(seed)
    img = np.full((height, width), 128.0)
    yy, xx = np.mgrid[0:height, 0:width]
    for _ in range(height * width // 900):
        y, x = rng.integers(0, height), rng.integers(0, width)
        r = rng.integers(3, 12)
        v = rng.uniform(0, 255)
        if rng.random() < 0.5:
            img[max(0, y - r) : y + r, max(0, x - r) : x + r] = v
        else:
            img[(yy - y) ** 2 + (xx - x) ** 2 <= r * r] = v
    return img.astype(np.uint8)
