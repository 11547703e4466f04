"""Two views, step by step: SIFT features, ratio-test matches, the relative pose.

    python examples/two_views.py A.png B.png "pinhole:fx=535.4,fy=539.2,cx=320.1,cy=247.6"

Without arguments it makes two views of a synthetic scene (one texture seen shifted) and
verifies them with the homography verifier, which fits a planar scene.
"""

import sys

import numpy as np

import topomap


def synthetic():
    rng = np.random.default_rng(0)
    big = np.full((520, 680), 128, dtype=np.uint8)
    for _ in range(400):
        y, x, r = rng.integers(0, 520), rng.integers(0, 680), rng.integers(3, 12)
        big[max(0, y - r) : y + r, max(0, x - r) : x + r] = rng.integers(0, 255)
    return big[:480, :640], big[40:520, 40:680]


def main(argv):
    if len(argv) == 4:
        a, b, spec = argv[1], argv[2], argv[3]
        verifier = "five-point"
    else:
        a, b = synthetic()
        spec, verifier = "pinhole:fx=500,fy=500,cx=320,cy=240", "homography"
    fa, fb = topomap.extract(a), topomap.extract(b)
    print(f"features: {len(fa)} and {len(fb)}")
    m = topomap.match(fa, fb)
    print(f"ratio-test matches: {len(m)}")
    cam = topomap.Camera.from_spec(spec, 640, 480)
    pa = fa.keypoints[m[:, 0], :2].astype(np.float64)
    pb = fb.keypoints[m[:, 1], :2].astype(np.float64)
    v = topomap.verify(pa, pb, cam, cam, verifier=verifier, seed=0)
    print(f"{v.outcome} ({v.model}): {int(v.inliers.sum())} of {len(m)} matches are inliers")
    if v.R is not None:
        print("R =", np.array2string(v.R, precision=4), "t =", np.round(v.t, 4))
        print(f"heading to B: {v.heading:+.4f} rad (left positive)")
    return v


if __name__ == "__main__":
    main(sys.argv)
