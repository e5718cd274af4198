"""MeshIndex against numpy brute force: closest points and rays."""
import numpy as np
import pytest

import trailbvh


def mesh(seed=1):
    """A bumpy 20 x 20 grid and a random soup of small triangles: (vertices, faces)."""
    rng = np.random.default_rng(seed)
    n = 20
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    z = 0.1 * rng.random((n, n))
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    f = []
    for r in range(n - 1):
        for c in range(n - 1):
            a = r * n + c
            f += [[a, a + 1, a + n], [a + 1, a + n + 1, a + n]]
    soup = rng.random((60, 3)) + np.array([0, 0, 0.3])
    soup_v = np.repeat(soup, 3, axis=0) + 0.05 * rng.standard_normal((180, 3))
    soup_f = len(v) + np.arange(180).reshape(60, 3)
    return np.vstack([v, soup_v]), np.vstack([np.array(f), soup_f])


def closest_on_triangles(p, a, b, c):
    """Closest points of p (Q, 3) on every triangle (F, 3 each): (Q, F, 3) (Ericson, RTCD 5.1.5)."""
    p = p[:, None, :]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        v, w = vb * denom, vc * denom
        out = a + ab * v[..., None] + ac * w[..., None]
        cases = [
            ((d1 <= 0) & (d2 <= 0), np.broadcast_to(a, out.shape)),
            ((d3 >= 0) & (d4 <= d3), np.broadcast_to(b, out.shape)),
            ((d6 >= 0) & (d5 <= d6), np.broadcast_to(c, out.shape)),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * (d1 / (d1 - d3))[..., None]),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * (d2 / (d2 - d6))[..., None]),
            (
                (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0),
                b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[..., None],
            ),
        ]
    for cond, pt in reversed(cases):  # the first case that applies wins
        out = np.where(cond[..., None], pt, out)
    return out


