"""Maps built from Python: from rendered arrays, from a folder, into a file; and the graph queries
(plan, reduce, cluster, edges as arrays, networkx), each compared with the command-line tool on
the same images."""

import json
import subprocess
import tempfile
import threading
from pathlib import Path

import numpy as np
import pytest

import topomap
from conftest import topomap_bin, write_png

# Rooms of the office the test map covers: the corridor, office N1 and office S1.
ROOMS = (0, 1, 4)


def cli(*args, check=True):
    """The command-line tool's JSON answer (with ``check=False`` also its error answer)."""
    out = subprocess.run(
        [str(topomap_bin()), "--json", "--quiet", *map(str, args)],
        check=check, capture_output=True, text=True,
    ).stdout
    return json.loads(out)


@pytest.fixture(scope="module")
def office(tmp_path_factory):
    """Panoramas of three rooms of the simulator's office, 1.5 m apart, as uint8 arrays and as
    PNG files of one folder, with their poses."""
    sim = topomap.Office()
    poses = [p for p in sim.survey(spacing=1.5, margin=0.4, seed=7) if p[3] in ROOMS]
    folder = tmp_path_factory.mktemp("office")
    views, truth = [], []
    for i, (x, y, theta, room) in enumerate(poses):
        image, pose = sim.render(x, y, theta)
        assert image.dtype == np.float32 and image.shape == (256, 1024)
        assert pose["room"] == room and (pose["x"], pose["y"]) == (x, y)
        gray = np.round(image * 255).astype(np.uint8)
        name = f"pano_{i:03}.png"
        write_png(folder / name, gray)
        views.append((name, gray))
        truth.append(pose)
    assert len(views) >= 20
    return sim, views, truth, folder


@pytest.fixture(scope="module")
def cli_map(office, tmp_path_factory):
    """The command-line tool's map of the office folder."""
    sim, _, _, folder = office
    path = tmp_path_factory.mktemp("cli") / "office.sqlite"
    subprocess.run(
        [str(topomap_bin()), "--quiet", "build", "--images", str(folder), "--camera",
         sim.camera.spec, "--map", str(path)],
        check=True,
    )
    return path


def named_edges(m):
    names = m.names()
    return {
        (names[e["a"]], names[e["b"]]): (e["inliers"], e["tentative"], e["kind"], e["similarity"])
        for e in m.edges()
    }


def test_a_map_built_from_arrays_is_the_command_lines_map_of_the_folder(office, cli_map):
    sim, views, _, _ = office
    m = topomap.build(views, camera=sim.camera, progress=False)
    assert m.location is None and m.skipped == [] and len(m) == len(views)
    rows = cli("edges", "--map", cli_map)["edges"]
    assert len(rows) > len(views)
    theirs = {(r["a"], r["b"]): (r["inliers"], r["tentative"], r["kind"], r["similarity"])
              for r in rows}
    assert named_edges(m) == theirs


def test_a_folder_built_into_a_file_reads_back_and_never_overwrites(office, tmp_path):
    sim, views, _, folder = office
    path = tmp_path / "m.sqlite"
    built = topomap.build(folder, camera=sim.camera.spec, map=path, progress=False)
    assert built.location == str(path) and path.is_file()
    again = topomap.Map.open(path)
    assert again.names() == built.names() == sorted(n for n, _ in views)
    assert named_edges(again) == named_edges(built)
    before = path.read_bytes()
    with pytest.raises(topomap.InvalidParameter, match="m.sqlite"):
        topomap.build(folder, camera=sim.camera, map=path, progress=False)
    assert path.read_bytes() == before


