import threading

import numpy as np
import pytest

import topomap
from conftest import texture, write_png


def test_extract_gives_typed_arrays_of_matching_lengths():
    img = texture(240, 320, 1)
    f = topomap.extract(img)
    n = len(f)
    assert n > 50
    k, d = f.keypoints, f.descriptors
    assert k.shape == (n, 4) and k.dtype == np.float32
    assert d.shape == (n, 128) and d.dtype == np.uint8
    assert (k[:, 0] >= -0.5).all() and (k[:, 0] <= 320).all()
    assert (k[:, 1] >= -0.5).all() and (k[:, 1] <= 240).all()
    assert (k[:, 2] > 0).all()


def test_uint8_float32_and_a_file_give_the_same_features(tmp_path):
    img = texture(200, 260, 2)
    a = topomap.extract(img)
    b = topomap.extract(img.astype(np.float32) / 255.0)
    path = tmp_path / "t.png"
    write_png(path, img)
    c = topomap.extract(path)  # os.PathLike
    d = topomap.extract(str(path))
    for other in (b, c, d):
        np.testing.assert_array_equal(other.descriptors, a.descriptors)
        np.testing.assert_allclose(other.keypoints, a.keypoints, atol=1e-4)


def test_bad_images_raise_with_the_input_named(tmp_path):
    with pytest.raises(topomap.InvalidParameter, match="2-D"):
        topomap.extract(np.zeros((10, 10, 3), dtype=np.uint8))
    with pytest.raises(topomap.InvalidParameter):
        topomap.extract(np.zeros((10, 10), dtype=np.float64))
    missing = tmp_path / "none.png"
    with pytest.raises(topomap.TopomapError, match="none.png"):
        topomap.extract(missing)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\nnot a png")
    with pytest.raises(topomap.TopomapError, match="bad.png"):
        topomap.extract(bad)


def test_match_finds_the_shifted_copy():
    big = texture(260, 360, 3)
    a = topomap.extract(big[:240, :320])
    b = topomap.extract(big[20:260, 40:360])  # the same scene shifted by (-40, -20)
    m = topomap.match(a, b)
    assert m.dtype == np.uint32 and m.ndim == 2 and m.shape[1] == 2
    assert len(m) > 30
    shift = b.keypoints[m[:, 1], :2] - a.keypoints[m[:, 0], :2]
    good = np.linalg.norm(shift - [-40.0, -20.0], axis=1) < 1.5
    assert good.mean() > 0.9
    mutual = topomap.match(a, b, mutual=True)
    assert len(mutual) <= len(m)
    with pytest.raises(topomap.InvalidParameter):
        topomap.match(a, b, ratio=1.5)


def test_python_threads_extract_in_parallel_with_the_same_result():
    imgs = [texture(240, 320, 10 + i) for i in range(4)]
    want = [topomap.extract(i).descriptors for i in imgs]
    got = [None] * 4

    def run(i):
        got[i] = topomap.extract(imgs[i]).descriptors

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_the_example_runs(capsys):
    import runpy
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "two_views.py"
    mod = runpy.run_path(str(example))
    v = mod["main"](["two_views.py"])
    assert v.outcome in {"verified", "planar"} and v.inliers.sum() > 30
    assert "inliers" in capsys.readouterr().out