def test_closest_point_matches_brute_force():
    v, f = mesh()
    index = trailbvh.MeshIndex(v, f)
    rng = np.random.default_rng(2)
    q = rng.random((300, 3)) * 1.4 - 0.2
    closest, distance, face = index.closest_point(q)
    a, b, c = (v[f[:, j]].astype(np.float32).astype(np.float64) for j in range(3))
    cp = closest_on_triangles(q.astype(np.float32).astype(np.float64), a, b, c)
    dist = np.linalg.norm(cp - q.astype(np.float32)[:, None, :], axis=-1)
    best = dist.min(axis=1)
    np.testing.assert_allclose(distance, best, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(dist[np.arange(len(q)), face], best, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(closest - q.astype(np.float32), axis=1), distance, rtol=1e-4, atol=1e-5)
    assert closest.shape == (300, 3) and distance.shape == (300,) and face.dtype == np.int64
    # Barycentrics reproduce the point.
    _, _, face2, bary = index.closest_point(q, return_barycentric=True)
    tri = v[f[face2]]
    np.testing.assert_allclose((bary[:, :, None] * tri).sum(1), closest, atol=1e-5)
    # Nothing within max_distance: NaN point, inf distance, face -1.
    far = np.array([[10.0, 10.0, 10.0]])
    c2, d2, f2 = index.closest_point(far, max_distance=1.0)
    assert np.isnan(c2).all() and np.isinf(d2[0]) and f2[0] == -1


def ray_triangle(o, d, a, b, c):
    """Moller-Trumbore in float64 for every ray (Q) and triangle (F): t (Q, F), inf on a miss."""
    e1, e2 = b - a, c - a
    pv = np.cross(d[:, None, :], e2)
    det = (e1 * pv).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tv = o[:, None, :] - a
        u = (tv * pv).sum(-1) * inv
        qv = np.cross(tv, e1)
        w = (d[:, None, :] * qv).sum(-1) * inv
        t = (e2 * qv).sum(-1) * inv
    hit = (np.abs(det) > 1e-12) & (u >= 0) & (w >= 0) & (u + w <= 1) & (t >= 0)
    return np.where(hit, t, np.inf)


@pytest.mark.parametrize("arity", [2, 4, 8])
def test_rays_match_brute_force(arity):
    v, f = mesh(4)
    index = trailbvh.MeshIndex(v, f, arity=arity)
    rng = np.random.default_rng(5)
    o = np.column_stack([rng.random(400), rng.random(400), np.full(400, 1.5)])
    d = np.column_stack([0.3 * rng.standard_normal(400), 0.3 * rng.standard_normal(400), -np.ones(400)])
    t, face, u, w = index.intersect(o, d)
    a, b, c = (v[f[:, j]].astype(np.float32).astype(np.float64) for j in range(3))
    tb = ray_triangle(o.astype(np.float32).astype(np.float64), d.astype(np.float32).astype(np.float64), a, b, c)
    best = tb.min(axis=1)
    hit = np.isfinite(best)
    assert hit.sum() > 150 and (~hit).sum() > 50
    assert np.array_equal(np.isfinite(t), hit) and np.all(face[~hit] == -1)
    np.testing.assert_allclose(t[hit], best[hit], rtol=1e-5)
    np.testing.assert_allclose(tb[np.flatnonzero(hit), face[hit]], best[hit], rtol=1e-5)
    # The hit point from the barycentrics.
    tri = v[f[face[hit]]]
    p = (1 - u[hit] - w[hit])[:, None] * tri[:, 0] + u[hit][:, None] * tri[:, 1] + w[hit][:, None] * tri[:, 2]
    np.testing.assert_allclose(p, o[hit] + t[hit][:, None] * d[hit], atol=1e-4)
    # Any hit within tmax, for every traversal.
    tmax = np.where(np.arange(400) % 2 == 0, np.inf, 0.5 * np.nan_to_num(best, posinf=1.0))
    want = np.isfinite(best) & (best <= tmax)
    for tr in trailbvh.TRAVERSALS:
        np.testing.assert_array_equal(index.occluded(o, d, tmax=tmax, traversal=tr, workers=2), want)
        t2, f2, _, _ = index.intersect(o, d, traversal=tr, workers=-1)
        np.testing.assert_array_equal(t2, t)
        np.testing.assert_array_equal(f2, face)


def test_mesh_stats_and_errors():
    v, f = mesh()
    index = trailbvh.MeshIndex(v, f)
    assert index.size == len(f)
    index.intersect(np.zeros((5, 3)) + 0.5 + [0, 0, 1], np.tile([0.0, 0.0, -1.0], (5, 1)), stats=True)
    assert index.last_stats["queries"] == 5
    with pytest.raises(ValueError, match="vertex"):
        trailbvh.MeshIndex(v, np.array([[0, 1, len(v)]]))
    with pytest.raises(ValueError, match="not finite"):
        trailbvh.MeshIndex(np.vstack([v, [np.nan, 0, 0]]), f)
    with pytest.raises(ValueError, match=r"\(F, 3\)"):
        trailbvh.MeshIndex(v, f[:, :2])
    with pytest.raises(ValueError, match="ray 1"):
        index.intersect(np.zeros((2, 3)), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError):
        index.closest_point(np.array([[np.inf, 0, 0]]))


def assert_same_answers(index, reference, rng):
    """index answers 500 random rays (closest hit, any hit) and closest-point queries exactly as
    reference does, under every traversal."""
    o = rng.random((500, 3)) * 1.4 - 0.2
    d = rng.standard_normal((500, 3))
    q = rng.random((500, 3)) * 1.4 - 0.2
    for tr in trailbvh.TRAVERSALS:
        for got, want in zip(index.intersect(o, d, traversal=tr), reference.intersect(o, d, traversal=tr)):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(index.occluded(o, d, traversal=tr), reference.occluded(o, d, traversal=tr))
        for got, want in zip(index.closest_point(q, traversal=tr), reference.closest_point(q, traversal=tr)):
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("arity", [4, 8])
def test_quantized_mesh_gives_the_same_answers(arity):
    v, f = mesh(6)
    plain = trailbvh.MeshIndex(v, f, arity=arity)
    quant = trailbvh.MeshIndex(v, f, arity=arity, quantize=True)
    assert quant.quantized and not plain.quantized
    assert quant.memory_bytes < plain.memory_bytes
    assert_same_answers(quant, plain, np.random.default_rng(8))
    with pytest.raises(ValueError, match="quantize"):
        trailbvh.MeshIndex(v, f, arity=2, quantize=True)


@pytest.mark.parametrize("arity", [4, 8])
def test_greedy_wide_collapse_gives_the_same_answers(arity):
    v, f = mesh(7)
    sah = trailbvh.MeshIndex(v, f, arity=arity)
    greedy = trailbvh.MeshIndex(v, f, arity=arity, wide_collapse="greedy")
    assert_same_answers(greedy, sah, np.random.default_rng(10))
    # The option reaches the build: another tree, so the same queries take other steps.
    q = np.random.default_rng(11).random((200, 3))
    counters = []
    for index in (sah, greedy):
        index.closest_point(q, stats=True)
        counters.append({k: v for k, v in index.last_stats.items() if k != "seconds"})
    assert counters[0]["nodes_visited"] > 0 and counters[0] != counters[1]
    with pytest.raises(ValueError, match="wide_collapse"):
        trailbvh.MeshIndex(v, f, wide_collapse="best")


@pytest.mark.parametrize("arity", [2, 8])
def test_spatial_splits_give_the_same_answers(arity):
    v, f = mesh(7)
    # Large triangles across the grid, so that spatial splits have overlaps to cut.
    rng = np.random.default_rng(9)
    big = rng.random((90, 3)) * 1.2 - 0.1
    v = np.vstack([v, big])
    f = np.vstack([f, len(v) - 90 + np.arange(90).reshape(30, 3)])
    plain = trailbvh.MeshIndex(v, f, arity=arity)
    split = trailbvh.MeshIndex(v, f, arity=arity, spatial_splits=0.5)
    assert split.size == plain.size == len(f)
    assert split.memory_bytes > plain.memory_bytes  # triangles referenced from several leaves
    assert_same_answers(split, plain, rng)
    with pytest.raises(ValueError, match="spatial_splits"):
        trailbvh.MeshIndex(v, f, spatial_splits=-1.0)
