"""Bad input raises ValueError or OSError with the library's message; many Python threads on one
index give the single-threaded answers; the file readers."""
import threading

import numpy as np
import pytest

import trailbvh


@pytest.fixture
def index():
    return trailbvh.PointIndex(np.random.default_rng(1).random((1000, 3)))


def test_bad_points_and_queries(index):
    with pytest.raises(ValueError, match=r"\(n, 3\)|\(\.\.\., 3\)"):
        trailbvh.PointIndex(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="not finite"):
        trailbvh.PointIndex(np.array([[0.0, 0.0, 0.0], [np.nan, 1.0, 2.0]]))
    with pytest.raises(ValueError, match="arity"):
        trailbvh.PointIndex(np.zeros((10, 3)), arity=3)
    with pytest.raises(ValueError, match="not finite"):
        index.query(np.array([[0.5, np.inf, 0.5]]))
    with pytest.raises(ValueError, match="k must be"):
        index.query(np.zeros(3), k=0)
    with pytest.raises(ValueError, match="k must be"):
        index.query(np.zeros(3), k=[0, 2])
    with pytest.raises(ValueError, match="p = 2"):
        index.query(np.zeros(3), p=1)
    with pytest.raises(ValueError, match="r must be >= 0"):
        index.query_ball_point(np.zeros(3), -0.1)
    with pytest.raises(ValueError, match="r must be >= 0"):
        index.query_ball_point(np.zeros((2, 3)), [0.1, np.nan])
    with pytest.raises(ValueError, match="unknown traversal"):
        index.query(np.zeros(3), traversal="fast")
    with pytest.raises(ValueError, match="workers"):
        index.query(np.zeros(3), workers=0)
    with pytest.raises(ValueError, match="interleave"):
        index.query(np.zeros(3), interleave=65)
    with pytest.raises(ValueError, match="last dimension|\\(\\.\\.\\., 3\\)"):
        index.query(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="unknown traversal"):
        index.query(np.zeros(3), traversal="trail3")


def test_empty_index_and_empty_queries():
    empty = trailbvh.PointIndex(np.zeros((0, 3)))
    d, i = empty.query(np.zeros((2, 3)), k=2)
    assert np.all(np.isinf(d)) and np.all(i == 0)
    full = trailbvh.PointIndex(np.random.default_rng(2).random((50, 3)))
    d, i = full.query(np.zeros((0, 3)), k=3)
    assert d.shape == (0, 3) and i.shape == (0, 3)


def test_files(tmp_path):
    obj = tmp_path / "tri.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 4\n")
    v, f = trailbvh.load_mesh(obj)
    assert v.shape == (4, 3) and v.dtype == np.float32
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3]])
    mesh = trailbvh.MeshIndex(v, f)
    _, d, face = mesh.closest_point(np.array([[0.25, 0.25, 1.0]]))
    assert abs(d[0] - 1.0) < 1e-6 and face[0] in (0, 1)
    xyz = tmp_path / "p.xyz"
    xyz.write_text("# a comment\n0 0 0\n1 2 3\nnan 0 0\n")
    with pytest.raises(ValueError, match="not finite"):
        trailbvh.load_points(xyz)
    p = trailbvh.load_points(xyz, drop_non_finite=True)
    np.testing.assert_array_equal(p, [[0, 0, 0], [1, 2, 3]])
    with pytest.raises(OSError, match="missing.ply"):
        trailbvh.load_mesh(tmp_path / "missing.ply")
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 99999999999\nend_header\n")
    with pytest.raises(OSError, match="bad.ply"):
        trailbvh.load_points(bad)


def test_many_python_threads_on_one_index():
    rng = np.random.default_rng(3)
    pts = rng.random((20000, 3))
    index = trailbvh.PointIndex(pts)
    qs = [rng.random((2000, 3)) for _ in range(8)]
    want = [index.query(q, k=5) for q in qs]
    want_r = [index.query_ball_point(q, 0.03, return_length=True) for q in qs]
    got = [None] * 8
    errors = []

    def run(j):
        try:
            for _ in range(3):
                d, i = index.query(qs[j], k=5, traversal=trailbvh.TRAVERSALS[j % 10], workers=2)
                n = index.query_ball_point(qs[j], 0.03, return_length=True)
                assert np.array_equal(d, want[j][0]) and np.array_equal(i, want[j][1])
                assert np.array_equal(n, want_r[j])
            got[j] = True
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=run, args=(j,)) for j in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert all(got)
