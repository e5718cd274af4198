"""trailbvh.dask against the single-machine trailbvh.PointIndex, on a LocalCluster of two worker
processes: the answers must be equal, distances and indices, ties included."""

import numpy as np
import pytest

import dask
import dask.array as da
from distributed import Client, LocalCluster

import trailbvh
import trailbvh.dask as tbd


@pytest.fixture(scope="module")
def client():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        with Client(cluster) as c:
            yield c


def uniform(n, seed):
    return np.random.default_rng(seed).random((n, 3), dtype=np.float32)


def clustered_with_duplicates(n, seed):
    rng = np.random.default_rng(seed)
    centres = rng.random((20, 3), dtype=np.float32)
    p = centres[rng.integers(0, 20, n)] + np.float32(0.03) * rng.standard_normal((n, 3), dtype=np.float32)
    # Snap a third to a coarse grid: many exact duplicates, on the split planes too.
    snap = rng.random(n) < 0.33
    p[snap] = np.round(p[snap] * 20) / 20
    return p.astype(np.float32)


def check_knn(index, local, q, k, **kw):
    d, i = index.query(da.from_array(q, chunks=700), k=k, **kw)
    assert d.chunks[0] == da.from_array(q, chunks=700).chunks[0]
    d, i = dask.compute(d, i)
    ld, li = local.query(q, k=k, **kw)
    np.testing.assert_array_equal(i, li)
    np.testing.assert_array_equal(d, ld)


@pytest.mark.parametrize("make", [uniform, clustered_with_duplicates])
@pytest.mark.parametrize("partitions", [1, 7, 16])
def test_knn_equals_one_machine(client, make, partitions):
    pts = make(20_000, 3)
    index = tbd.PointIndex(da.from_array(pts, chunks=3_000), partitions=partitions)
    assert index.n == len(pts) and index.counts.sum() == len(pts) and len(index.counts) == partitions
    if make is clustered_with_duplicates and partitions > 1:
        # The split planes go through sample points: duplicated points lie on the boundaries.
        cells = index._cells
        inner = cells.leaf_a < 0
        on_plane = [np.sum(pts[:, a] == v) for a, v in zip(cells.axis_a[inner], cells.value_a[inner])]
        assert max(on_plane) > 1
    local = trailbvh.PointIndex(pts)
    # Queries inside, on the points themselves (exact duplicates) and outside every partition.
    q = np.concatenate([uniform(1500, 4), pts[::40], uniform(500, 5) * 5 - 2]).astype(np.float32)
    for k in (1, 5, 12):
        check_knn(index, local, q, k)
    check_knn(index, local, q, 8, distance_upper_bound=0.02)


def test_quantized_partitions_answer_as_one_machine(client):
    pts = clustered_with_duplicates(20_000, 8)
    index = tbd.PointIndex(da.from_array(pts, chunks=3_000), partitions=7, arity=8, quantize=True)
    plain = tbd.PointIndex(da.from_array(pts, chunks=3_000), partitions=7, arity=8)
    assert index.memory_bytes < plain.memory_bytes
    local = trailbvh.PointIndex(pts)
    q = np.concatenate([uniform(1000, 9), pts[::50]]).astype(np.float32)
    for k in (1, 9):
        check_knn(index, local, q, k)
    with pytest.raises(ValueError, match="quantize"):
        tbd.PointIndex(pts, partitions=2, arity=2, quantize=True)


def test_greedy_wide_collapse_partitions_answer_as_one_machine(client):
    pts = clustered_with_duplicates(20_000, 10)
    greedy = tbd.PointIndex(da.from_array(pts, chunks=3_000), partitions=5, arity=8, wide_collapse="greedy")
    sah = tbd.PointIndex(da.from_array(pts, chunks=3_000), partitions=5, arity=8)
    local = trailbvh.PointIndex(pts)
    q = np.concatenate([uniform(1000, 11), pts[::50]]).astype(np.float32)
    for k in (1, 7):
        check_knn(greedy, local, q, k)
    # The option reaches each partition's build, and survives the pickling that gather() does
    # (the index is rebuilt where a partition is unpickled): another tree, other steps.
    g, s = client.gather([greedy._parts[0], sah._parts[0]])
    assert (g.wide_collapse, s.wide_collapse) == ("greedy", "sah")
    counters = []
    for part in (g, s):
        part.index.query(q, k=6, stats=True)
        counters.append({k: v for k, v in part.index.last_stats.items() if k != "seconds"})
    assert counters[0]["nodes_visited"] > 0 and counters[0] != counters[1]
    with pytest.raises(ValueError, match="wide_collapse"):
        tbd.PointIndex(pts, partitions=2, wide_collapse="Greedy")


def test_k_larger_than_a_partition_and_than_all(client):
    pts = clustered_with_duplicates(2_000, 9)
    index = tbd.PointIndex(da.from_array(pts, chunks=500), partitions=16)
    assert index.counts.max() < 300
    local = trailbvh.PointIndex(pts)
    q = uniform(300, 10)
    check_knn(index, local, q, 300)
    d, i = dask.compute(*index.query(q, k=2_100))  # numpy queries; more than n: inf and index n
    assert np.isinf(d[:, 2_000:]).all() and (i[:, 2_000:] == 2_000).all()
    np.testing.assert_array_equal(i, local.query(q, k=2_100)[1])


