import numpy as np
import pytest

import topomap


def test_pinhole_bearing_and_project_are_inverse():
    cam = topomap.Camera.pinhole(fx=500.0, fy=510.0, cx=320.0, cy=240.0, width=640, height=480)
    assert (cam.model, cam.width, cam.height) == ("pinhole", 640, 480)
    px = np.array([[320.0, 240.0], [10.0, 20.0], [600.5, 470.25]])
    b = cam.bearing(px)
    assert b.shape == (3, 3) and b.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(b[0], [0.0, 0.0, 1.0], atol=1e-12)
    # x right, y down: a pixel left of and above the centre looks left and up.
    assert b[1, 0] < 0 and b[1, 1] < 0
    np.testing.assert_allclose(cam.project(b), px, atol=1e-9)


def test_a_pinhole_camera_cannot_see_behind_it():
    cam = topomap.Camera.pinhole(500, 500, 320, 240, 640, 480)
    p = cam.project(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]))
    assert np.isnan(p[0]).all() and not np.isnan(p[1]).any()


def test_spec_strings_round_trip():
    cam = topomap.Camera.cylindrical(f=163.0, width=1024, height=256)
    again = topomap.Camera.from_spec(cam.spec, 1024, 256)
    px = np.array([[0.0, 128.0], [511.0, 30.0], [1000.0, 200.0]])
    np.testing.assert_allclose(again.bearing(px), cam.bearing(px), atol=1e-12)
    eq = topomap.Camera.equirect(2048, 1024)
    assert eq.model == "equirectangular"
    # The panorama sees behind it.
    assert not np.isnan(eq.project(np.array([[0.0, 0.0, -1.0]]))).any()


def test_bad_cameras_and_arrays_raise_invalid_parameter():
    with pytest.raises(topomap.InvalidParameter, match="fisheye"):
        topomap.Camera.from_spec("fisheye:f=3", 640, 480)
    with pytest.raises(topomap.InvalidParameter):
        topomap.Camera.pinhole(fx=-5.0, fy=500, cx=320, cy=240, width=640, height=480)
    cam = topomap.Camera.pinhole(500, 500, 320, 240, 640, 480)
    with pytest.raises(topomap.InvalidParameter, match=r"\(N, 2\)"):
        cam.bearing(np.zeros((4, 3)))
    # Every topomap error is a TopomapError.
    assert issubclass(topomap.InvalidParameter, topomap.TopomapError)
