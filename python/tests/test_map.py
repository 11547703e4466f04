import json
import subprocess

import numpy as np
import pytest

import topomap
from conftest import shared, topomap_bin

TUM_SPEC = "pinhole:fx=535.4,fy=539.2,cx=320.1,cy=247.6"


@pytest.fixture(scope="module")
def tum_map(tmp_path_factory):
    """A map of the 17 real TUM fr3 frames, built by the command-line tool."""
    rgb = shared("tum_fr3_long_office_household_sparse") / "rgb"
    out = tmp_path_factory.mktemp("map") / "tum.sqlite"
    subprocess.run(
        [str(topomap_bin()), "--quiet", "build", "--images", str(rgb), "--camera", TUM_SPEC,
         "--map", str(out)],
        check=True,
    )
    return rgb, out


def test_a_cli_map_reads_the_same_from_python(tum_map):
    rgb, path = tum_map
    m = topomap.Map.open(path)
    names = sorted(p.name for p in rgb.iterdir() if p.suffix == ".png")
    assert len(m) == len(names) and sorted(m.names()) == names
    cli = json.loads(
        subprocess.run(
            [str(topomap_bin()), "--json", "--quiet", "edges", "--map", str(path)],
            check=True, capture_output=True, text=True,
        ).stdout
    )
    rows = cli["edges"]
    edges = m.edges()
    assert len(edges) == len(rows) > 0
    ids = {n: i for i, n in enumerate(m.names())}
    by_pair = {(e["a"], e["b"]): e for e in edges}
    for r in rows:
        e = by_pair[(ids[r["a"]], ids[r["b"]])]
        assert (e["inliers"], e["tentative"], e["kind"]) == (r["inliers"], r["tentative"], r["kind"])
        assert e["similarity"] == r["similarity"]
    posed = [e for e in edges if "R" in e]
    assert posed and all(e["R"].shape == (3, 3) for e in posed)


def test_localize_answers_as_the_command_line(tum_map):
    rgb, path = tum_map
    m = topomap.Map.open(str(path))
    names = m.names()
    cam = topomap.Camera.from_spec(TUM_SPEC, 640, 480)
    for k in (0, len(names) // 2, len(names) - 1):
        image = rgb / names[k]
        found = m.localize(topomap.extract(image), cam)
        cli = json.loads(
            subprocess.run(
                [str(topomap_bin()), "--json", "--quiet", "localize", "--map", str(path),
                 "--image", str(image)],
                check=True, capture_output=True, text=True,
            ).stdout
        )
        assert found["name"] == cli["node"] and found["node"] == names.index(cli["node"])
        assert found["similarity"] == cli["similarity"] and found["inliers"] == cli["inliers"]
        # A map image localizes at a node it overlaps, next to it in the sequence. (Not at its own
        # node: the identical view has no baseline, verifies as a pure rotation and scores 0.)
        assert found["similarity"] > 0 and abs(found["node"] - k) <= 2


def test_opening_what_is_not_a_map_raises(tmp_path):
    with pytest.raises(topomap.NotFound, match="nothing.sqlite"):
        topomap.Map.open(tmp_path / "nothing.sqlite")
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database" * 100)
    with pytest.raises(topomap.CorruptData, match="junk.sqlite"):
        topomap.Map.open(junk)
