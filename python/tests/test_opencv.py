"""Side by side with OpenCV's Python pipeline (SIFT, BFMatcher with Lowe's ratio,
findEssentialMat + recoverPose) on real TUM fr3 frames with motion-capture poses."""

import math

import numpy as np
import pytest

import topomap
from conftest import shared

cv2 = pytest.importorskip("cv2", reason="opencv-python-headless is not installed")

K = np.array([[535.4, 0.0, 320.1], [0.0, 539.2, 247.6], [0.0, 0.0, 1.0]])


def quat_to_matrix(qx, qy, qz, qw):
    x, y, z, w = qx, qy, qz, qw
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def frames():
    d = shared("tum_fr3_long_office_household_sparse")
    out = []
    for line in (d / "rgb_with_gt_pose.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        f = line.split()
        out.append((d / f[1], np.array(list(map(float, f[3:6]))), quat_to_matrix(*map(float, f[6:10]))))
    return out


def angle(r):
    return math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2)))


@pytest.mark.parametrize("i,j", [(0, 1), (3, 4), (8, 9)])
def test_topomap_and_opencv_agree_with_the_motion_capture(i, j):
    fs = frames()
    (pa, ca, ra), (pb, cb, rb) = fs[i], fs[j]
    # x_b = R x_a + t: R = R_wb^T R_wa, t along R_wb^T (c_a - c_b).
    r_true = rb.T @ ra
    t_true = rb.T @ (ca - cb)
    t_true /= np.linalg.norm(t_true)
    cam = topomap.Camera.from_spec("pinhole:fx=535.4,fy=539.2,cx=320.1,cy=247.6", 640, 480)
    fa, fb = topomap.extract(pa), topomap.extract(pb)
    m = topomap.match(fa, fb)
    v = topomap.verify(
        fa.keypoints[m[:, 0], :2].astype(np.float64),
        fb.keypoints[m[:, 1], :2].astype(np.float64),
        cam, cam, verifier="five-point", seed=0,
    )
    assert v.outcome == "verified"
    ours_r, ours_t = angle(v.R.T @ r_true), math.acos(min(1.0, float(np.dot(v.t, t_true))))

    sift = cv2.SIFT_create()
    ga = cv2.imread(str(pa), cv2.IMREAD_GRAYSCALE)
    gb = cv2.imread(str(pb), cv2.IMREAD_GRAYSCALE)
    ka, da = sift.detectAndCompute(ga, None)
    kb, db = sift.detectAndCompute(gb, None)
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2)
    good = [p[0] for p in knn if len(p) == 2 and p[0].distance < 0.8 * p[1].distance]
    xa = np.float64([ka[g.queryIdx].pt for g in good])
    xb = np.float64([kb[g.trainIdx].pt for g in good])
    e, _ = cv2.findEssentialMat(xa, xb, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
    _, cv_r, cv_t, _ = cv2.recoverPose(e[:3], xa, xb, K)
    cv_t = cv_t.ravel() / np.linalg.norm(cv_t)
    cv_rot, cv_dir = angle(cv_r.T @ r_true), math.acos(min(1.0, float(np.dot(cv_t, t_true))))
    print(
        f"frames {i}-{j}: topomap rotation {math.degrees(ours_r):.2f}° direction "
        f"{math.degrees(ours_t):.1f}°; OpenCV {math.degrees(cv_rot):.2f}° / {math.degrees(cv_dir):.1f}°"
    )
    # Rotation within 2° of the motion capture, as OpenCV's; the two agree within 2°.
    assert math.degrees(ours_r) < 2.0 and math.degrees(cv_rot) < 2.0
    assert math.degrees(angle(v.R.T @ cv_r)) < 2.0
    # The translation direction (short baselines): within 20° of the motion capture.
    assert math.degrees(ours_t) < 20.0
