import math

import numpy as np
import pytest

import topomap

CAM = topomap.Camera.pinhole(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def scene(n=200, seed=0, outliers=0):
    """Points in front of two pinhole cameras: B is A moved 1 m right, 0.2 m forward and turned
    0.1 rad (x_b = R x_a + t)."""
    rng = np.random.default_rng(seed)
    pts = np.column_stack(
        [rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(4, 10, n)]
    )
    r = rot_y(0.1)
    centre_b = np.array([1.0, 0.0, 0.2])
    t = -r @ centre_b
    pa = CAM.project(pts)
    pb = CAM.project(pts @ r.T + t)
    keep = ~(np.isnan(pa).any(1) | np.isnan(pb).any(1))
    pa, pb = pa[keep], pb[keep]
    if outliers:
        pb[:outliers] = rng.uniform([0, 0], [640, 480], (outliers, 2))
    # The outliers spread through the list, as random matches are. (A run of outliers at the
    # start still throws the RANSAC's SPRT off: a known bug of the core, fixed on the branch
    # fix/sprt-evaluation-order, not yet on main.)
    perm = rng.permutation(len(pa))
    return pa[perm], pb[perm], r, t / np.linalg.norm(t), perm < outliers


def test_five_point_recovers_the_pose_and_marks_outliers():
    pa, pb, r, t, wrong = scene(outliers=30)
    v = topomap.verify(pa, pb, CAM, CAM, verifier="five-point", seed=3)
    assert v.outcome == "verified"
    assert v.R.shape == (3, 3) and v.t.shape == (3,)
    angle = math.acos(min(1.0, (np.trace(v.R.T @ r) - 1) / 2))
    assert angle < 1e-3
    assert np.dot(v.t, t) > 0.999
    assert v.inliers.dtype == np.bool_ and v.inliers.shape == (len(pa),)
    assert not v.inliers[wrong].any() and v.inliers[~wrong].mean() > 0.95
    assert v.residuals.shape == (len(pa),)
    # The camera moved right of A: the heading to B is to the right (negative: left positive).
    assert v.heading is not None and v.heading < 0


def test_the_same_seed_gives_the_same_result_and_every_verifier_runs():
    pa, pb, _, _, _ = scene(seed=1, outliers=20)
    a = topomap.verify(pa, pb, CAM, CAM, seed=7)
    b = topomap.verify(pa, pb, CAM, CAM, seed=7)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    assert a.score == b.score
    names = topomap.verifiers()
    assert "five-point" in names and "homography" in names
    for name in names:
        v = topomap.verify(pa, pb, CAM, CAM, verifier=name, seed=0)
        assert v.outcome in {"verified", "planar", "pure_rotation", "too_few_inliers", "degenerate"}


def test_bad_correspondences_raise():
    pa, pb, _, _, _ = scene()
    with pytest.raises(topomap.InvalidParameter, match="known"):
        topomap.verify(pa, pb, CAM, CAM, verifier="seven-point")
    with pytest.raises(topomap.InvalidParameter, match="rows"):
        topomap.verify(pa, pb[:-1], CAM, CAM)
    nan = pa.copy()
    nan[0, 0] = np.nan
    with pytest.raises(topomap.TopomapError):
        topomap.verify(nan, pb, CAM, CAM)
