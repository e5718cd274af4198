"""trailbvh.dask on a LocalCluster of 1 and 2 worker processes (one thread each) against the
single-machine trailbvh.PointIndex on the same points: build time, kNN (k = 10) and radius
(about 30 neighbours) queries per second, the fraction of queries sent to more than their home
partition, and the bytes moved between workers per query. Every answer is checked against the
single-machine index.

    python python/benchmarks/bench_dask.py [--points 4000000] [--queries 200000] [--partitions 2,8,32]

Numbers belong in docs/RESULTS.md (section "Dask"), never in a test.
"""

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402

import dask  # noqa: E402
import dask.array as da  # noqa: E402
from distributed import Client, LocalCluster  # noqa: E402

import trailbvh  # noqa: E402
import trailbvh.dask as tbd  # noqa: E402


def moved(client):
    """Bytes the workers have sent to each other so far."""
    return sum(client.run(lambda dask_worker: dask_worker.transfer_outgoing_bytes_total).values())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=4_000_000)
    ap.add_argument("--queries", type=int, default=200_000)
    ap.add_argument("--partitions", default="2,8,32")
    ap.add_argument("--k", type=int, default=10)
    a = ap.parse_args()
    rng = np.random.default_rng(1)
    pts = rng.random((a.points, 3), dtype=np.float32)
    qs = rng.random((a.queries, 3), dtype=np.float32)
    k = a.k

    local = trailbvh.PointIndex(pts)
    t = time.perf_counter()
    local = trailbvh.PointIndex(pts)
    local_build = time.perf_counter() - t
    d30, _ = local.query(qs[:1000], k=30)
    r = float(np.median(d30[:, -1]))
    ref_d, ref_i = local.query(qs, k=k)
    ref_c = local.query_ball_point(qs, r, return_length=True)
    rates = {}
    for w in (1, -1):
        t = time.perf_counter()
        local.query(qs, k=k, workers=w)
        rates[("knn", w)] = a.queries / (time.perf_counter() - t)
        t = time.perf_counter()
        local.query_ball_point(qs, r, workers=w, return_length=True)
        rates[("radius", w)] = a.queries / (time.perf_counter() - t)
    print(f"\n{a.points} uniform float32 points, {a.queries} queries, k = {k}, radius r = {r:.4g} (counts)\n")
    print("| workers | partitions | build s | kNN (Kq/s) | radius (Kq/s) | kNN queries sent to > 1 partition | partitions per query | bytes between workers per kNN query |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    print(
        f"| one machine, 1 thread | | {local_build:.2f} | {rates[('knn', 1)] / 1e3:.0f} | {rates[('radius', 1)] / 1e3:.0f} | | | |"
    )
    print(
        f"| one machine, all threads | | | {rates[('knn', -1)] / 1e3:.0f} | {rates[('radius', -1)] / 1e3:.0f} | | | |"
    )
    points = da.from_array(pts, chunks=(500_000, 3))
    queries = da.from_array(qs, chunks=(50_000, 3))
    for workers in (1, 2):
        with LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster, Client(cluster) as client:
            for parts in (int(p) for p in a.partitions.split(",")):
                t = time.perf_counter()
                index = tbd.PointIndex(points, partitions=parts, client=client)
                build = time.perf_counter() - t
                b0 = moved(client)
                t = time.perf_counter()
                d, i, v = dask.compute(*index.query(queries, k=k, return_partitions=True))
                knn = time.perf_counter() - t
                b1 = moved(client)
                if not (np.array_equal(i, ref_i) and np.array_equal(d, ref_d)):
                    raise SystemExit(f"MISMATCH: kNN, {workers} workers, {parts} partitions")
                t = time.perf_counter()
                c = index.query_ball_point(queries, r, return_length=True).compute()
                rad = time.perf_counter() - t
                if not np.array_equal(c, ref_c):
                    raise SystemExit(f"MISMATCH: radius, {workers} workers, {parts} partitions")
                print(
                    f"| {workers} | {parts} | {build:.2f} | {a.queries / knn / 1e3:.0f} | {a.queries / rad / 1e3:.0f} |"
                    f" {100 * np.mean(v > 1):.1f} % | {np.mean(v):.2f} | {(b1 - b0) / a.queries:.0f} |"
                )
                del index


if __name__ == "__main__":
    main()
