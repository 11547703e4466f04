"""A map of a folder of images, notebook style: extract, verify one pair, build the map, prune it,
find its rooms, plan a route, and plot the graph.

    python examples/folder_map.py [FOLDER --camera "CAMERA SPEC"] [--out OUT.png]

Without a folder it first renders panoramas of the simulator's office into a temporary folder
(and plots them at their true positions). The plot needs matplotlib; without it the example says
so and still builds and queries the map.
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import topomap


def render_office(folder: Path):
    """Panoramas 1.5 m apart in the corridor and two offices, as PNG files; returns the camera
    and each file's (x, y) position."""
    sim = topomap.Office()
    positions = {}
    for i, (x, y, theta, room) in enumerate(sim.survey(spacing=1.5, seed=7)):
        if room not in (0, 1, 4):
            continue
        image, _ = sim.render(x, y, theta)
        name = f"pano_{i:03}.png"
        write_png(folder / name, np.round(image * 255).astype(np.uint8))
        positions[name] = (x, y)
    return sim.camera, positions


def write_png(path: Path, gray):
    """An 8-bit grey PNG, with only the standard library."""
    import struct
    import zlib

    h, w = gray.shape
    raw = b"".join(b"\x00" + gray[y].tobytes() for y in range(h))

    def chunk(kind, data):
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
                     + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def main(argv):
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", help="images (default: render the office)")
    parser.add_argument("--camera", help="camera spec of the folder's images")
    parser.add_argument("--out", default="folder_map.png", help="the plot (PNG)")
    args = parser.parse_args(argv[1:])
    tmp = None
    if args.folder:
        if not args.camera:
            parser.error("a folder needs --camera")
        folder, camera, positions = Path(args.folder), args.camera, None
    else:
        tmp = tempfile.TemporaryDirectory()
        folder = Path(tmp.name)
        camera, positions = render_office(folder)
    out = Path(args.out)
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in {".png", ".jpg", ".jpeg"})
    panorama = not str(camera if isinstance(camera, str) else camera.spec).startswith("pinhole")

    # 1. Two neighbouring images: features, matches, the relative pose.
    fa, fb = topomap.extract(files[0], panorama=panorama), topomap.extract(files[1], panorama=panorama)
    m = topomap.match(fa, fb)
    if isinstance(camera, str):
        h, w = topomap.read_image(files[0]).shape
        cam = topomap.Camera.from_spec(camera, w, h)
    else:
        cam = camera
    pa = fa.keypoints[m[:, 0], :2].astype(np.float64)
    pb = fb.keypoints[m[:, 1], :2].astype(np.float64)
    v = topomap.verify(pa, pb, cam, cam, verifier="planar" if panorama else "five-point")
    print(f"{files[0].name} → {files[1].name}: {len(fa)}/{len(fb)} features, {len(m)} matches, "
          f"{v.outcome} with {int(v.inliers.sum())} inliers, heading {v.heading}")

    # 2. The map of the folder, pruned and clustered.
    graph = topomap.build(folder, camera=cam, progress=False)
    print(f"map: {len(graph)} images, {len(graph.edges())} edges, skipped {graph.skipped}")
    kept = graph.reduce()["kept"]
    places = graph.cluster()  # the number of rooms chosen by the clusterer
    print(f"reduced to {len(kept)} images; {places['k']} places (Ncut {places['ncut']:.3f})")
    names = graph.names()
    route = graph.plan(names[0], names[-1])
    print(f"route {names[0]} → {names[-1]}: {len(route['route'])} images, cost {route['cost']:.3f}")

    # 3. The plot: true positions when the images were rendered, else a spring layout.
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return graph, None
    if positions is not None:
        xy = np.array([positions[n] for n in names])
    else:
        import networkx as nx

        layout = nx.spring_layout(graph.to_networkx(), seed=0)
        xy = np.array([layout[i] for i in range(len(graph))])
    e = graph.edges(arrays=True)
    fig, ax = plt.subplots(figsize=(10, 5))
    for a, b, s in zip(e["a"], e["b"], e["similarity"]):
        ax.plot(*xy[[a, b]].T, color="0.6", lw=0.5 + 2 * s / e["similarity"].max(), zorder=1)
    path = np.array(route["nodes"])
    ax.plot(*xy[path].T, color="tab:red", lw=2.5, zorder=2, label="route (dijkstra)")
    ax.scatter(*xy.T, c=places["labels"], cmap="tab10", s=30, zorder=3)
    kept_ids = [graph.node(n) for n in kept]
    ax.scatter(*xy[kept_ids].T, facecolors="none", edgecolors="k", s=90, zorder=4,
               label="reduced map (CDS)")
    ax.set_aspect("equal")
    ax.legend(loc="upper right")
    ax.set_title(f"{len(graph)} images, {len(e['a'])} edges, {places['k']} places")
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
    print(f"plot: {out}")
    if tmp is not None:
        tmp.cleanup()
    return graph, out


if __name__ == "__main__":
    main(sys.argv)
