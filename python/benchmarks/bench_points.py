"""kNN and radius search from Python: trailbvh.PointIndex against scipy's cKDTree (and pykdtree,
scikit-learn's KDTree when they are installed), one thread and all threads, on the same float32
points in one run; every peer's answers are checked against trailbvh's. Prints a Markdown table.

    build-venv/bin/python python/benchmarks/bench_points.py [--points 1000000] [--queries 100000]

Numbers belong in docs/RESULTS.md (section "Python"), never in a test.
"""

import argparse
import os
import time

import numpy as np

import trailbvh


def median_seconds(f, repeats):
    t = []
    for _ in range(repeats):
        a = time.perf_counter()
        f()
        t.append(time.perf_counter() - a)
    return sorted(t)[len(t) // 2]


def data(kind, n, nq, seed=1):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.random((n, 3), dtype=np.float32), rng.random((nq, 3), dtype=np.float32)
    centres = rng.random((n // 1000, 3), dtype=np.float32)
    pts = centres[rng.integers(0, len(centres), n)] + np.float32(0.005) * rng.standard_normal((n, 3), dtype=np.float32)
    qs = centres[rng.integers(0, len(centres), nq)] + np.float32(0.005) * rng.standard_normal((nq, 3), dtype=np.float32)
    return pts.astype(np.float32), qs.astype(np.float32)


def peers():
    out = []
    from scipy.spatial import cKDTree

    out.append(("scipy cKDTree", lambda p: cKDTree(p), lambda t, q, k, w: t.query(q, k=k, workers=w)))
    try:
        from pykdtree.kdtree import KDTree as PyKD

        # pykdtree threads through OpenMP (OMP_NUM_THREADS), not an argument.
        out.append(("pykdtree", lambda p: PyKD(p), lambda t, q, k, w: t.query(q, k=k)))
    except ImportError:
        pass
    try:
        from sklearn.neighbors import KDTree as SkKD

        out.append(("scikit-learn KDTree", lambda p: SkKD(p), lambda t, q, k, w: t.query(q, k=k)))
    except ImportError:
        pass
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    cores = os.cpu_count() or 1
    print(f"| data | query | library | build s | 1 thread (Mq/s) | all {cores} threads (Mq/s) | trailbvh / peer (1 thread) |")
    print("|---|---|---|---:|---:|---:|---:|")
    for kind in ("uniform", "clustered"):
        pts, qs = data(kind, a.points, a.queries)
        b = time.perf_counter()
        index = trailbvh.PointIndex(pts)
        build = time.perf_counter() - b
        for k in (1, 10, 50):
            rate = {}
            for w in (1, -1):
                rate[w] = len(qs) / median_seconds(lambda: index.query(qs, k=k, workers=w), a.repeats)
            d_ref, _ = index.query(qs, k=k, workers=-1)
            print(f"| {kind} | kNN k={k} | trailbvh | {build:.2f} | {rate[1] / 1e6:.3f} | {rate[-1] / 1e6:.3f} | |")
            for name, make, query in peers():
                b = time.perf_counter()
                tree = make(pts)
                pb = time.perf_counter() - b
                d, _ = query(tree, qs, k, -1)
                d = np.asarray(d).reshape(d_ref.shape)
                if not np.allclose(d, d_ref, rtol=1e-5, atol=1e-6):
                    raise SystemExit(f"MISMATCH: {name} {kind} k={k}")
                pr = {w: len(qs) / median_seconds(lambda: query(tree, qs, k, w), a.repeats) for w in (1, -1)}
                print(
                    f"| {kind} | kNN k={k} | {name} | {pb:.2f} | {pr[1] / 1e6:.3f} | {pr[-1] / 1e6:.3f} |"
                    f" {rate[1] / pr[1]:.2f} |"
                )
        # Radius search with about 30 neighbours a query, as lists (scipy's default output).
        from scipy.spatial import cKDTree

        d30, _ = index.query(qs[:1000], k=30)
        r = float(np.median(d30[:, -1]))
        tree = cKDTree(pts)
        mine = index.query_ball_point(qs[:2000], r)
        theirs = tree.query_ball_point(qs[:2000], r)
        if any(sorted(a) != sorted(b) for a, b in zip(mine, theirs)):
            raise SystemExit(f"MISMATCH: scipy radius {kind}")
        for mode, kw in (("lists", {}), ("counts", {"return_length": True})):
            ours = {w: len(qs) / median_seconds(lambda: index.query_ball_point(qs, r, workers=w, **kw), a.repeats) for w in (1, -1)}
            sp = {w: len(qs) / median_seconds(lambda: tree.query_ball_point(qs, r, workers=w, **kw), a.repeats) for w in (1, -1)}
            print(f"| {kind} | radius r={r:.4g} ({mode}) | trailbvh | {build:.2f} | {ours[1] / 1e6:.3f} | {ours[-1] / 1e6:.3f} | |")
            print(
                f"| {kind} | radius r={r:.4g} ({mode}) | scipy cKDTree | | {sp[1] / 1e6:.3f} | {sp[-1] / 1e6:.3f} |"
                f" {ours[1] / sp[1]:.2f} |"
            )


if __name__ == "__main__":
    main()