def test_routes_reductions_and_clusters_are_the_command_lines(office, cli_map, tmp_path):
    m = topomap.Map.open(cli_map)
    names = m.names()
    start, goal = names[0], names[-1]
    for planner in topomap.planners():
        mine = m.plan(start, goal, planner=planner)
        theirs = cli("plan", "--map", cli_map, "--from", start, "--to", goal,
                     "--planner", planner)
        assert mine["route"] == theirs["route"] and mine["cost"] == theirs["cost"]
        assert mine["nodes"] == [m.node(n) for n in mine["route"]]
        assert mine["route"][0] == start and mine["route"][-1] == goal
    for reducer in topomap.reducers():
        theirs = cli("reduce", "--map", cli_map, "--reducer", reducer, check=False)
        if "error" in theirs:
            # The exact reducer refuses a component this large, from both.
            assert theirs["error"]["kind"] == "invalid_parameter"
            with pytest.raises(topomap.InvalidParameter, match=theirs["error"]["message"][:20]):
                m.reduce(reducer=reducer)
            continue
        assert m.reduce(reducer=reducer)["kept"] == theirs["kept"]
    for clusterer in topomap.clusterers():
        mine = m.cluster(k=3, clusterer=clusterer, seed=1)
        theirs = cli("cluster", "--map", cli_map, "-k", 3, "--clusterer", clusterer,
                     "--seed", 1)
        assert mine["labels"].dtype == np.uint32 and len(mine["labels"]) == len(m)
        assert {n: int(l) for n, l in zip(names, mine["labels"])} == theirs["labels"]
        assert mine["k"] == theirs["k"] == 3 and mine["ncut"] == theirs["ncut"]


def test_saved_reductions_and_clusters_are_what_the_command_line_reads(office, tmp_path):
    sim, views, _, folder = office
    path = tmp_path / "saved.sqlite"
    m = topomap.build(folder, camera=sim.camera, map=path, progress=False)
    kept = m.reduce(save=True)["kept"]
    labels = m.cluster(k=3, save=True)["labels"]
    name = views[5][0]
    found = cli("localize", "--map", path, "--image", folder / name, "--reduced")
    assert found["node"] in kept
    assert found["cluster"] == int(labels[m.node(found["node"])])
    # An in-memory map keeps what it saves to itself.
    mem = topomap.build(views, camera=sim.camera, progress=False)
    assert mem.reduce(save=True)["kept"] == kept


def test_edges_as_arrays_and_as_a_networkx_graph_agree_with_the_records(cli_map):
    m = topomap.Map.open(cli_map)
    records = m.edges()
    arrays = m.edges(arrays=True)
    assert arrays["a"].dtype == np.uint32 and arrays["similarity"].dtype == np.float64
    assert list(arrays["a"]) == [e["a"] for e in records]
    assert list(arrays["b"]) == [e["b"] for e in records]
    assert list(arrays["similarity"]) == [e["similarity"] for e in records]
    assert list(arrays["inliers"]) == [e["inliers"] for e in records]
    assert list(arrays["posed"]) == ["R" in e for e in records]
    assert arrays["outcome"] == [e["outcome"] for e in records]
    nx = pytest.importorskip("networkx")
    g = m.to_networkx()
    assert isinstance(g, nx.Graph)
    assert g.number_of_nodes() == len(m) and g.number_of_edges() == len(records)
    assert [g.nodes[i]["name"] for i in range(len(m))] == m.names()
    for e in records:
        attrs = g.edges[e["a"], e["b"]]
        assert attrs["weight"] == attrs["similarity"] == e["similarity"]
        assert attrs["inliers"] == e["inliers"] and attrs["outcome"] == e["outcome"]


def test_the_office_renders_through_any_camera_and_refuses_walls():
    sim = topomap.Office()
    pinhole = topomap.Camera.pinhole(fx=500, fy=500, cx=319.5, cy=239.5, width=640, height=480)
    image, pose = sim.render(3.0, 4.5, 0.0, camera=pinhole)
    assert image.shape == (480, 640) and 0.0 <= image.min() < image.max() <= 1.0
    assert pose["room"] == sim.room_at(3.0, 4.5) == 1
    assert sim.room_at(-5.0, -5.0) is None
    with pytest.raises(topomap.InvalidParameter):
        sim.render(-5.0, -5.0, 0.0)
    # Renders are deterministic and release the GIL: two threads give the same image.
    out = [None, None]

    def run(i):
        out[i] = sim.render(3.0, 4.5, 0.5)[0]

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert np.array_equal(out[0], out[1])


def test_kdtree_matching_finds_what_brute_force_finds(office):
    _, views, _, _ = office
    a = topomap.extract(views[0][1], panorama=True)
    b = topomap.extract(views[1][1], panorama=True)
    brute = {tuple(r) for r in topomap.match(a, b)}
    kd = topomap.match(a, b, backend="kdtree")
    assert kd.dtype == np.uint32 and kd.shape[1] == 2
    found = {tuple(r) for r in kd}
    assert len(brute) > 50
    assert len(found & brute) >= 0.9 * len(brute)
    assert (kd[:, 0] < len(a)).all() and (kd[:, 1] < len(b)).all()


