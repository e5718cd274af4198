"""kNN and radius search from Python: trailbvh.PointIndex against scipy's cKDTree, pykdtree,
scikit-learn's KDTree and Open3D's NearestNeighborSearch (those installed), on one core and on all
cores, on the same float32 points; every peer's answers are checked against trailbvh's in the same
run. Also: build time and peak memory of each build (a fresh process each), and trailbvh's binding
overhead (the query's wall time over the compiled library's own time for the same batch,
``last_seconds``).

    python python/benchmarks/bench_points.py [--points 1000000] [--queries 100000] [--out DIR]

Prints Markdown tables; writes DIR/python_points.csv and DIR/python_points.png. Numbers belong in
docs/RESULTS.md (section "Python"), never in a test. scripts/quickstart.sh pybench runs it with
every peer installed.
"""

import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import common  # noqa: E402

if "--one-core" in sys.argv:
    common.pin_to_one_core()

import numpy as np  # noqa: E402

import trailbvh  # noqa: E402

KS = (1, 10, 50)


def data(kind, n, nq, seed=1):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.random((n, 3), dtype=np.float32), rng.random((nq, 3), dtype=np.float32)
    # 1,000 Gaussian clusters (sigma 0.005), queries from the same clusters.
    centres = rng.random((max(1, n // 1000), 3), dtype=np.float32)
    sigma = np.float32(0.005)
    pts = centres[rng.integers(0, len(centres), n)] + sigma * rng.standard_normal((n, 3), dtype=np.float32)
    qs = centres[rng.integers(0, len(centres), nq)] + sigma * rng.standard_normal((nq, 3), dtype=np.float32)
    return pts.astype(np.float32), qs.astype(np.float32)


def libraries(one):
    """name -> (build(points), knn(tree, q, k) -> distances (Q, k), radius(tree, q, r, counts) or
    None). `one`: one-core run (threads = 1 where a library takes a thread count)."""
    w = 1 if one else -1
    libs = {
        "trailbvh": (
            lambda p: trailbvh.PointIndex(p, workers=w),
            lambda t, q, k: t.query(q, k=k, workers=w)[0],
            lambda t, q, r, counts: t.query_ball_point(q, r, workers=w, return_length=counts),
        )
    }
    from scipy.spatial import cKDTree

    libs["scipy cKDTree"] = (
        lambda p: cKDTree(p),
        lambda t, q, k: t.query(q, k=k, workers=w)[0],
        lambda t, q, r, counts: t.query_ball_point(q, r, workers=w, return_length=counts),
    )
    try:
        from pykdtree.kdtree import KDTree as PyKD

        # OpenMP threads: every core, or one in the pinned child.
        libs["pykdtree"] = (lambda p: PyKD(p), lambda t, q, k: t.query(q, k=k)[0], None)
    except ImportError:
        pass
    try:
        from sklearn.neighbors import KDTree as SkKD

        # Single-threaded: the all-core figure is the same code on a machine with a free core.
        libs["scikit-learn KDTree"] = (
            lambda p: SkKD(p),
            lambda t, q, k: t.query(q, k=k)[0],
            lambda t, q, r, counts: t.query_radius(q, r, count_only=counts),
        )
    except ImportError:
        pass
    try:
        import open3d as o3d

        def o3d_build(p):
            s = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor.from_numpy(p))
            s.knn_index()
            return s

        def o3d_knn(s, q, k):
            _, d2 = s.knn_search(o3d.core.Tensor.from_numpy(q), k)
            return np.sqrt(d2.numpy())

        built_for = {}

        def o3d_radius(s, q, r, counts):
            # CSR arrays (indices, distances, row splits) rather than Python lists; the index
            # for a radius is built once per radius (fixed_radius_index), on the first call.
            if built_for.get(id(s)) != r:
                s.fixed_radius_index(r)
                built_for[id(s)] = r
            _, _, splits = s.fixed_radius_search(o3d.core.Tensor.from_numpy(q), r)
            return np.diff(splits.numpy())

        libs["Open3D NNS"] = (o3d_build, o3d_knn, o3d_radius)
    except ImportError:
        pass
    return libs


def rates(kind, n, nq, repeats, one):
    pts, qs = data(kind, n, nq)
    libs = libraries(one)
    rows = []
    ours = libs["trailbvh"][0](pts)
    d30, _ = ours.query(qs[:1000], k=30)
    r = float(np.median(d30[:, -1]))  # about 30 neighbours a query
    ref = {k: ours.query(qs, k=k)[0].reshape(len(qs), k) for k in KS}
    ref_count = ours.query_ball_point(qs, r, return_length=True)
    for name, (build, knn, radius) in libs.items():
        tree = ours if name == "trailbvh" else build(pts)
        for k in KS:
            d = np.asarray(knn(tree, qs, k), dtype=np.float64).reshape(len(qs), k)
            common.check(np.allclose(d, ref[k], rtol=1e-5, atol=1e-6), f"{name} {kind} k={k}")
            row = {"data": kind, "query": f"kNN k={k}", "library": name}
            row.update(common.timing(tree, lambda: knn(tree, qs, k), nq, repeats, name == "trailbvh"))
            rows.append(row)
        if radius is None:
            continue
        for counts in (False, True):
            res = radius(tree, qs, r, counts)
            got = np.asarray(res) if counts or name == "Open3D NNS" else np.array([len(x) for x in res])
            common.check(np.array_equal(got, ref_count), f"{name} {kind} radius counts")
            if not counts and name != "Open3D NNS":
                mine = ours.query_ball_point(qs[:500], r)
                common.check(all(sorted(a) == sorted(b) for a, b in zip(mine, res[:500])), f"{name} radius sets")
            if counts and name == "Open3D NNS":
                continue  # one output form only
            mode = "counts" if counts else ("CSR arrays" if name == "Open3D NNS" else "lists")
            row = {"data": kind, "query": f"radius ({'counts' if counts else 'lists'})", "library": name, "form": mode}
            row.update(common.timing(tree, lambda: radius(tree, qs, r, counts), nq, repeats, name == "trailbvh"))
            row["r"] = r
            rows.append(row)
    return rows


def memory(kind, n, name):
    pts, _ = data(kind, n, 1)
    build = libraries(False)[name][0]
    seconds, peak, retained = common.build_memory(lambda: build(pts))
    return {"build_s": seconds, "peak_mib": peak, "retained_mib": retained}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="build/python-bench")
    ap.add_argument("--child", choices=("rates", "memory"))
    ap.add_argument("--kind", default="uniform")
    ap.add_argument("--lib")
    ap.add_argument("--one-core", action="store_true")
    a = ap.parse_args()
    if a.child == "rates":
        print(json.dumps(rates(a.kind, a.points, a.queries, a.repeats, a.one_core)))
        return
    if a.child == "memory":
        print(json.dumps(memory(a.kind, a.points, a.lib)))
        return

    script = os.path.abspath(__file__)
    size = ["--points", str(a.points), "--queries", str(a.queries), "--repeats", str(a.repeats)]
    cores = len(os.sched_getaffinity(0))
    rows = []
    for kind in ("uniform", "clustered"):
        one = common.child(script, ["--child", "rates", "--kind", kind, *size], one_core=True)
        allc = common.child(script, ["--child", "rates", "--kind", kind, *size])
        for r1, ra in zip(one, allc):
            assert (r1["library"], r1["query"]) == (ra["library"], ra["query"])
            row = {k: r1[k] for k in ("data", "query", "library")}
            row.update(form=r1.get("form", ""), one_thread=r1["rate"], all_threads=ra["rate"])
            if "overhead" in r1:
                row.update(overhead_one=r1["overhead"], overhead_all=ra["overhead"])
            rows.append(row)
        for name in libraries(False):
            m = common.child(script, ["--child", "memory", "--kind", kind, "--lib", name, *size])
            for row in rows:
                if row["data"] == kind and row["library"] == name:
                    row.update(m)
    ours = {(r["data"], r["query"]): r for r in rows if r["library"] == "trailbvh"}
    print(f"\n{a.points} float32 points, {a.queries} queries; 1 core and all {cores} cores\n")
    print("| data | query | library | build s | peak MiB | 1 thread (Mq/s) | all threads (Mq/s) | trailbvh / peer, 1 thread | all threads |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        o = ours[(r["data"], r["query"])]
        ratio = "" if r is o else f"{o['one_thread'] / r['one_thread']:.2f} | {o['all_threads'] / r['all_threads']:.2f}"
        q = r["query"] + (f" ({r['form']})" if r["form"] == "CSR arrays" else "")
        print(
            f"| {r['data']} | {q} | {r['library']} | {r['build_s']:.2f} | {r['peak_mib']:.0f} |"
            f" {r['one_thread'] / 1e6:.3f} | {r['all_threads'] / 1e6:.3f} | {ratio or ' |'} |"
        )
    common.finish(rows, ours, a.out, "python_points", "kNN and radius search from Python", "data")

if __name__ == "__main__":
    main()