def test_second_partitions_are_visited_only_when_needed(client):
    pts = uniform(20_000, 11)
    q = uniform(2_000, 12)
    one = tbd.PointIndex(pts, partitions=1)
    _, _, v1 = one.query(q, k=5, return_partitions=True)
    assert (v1.compute() == 1).all()
    many = tbd.PointIndex(pts, partitions=16)
    _, _, v = many.query(q, k=5, return_partitions=True)
    v = v.compute()
    # Most queries are answered at home; those near a cell's face need its neighbour.
    assert 0.0 < np.mean(v > 1) < 0.5 and v.max() <= 16


def test_radius_crossing_partitions(client):
    pts = clustered_with_duplicates(20_000, 13)
    index = tbd.PointIndex(da.from_array(pts, chunks=4_000), partitions=8)
    local = trailbvh.PointIndex(pts)
    q = np.concatenate([uniform(800, 14), uniform(100, 15) * 3 - 1]).astype(np.float32)
    home = index._cells.assign(q)
    for r in (0.0, 0.05, 0.3):
        got = index.query_ball_point(da.from_array(q, chunks=300), r).compute()
        if r == 0.3:  # many lists join points of several partitions
            crossing = sum(len(set(index._cells.assign(pts[g]).tolist()) - {h}) > 0 for g, h in zip(got, home) if g)
            assert crossing > len(q) // 4
        want = local.query_ball_point(q, r)
        assert got.shape == want.shape and all(g == w for g, w in zip(got, want))
        counts = index.query_ball_point(q, r, return_length=True).compute()
        np.testing.assert_array_equal(counts, local.query_ball_point(q, r, return_length=True))


def test_errors(client):
    pts = uniform(1_000, 16)
    with pytest.raises(ValueError, match="partitions"):
        tbd.PointIndex(pts, partitions=0)
    with pytest.raises(ValueError, match="shape"):
        tbd.PointIndex(pts[:, :2], partitions=2)
    bad = pts.copy()
    bad[777, 1] = np.nan
    with pytest.raises(ValueError, match="row 777 is not finite"):
        tbd.PointIndex(da.from_array(bad, chunks=300), partitions=2)
    index = tbd.PointIndex(pts, partitions=2)
    with pytest.raises(ValueError, match="k must be"):
        index.query(pts[:3], k=0)
    with pytest.raises(ValueError, match="r must be"):
        index.query_ball_point(pts[:3], -1.0)
    with pytest.raises(ValueError, match="finite"):
        index.query(np.array([[0.5, np.inf, 0.5]], np.float32), k=1)[0].compute()


def test_points_larger_than_a_workers_memory_limit(tmp_path):
    """A chunked on-disk (zarr) array whose partitions (points, indices and trees, as Dask sizes
    them) are larger than the whole cluster's memory limit: the workers read it chunk by chunk,
    the partitions spill to disk and come back (rebuilt) as Dask needs them, and the answers are
    still exact.

    Dask's pause (at 80 % of the limit, by process memory) is switched off, and with it the
    nanny's terminate: a worker process with numpy, Dask and trailbvh loaded starts at about
    150 MiB, and where the allocator keeps freed pages that can sit above 205 MiB, so both
    workers pause and never resume (a hang seen in CI). Spilling, which this test is about, is
    driven by the managed memory and stays on."""
    n, limit = 16_000_000, 256 * 2**20
    path = str(tmp_path / "points.zarr")
    da.random.RandomState(3).random_sample((n, 3), chunks=(500_000, 3)).astype(np.float32).to_zarr(path)
    points = da.from_zarr(path)
    q = uniform(10_000, 21)
    memory = {"distributed.worker.memory.pause": False, "distributed.worker.memory.terminate": False}
    with dask.config.set(memory), LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        memory_limit=limit,
        dashboard_address=":0",
        local_directory=str(tmp_path),
    ) as cluster, Client(cluster) as c:
        index = tbd.PointIndex(points, partitions=64, client=c)
        assert index.memory_bytes > 2 * limit
        d, i = dask.compute(*index.query(da.from_array(q, chunks=5_000), k=8))
        counts = index.query_ball_point(q, 0.004, return_length=True).compute()
        spilled = c.run(lambda dask_worker: dict(dask_worker.data.cumulative_metrics))
    for metrics in spilled.values():
        assert metrics[("disk-write", "count")] > 0 and metrics[("disk-read", "count")] > 0
    local = trailbvh.PointIndex(points.compute())
    ld, li = local.query(q, k=8)
    np.testing.assert_array_equal(i, li)
    np.testing.assert_array_equal(d, ld)
    np.testing.assert_array_equal(counts, local.query_ball_point(q, 0.004, return_length=True))