def test_bad_arguments_raise_with_the_input_named(office, cli_map, tmp_path):
    sim, views, _, folder = office
    m = topomap.Map.open(cli_map)
    with pytest.raises(topomap.InvalidParameter, match="known"):
        m.reduce(reducer="nonsense")
    with pytest.raises(topomap.InvalidParameter, match="known"):
        m.plan(0, 1, planner="nonsense")
    with pytest.raises(topomap.NotFound, match="nowhere.png"):
        m.plan("nowhere.png", 0)
    with pytest.raises(topomap.NotFound, match="no node 100000"):
        m.plan(0, 100000)
    with pytest.raises(topomap.InvalidParameter, match="at least 1"):
        m.cluster(k=0)
    with pytest.raises(topomap.InvalidParameter, match="more than"):
        m.cluster(k=len(m) + 1)
    with pytest.raises(topomap.InvalidParameter, match="known"):
        topomap.match(topomap.extract(views[0][1]), topomap.extract(views[1][1]),
                      backend="nonsense")
    with pytest.raises(topomap.NotFound, match="missing"):
        topomap.build(tmp_path / "missing", progress=False)
    with pytest.raises(topomap.InvalidParameter, match="not both"):
        topomap.build([folder / views[0][0], views[1]], progress=False)
    with pytest.raises(topomap.InvalidParameter, match="similarity"):
        topomap.build(views[:3], camera=sim.camera, similarity="nonsense", progress=False)
    with pytest.raises(topomap.InvalidParameter, match="camera"):
        topomap.build(views[:3], camera="fisheye:f=1", progress=False)
    with pytest.raises(topomap.TooFewSamples, match="no usable image"):
        topomap.build([("flat.png", np.zeros((256, 1024), np.uint8))], camera=sim.camera,
                      progress=False)
    assert not any(tmp_path.iterdir())


def test_the_folder_example_builds_queries_and_plots(tmp_path, capsys):
    import runpy
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "folder_map.py"
    mod = runpy.run_path(str(example))
    # No folder: the example renders the office itself; the plot goes to the working directory.
    import os

    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        graph, plot = mod["main"](["folder_map.py"])
    finally:
        os.chdir(here)
    printed = capsys.readouterr().out
    assert len(graph) >= 20 and "places" in printed and "route" in printed
    pytest.importorskip("matplotlib")
    plot = tmp_path / plot
    assert plot.is_file() and plot.read_bytes()[:4] == b"\x89PNG"


def test_read_image_is_what_extract_reads(office, tmp_path):
    _, views, _, folder = office
    name, gray = views[0]
    image = topomap.read_image(folder / name)
    assert image.dtype == np.float32 and image.shape == gray.shape
    assert np.array_equal(np.round(image * 255).astype(np.uint8), gray)
    a = topomap.extract(folder / name, panorama=True)
    b = topomap.extract(image, panorama=True)
    assert np.array_equal(a.keypoints, b.keypoints) and np.array_equal(a.descriptors, b.descriptors)
    with pytest.raises(topomap.NotFound, match="absent.png"):
        topomap.read_image(tmp_path / "absent.png")


def test_a_map_built_on_a_server_is_the_same_map(office, postgres):
    sim, views, _, _ = office
    url = postgres("office")
    built = topomap.build(views, camera=sim.camera, map=url, progress=False)
    assert built.location == url
    again = topomap.Map.open(url)
    local = topomap.build(views, camera=sim.camera, progress=False)
    assert again.names() == local.names()
    assert named_edges(again) == named_edges(built) == named_edges(local)
    saved = again.reduce(save=True)["kept"]
    # What was saved is what the command-line tool localizes among.
    name, _ = views[3]
    with tempfile.TemporaryDirectory() as tmp:
        write_png(Path(tmp) / name, views[3][1])
        found = cli("localize", "--map", url, "--image", Path(tmp) / name, "--reduced")
    assert found["node"] in saved
    # A second build onto the same server map is refused and changes nothing.
    with pytest.raises(topomap.InvalidParameter, match="already holds"):
        topomap.build(views[:3], camera=sim.camera, map=url, progress=False)
    assert named_edges(topomap.Map.open(url)) == named_edges(local)
