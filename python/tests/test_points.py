"""PointIndex against scipy's cKDTree and numpy brute force."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

import trailbvh


def brute(points, q, k):
    """k nearest in float64, ties by index: (distances, indices), padded with (inf, n)."""
    d = np.sqrt(((points[None, :, :] - q[:, None, :]) ** 2).sum(-1))
    order = np.argsort(d, axis=1, kind="stable")[:, :k]
    dd = np.take_along_axis(d, order, axis=1)
    n = len(points)
    if k > n:
        dd = np.hstack([dd, np.full((len(q), k - n), np.inf)])
        order = np.hstack([order, np.full((len(q), k - n), n)])
    return dd, order


def check_same_neighbours(points, q, d, i, d_ref, i_ref):
    """Distances equal to float32 precision; indices equal, or an equally distant point."""
    assert d.shape == d_ref.shape and i.shape == i_ref.shape
    np.testing.assert_allclose(d, d_ref, rtol=2e-6, atol=1e-7)
    n = len(points)
    assert np.all((i == n) == (i_ref == n))
    found = i < n
    # Where indices differ, the distance ties (within float32 rounding) decide.
    qq = np.broadcast_to(q[:, None, :], i.shape + (3,))
    mine = np.linalg.norm(points[np.minimum(i, n - 1)] - qq, axis=-1)
    np.testing.assert_allclose(mine[found], d_ref[found], rtol=2e-6, atol=1e-7)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("order", ["C", "F"])
def test_query_matches_scipy_and_brute_force(points, queries, dtype, order):
    pts = np.asarray(points, dtype=dtype, order=order)
    index = trailbvh.PointIndex(pts)
    tree = cKDTree(pts)
    for k in (1, 2, 10, 50):
        d, i = index.query(queries, k=k)
        ds, is_ = tree.query(queries, k=k)
        if k == 1:
            assert d.shape == (len(queries),) and i.shape == (len(queries),)
            d, i, ds, is_ = d[:, None], i[:, None], ds[:, None], is_[:, None]
        check_same_neighbours(pts.astype(np.float64), queries, d, i, ds, is_)
        db, ib = brute(pts.astype(np.float64), queries, k)
        check_same_neighbours(pts.astype(np.float64), queries, d, i, db, ib)
        assert i.dtype == np.intp and d.dtype == np.float64


def test_ties_come_in_index_order():
    pts = np.repeat(np.random.default_rng(3).random((50, 3)), 8, axis=0)  # each point 8 times
    index = trailbvh.PointIndex(pts)
    d, i = index.query(pts[::8], k=8)
    # The eight copies of each query point, at distance 0, in index order.
    np.testing.assert_array_equal(d, 0.0)
    np.testing.assert_array_equal(i, np.arange(len(pts)).reshape(-1, 8))


def test_shapes_as_scipy(queries):
    pts = np.random.default_rng(5).random((500, 3))
    index, tree = trailbvh.PointIndex(pts), cKDTree(pts)
    for x in (queries[0], queries[:7], queries[:24].reshape(4, 6, 3)):
        for k in (1, 3, [1], [2, 5]):
            d, i = index.query(x, k=k)
            ds, is_ = tree.query(x, k=k)
            assert np.shape(d) == np.shape(ds) and np.shape(i) == np.shape(is_), (np.shape(x), k)
            np.testing.assert_allclose(d, ds, rtol=2e-6)
            np.testing.assert_array_equal(i, is_)
    d, i = index.query(queries[0], k=1)
    assert np.ndim(d) == 0 and np.ndim(i) == 0


def test_k_above_n_and_distance_upper_bound(queries):
    pts = np.random.default_rng(9).random((20, 3))
    index, tree = trailbvh.PointIndex(pts), cKDTree(pts)
    d, i = index.query(queries, k=30)
    ds, is_ = tree.query(queries, k=30)
    np.testing.assert_allclose(d, ds, rtol=2e-6)
    np.testing.assert_array_equal(i, is_)
    assert np.all(np.isinf(d[:, 20:])) and np.all(i[:, 20:] == 20)
    for bound in (0.05, 0.2, 0.5):
        d, i = index.query(queries, k=5, distance_upper_bound=bound)
        ds, is_ = tree.query(queries, k=5, distance_upper_bound=bound)
        np.testing.assert_allclose(d, ds, rtol=2e-6)
        np.testing.assert_array_equal(i, is_)


@pytest.mark.parametrize("arity", [2, 4, 8])
def test_every_traversal_arity_leaf_size_and_thread_count_agree(queries, arity):
    pts = np.random.default_rng(13).random((4000, 3))
    ref_d, ref_i = trailbvh.PointIndex(pts).query(queries, k=7)
    for leaf in (1, 5, 16):
        index = trailbvh.PointIndex(pts, arity=arity, leaf_size=leaf)
        for t in trailbvh.TRAVERSALS:
            for workers, interleave in ((1, 0), (2, 0), (-1, 16), (1, 64)):
                d, i = index.query(queries, k=7, traversal=t, workers=workers, interleave=interleave)
                np.testing.assert_array_equal(d, ref_d)
                np.testing.assert_array_equal(i, ref_i)


def test_query_ball_point_matches_scipy(points, queries):
    index, tree = trailbvh.PointIndex(points), cKDTree(points)
    for r in (0.0, 0.02, 0.1):
        got = index.query_ball_point(queries, r)
        want = tree.query_ball_point(queries, r)
        assert got.shape == want.shape and got.dtype == object
        for g, w in zip(got, want):
            assert g == sorted(w)  # several points: sorted by index, as scipy
        np.testing.assert_array_equal(
            index.query_ball_point(queries, r, return_length=True),
            tree.query_ball_point(queries, r, return_length=True),
        )
    # One radius per query point, broadcast.
    rs = np.linspace(0.0, 0.1, len(queries))
    got, want = index.query_ball_point(queries, rs), tree.query_ball_point(queries, rs)
    assert all(g == sorted(w) for g, w in zip(got, want))
    # A single point: a list, in order of distance unless sorted is asked for.
    one = index.query_ball_point(queries[0], 0.15)
    assert isinstance(one, list)
    d = np.linalg.norm(points[one] - queries[0], axis=1)
    assert np.all(np.diff(d) >= -1e-7)
    assert index.query_ball_point(queries[0], 0.15, return_sorted=True) == sorted(tree.query_ball_point(queries[0], 0.15))
    assert index.query_ball_point(queries[0], 0.15, return_length=True) == len(one)
    # Several points, return_sorted=False: each row in order of (distance, index), Python ints,
    # the same rows on every worker count (the rows are built and sorted in the compiled core).
    rows = index.query_ball_point(queries, 0.1, return_sorted=False, workers=2)
    for q, row, w in zip(queries, rows, tree.query_ball_point(queries, 0.1)):
        assert sorted(row) == sorted(w) and all(type(j) is int for j in row)
        d2 = np.sum((points[row].astype(np.float64) - q) ** 2, axis=1)
        assert all((d2[a], row[a]) <= (d2[a + 1], row[a + 1]) or abs(d2[a] - d2[a + 1]) < 1e-6 for a in range(len(row) - 1))
    assert [list(r) for r in index.query_ball_point(queries, 0.1, workers=-1)] == [
        list(r) for r in index.query_ball_point(queries, 0.1, workers=1)
    ]
    # Leading dimensions are kept.
    shaped = index.query_ball_point(queries[:12].reshape(3, 4, 3), 0.1)
    assert shaped.shape == (3, 4)


def test_stats_and_read_only_input(queries):
    pts = np.random.default_rng(17).random((2000, 3)).astype(np.float32)
    pts.flags.writeable = False
    before = pts.copy()
    q = queries.astype(np.float32)
    q.flags.writeable = False
    index = trailbvh.PointIndex(pts)
    assert index.last_stats is None and index.last_seconds is None
    index.query(q, k=3)
    assert index.last_stats is None and 0 < index.last_seconds < 60  # the library call's own time
    index.query(q, k=3, stats=True)
    s = index.last_stats
    assert s["queries"] == len(q) and s["nodes_visited"] >= len(q) and s["restarts"] == 0
    index.query(q, k=3, traversal="trail", stats=True)
    assert index.last_stats["restarts"] > 0
    np.testing.assert_array_equal(pts, before)
    assert index.n == 2000 and index.size == 2000 and index.m == 3 and index.memory_bytes > 2000 * 12


@pytest.mark.parametrize("arity", [4, 8])
def test_quantized_index_gives_the_same_answers(points, queries, arity):
    # The unquantised index is held to scipy above; the quantised one must answer exactly as it.
    plain, quant = trailbvh.PointIndex(points, arity=arity), trailbvh.PointIndex(points, arity=arity, quantize=True)
    assert quant.quantized and not plain.quantized
    assert quant.memory_bytes < plain.memory_bytes
    for tr in trailbvh.TRAVERSALS:
        for got, want in zip(quant.query(queries, k=6, traversal=tr), plain.query(queries, k=6, traversal=tr)):
            np.testing.assert_array_equal(got, want)
        got = quant.query_ball_point(queries, 0.05, traversal=tr)
        want = plain.query_ball_point(queries, 0.05, traversal=tr)
        assert all(g == w for g, w in zip(got, want))
    with pytest.raises(ValueError, match="quantize"):
        trailbvh.PointIndex(points, arity=2, quantize=True)


@pytest.mark.parametrize("arity", [4, 8])
def test_greedy_wide_collapse_gives_the_same_answers(points, queries, arity):
    sah = trailbvh.PointIndex(points, arity=arity)
    greedy = trailbvh.PointIndex(points, arity=arity, wide_collapse="greedy")
    counters = []  # the option reaches the build: another tree, so the same queries take other steps
    for index in (sah, greedy):
        index.query(queries, k=6, stats=True)
        counters.append({k: v for k, v in index.last_stats.items() if k != "seconds"})
    assert counters[0]["nodes_visited"] > 0 and counters[0] != counters[1]
    for tr in ("stack", "short3", "trail2"):
        for got, want in zip(greedy.query(queries, k=6, traversal=tr), sah.query(queries, k=6, traversal=tr)):
            np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="wide_collapse"):
        trailbvh.PointIndex(points, wide_collapse="Greedy")
