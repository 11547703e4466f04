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


def _server_bindir():
    """The folder of PostgreSQL's ``initdb`` and ``pg_ctl`` (PATH, ``pg_config``, Debian's
    ``/usr/lib/postgresql/<version>/bin``), or None."""
    import glob
    import shutil
    import subprocess

    if shutil.which("initdb") and shutil.which("pg_ctl"):
        return Path(shutil.which("initdb")).parent
    try:
        out = subprocess.run(["pg_config", "--bindir"], capture_output=True, text=True)
        if out.returncode == 0 and (Path(out.stdout.strip()) / "initdb").is_file():
            return Path(out.stdout.strip())
    except FileNotFoundError:
        pass
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"),
                   key=lambda p: int(Path(p).parts[-3]) if Path(p).parts[-3].isdigit() else 0)
    return Path(found[-1]).parent if found else None


@pytest.fixture(scope="session")
def postgres():
    """A throwaway PostgreSQL server (initdb + pg_ctl into a temporary folder, Unix socket only;
    as root the server runs as the user ``postgres``, as the Rust tests' ``TempServer`` does).
    Yields a function ``url(map_name)``. Skips when the machine has no server, unless
    ``TOPOMAP_REQUIRE_POSTGRES`` is set (as in CI), where it fails."""
    import subprocess
    import urllib.parse

    bindir = _server_bindir()
    if bindir is None:
        if os.environ.get("TOPOMAP_REQUIRE_POSTGRES"):
            pytest.fail("no PostgreSQL server binaries (apt-get install postgresql)")
        pytest.skip("no PostgreSQL server binaries (apt-get install postgresql)")
    import shutil
    import tempfile

    # Directly in the temporary folder: pytest's own folders are private to this user.
    d = Path(tempfile.mkdtemp(prefix="topomap-pg-python-"))
    as_postgres = os.geteuid() == 0
    if as_postgres:
        subprocess.run(["chown", "postgres:postgres", str(d)], check=True)

    def run(program, *args):
        cmd = [str(bindir / program), *args]
        if as_postgres:
            cmd = ["runuser", "-u", "postgres", "--", *cmd]
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=d)
        assert out.returncode == 0, f"{program} failed: {out.stdout}{out.stderr}"

    data = str(d / "data")
    run("initdb", "-D", data, "-U", "postgres", "--auth=trust", "-E", "UTF8", "--no-sync",
        "--no-instructions")
    options = f"-k {d} -c listen_addresses='' -F"
    run("pg_ctl", "-D", data, "-l", str(d / "log"), "-w", "-t", "60", "-o", options, "start")
    host = urllib.parse.quote(str(d), safe="")
    try:
        yield lambda name: f"postgresql://postgres@{host}/postgres?map={name}"
    finally:
        run("pg_ctl", "-D", data, "-w", "-m", "fast", "stop")
        shutil.rmtree(d, ignore_errors=True)
