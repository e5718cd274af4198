"""Closest points and rays on meshes from Python: trailbvh.MeshIndex against trimesh
(trimesh.proximity.closest_point; rays through its embreex intersector), point-cloud-utils and
Open3D's RaycastingScene (those installed), on one core and on all cores, on the same queries;
every peer's answers are checked against trailbvh's in the same run. Build time and peak memory of
each build (a fresh process each), and trailbvh's binding overhead (see bench_points.py).

    python python/benchmarks/bench_mesh.py [--data ../shared/datasets] [--queries 100000] [--out DIR]

Scenes: Conference, Sibenik and the Stanford dragon (dragon_vrip_res2) under DATA/meshes, as in
trailbench. Closest-point queries lie near the surface (uniform on the triangles by area, moved by
up to 1 % of the box diagonal); rays are a 512 x 512 pinhole camera's primary rays (closest hit)
and one diffuse bounce from each hit (any hit). trimesh's closest point is a Python loop over an
R-tree: it answers a 2,000-query subset, and its rate is from that subset.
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

# name, file under DATA, camera eye and target as fractions of the box (trailbench's).
SCENES = (
    ("conference", "meshes/conference/conference.ply", (0.15, 0.55, 0.80), (0.75, 0.35, 0.30)),
    ("sibenik", "meshes/sibenik/sibenik.ply", (0.08, 0.30, 0.50), (0.90, 0.30, 0.50)),
    ("dragon", "meshes/stanford_dragon/dragon_vrip_res2.ply", (0.50, 0.50, 3.00), (0.50, 0.50, 0.50)),
)
TRIMESH_QUERIES = 2000


def scene(data_dir, name):
    for n, f, eye, target in SCENES:
        if n == name:
            v, faces = trailbvh.load_mesh(os.path.join(data_dir, f))
            return v, faces, np.array(eye, np.float32), np.array(target, np.float32)
    raise SystemExit(f"unknown scene {name}")


def near_surface(v, f, n, seed=7):
    rng = np.random.default_rng(seed)
    a, b, c = v[f[:, 0]].astype(np.float64), v[f[:, 1]].astype(np.float64), v[f[:, 2]].astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    t = rng.choice(len(f), n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    p = (1 - r1)[:, None] * a[t] + (r1 * (1 - r2))[:, None] * b[t] + (r1 * r2)[:, None] * c[t]
    diag = np.linalg.norm(v.max(0) - v.min(0))
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return (p + 0.01 * diag * rng.random(n)[:, None] * d).astype(np.float32)


def primary_rays(v, eye_f, target_f, size=512):
    lo, hi = v.min(0), v.max(0)
    eye, target = lo + (hi - lo) * eye_f, lo + (hi - lo) * target_f
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0, 1, 0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    h = np.tan(np.radians(30))
    y, x = np.mgrid[0:size, 0:size]
    px, py = (2 * (x.ravel() + 0.5) / size - 1) * h, (1 - 2 * (y.ravel() + 0.5) / size) * h
    d = fwd + px[:, None] * right + py[:, None] * up
    d /= np.linalg.norm(d, axis=1)[:, None]
    return np.ascontiguousarray(np.broadcast_to(eye, d.shape), dtype=np.float32), d.astype(np.float32)


def secondary_rays(v, f, o, d, t, face, seed=11):
    """One cosine-distributed bounce from each hit, about the normal facing the ray."""
    hit = np.isfinite(t)
    o, d, t, face = o[hit], d[hit], t[hit], face[hit]
    a, b, c = v[f[face, 0]], v[f[face, 1]], v[f[face, 2]]
    n = np.cross(b - a, c - a)
    ok = np.linalg.norm(n, axis=1) > 0
    o, d, t, n = o[ok], d[ok], t[ok], n[ok]
    n /= np.linalg.norm(n, axis=1)[:, None]
    n[np.sum(n * d, axis=1) > 0] *= -1
    rng = np.random.default_rng(seed)
    r1, r2 = rng.random(len(n)), rng.random(len(n))
    helper = np.where(np.abs(n[:, :1]) > 0.5, [[0, 1, 0]], [[1, 0, 0]])
    tt = np.cross(n, helper)
    tt /= np.linalg.norm(tt, axis=1)[:, None]
    bt = np.cross(n, tt)
    phi, r = 2 * np.pi * r1, np.sqrt(r2)
    dir2 = (r * np.cos(phi))[:, None] * tt + (r * np.sin(phi))[:, None] * bt + np.sqrt(1 - r2)[:, None] * n
    eps = 1e-5 * np.linalg.norm(v.max(0) - v.min(0))
    org = o + t[:, None] * d + eps * n
    return org.astype(np.float32), dir2.astype(np.float32)


def libraries(one):
    """name -> {"build": f(v, f), query kind: f(index, inputs) -> answer} for the libraries installed."""
    w = 1 if one else -1
    nt = 1 if one else 0
    libs = {
        "trailbvh": {
            "build": lambda v, f: trailbvh.MeshIndex(v, f, workers=w),
            "closest": lambda m, q: m.closest_point(q, workers=w)[1],
            "closest hit": lambda m, od: m.intersect(od[0], od[1], workers=w)[0],
            "any hit": lambda m, od: m.occluded(od[0], od[1], workers=w),
        }
    }
    try:
        import trimesh

        from types import SimpleNamespace

        def tm_build(v, f):
            m = trimesh.Trimesh(v, f, process=False)
            m.triangles_tree  # closest_point's R-tree, built lazily on first use otherwise
            return SimpleNamespace(mesh=m, rays=None)

        entry = {"build": tm_build, "closest": lambda m, q: trimesh.proximity.closest_point(m.mesh, q)[1]}
        try:
            from trimesh.ray.ray_pyembree import RayMeshIntersector

            def rays(m):
                if m.rays is None:  # the intersector (its Embree scene), once per mesh
                    m.rays = RayMeshIntersector(m.mesh)
                return m.rays

            entry["closest hit"] = lambda m, od: rays(m).intersects_first(od[0], od[1])
            entry["any hit"] = lambda m, od: rays(m).intersects_any(od[0], od[1])
            entry["ray build"] = rays
        except ImportError:
            pass
        libs["trimesh"] = entry
    except ImportError:
        pass
    try:
        import point_cloud_utils as pcu

        libs["point-cloud-utils"] = {
            # closest_points_on_mesh builds its tree (libigl's AABB) on every call: the time is
            # build and queries together, as a user pays it.
            "build": lambda v, f: (v, f.astype(np.int32), pcu.RayMeshIntersector(v, f.astype(np.int32))),
            "closest": lambda m, q: pcu.closest_points_on_mesh(q, m[0], m[1])[0],
            "closest hit": lambda m, od: m[2].intersect_rays(od[0], od[1])[2],
        }
    except ImportError:
        pass
    try:
        import open3d as o3d

        def o3d_build(v, f):
            s = o3d.t.geometry.RaycastingScene(nthreads=nt)
            s.add_triangles(o3d.core.Tensor.from_numpy(v), o3d.core.Tensor.from_numpy(f.astype(np.uint32)))
            s.compute_closest_points(o3d.core.Tensor.from_numpy(v[:1]))  # the BVH is built lazily
            return s

        def o3d_rays(od):
            return o3d.core.Tensor.from_numpy(np.ascontiguousarray(np.hstack(od)))

        def o3d_closest(s, q):
            p = s.compute_closest_points(o3d.core.Tensor.from_numpy(q), nthreads=nt)["points"].numpy()
            return np.linalg.norm(p - q, axis=1)

        libs["Open3D RaycastingScene"] = {
            "build": o3d_build,
            "closest": o3d_closest,
            "closest hit": lambda s, od: s.cast_rays(o3d_rays(od), nthreads=nt)["t_hit"].numpy(),
            "any hit": lambda s, od: s.test_occlusions(o3d_rays(od), nthreads=nt).numpy(),
        }
    except ImportError:
        pass
    return libs


def ray_t(v, f, face, o, d):
    """t of each ray (o, d) on triangle f[face] (Moeller-Trumbore, float64; inf when it misses)."""
    a, b, c = (v[f[face, j]].astype(np.float64) for j in range(3))
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.sum(e1 * p, axis=1)
    s = o - a
    qv = np.cross(s, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u, w, t = np.sum(s * p, axis=1) / det, np.sum(d * qv, axis=1) / det, np.sum(e2 * qv, axis=1) / det
    eps = 1e-6
    return np.where((u >= -eps) & (w >= -eps) & (u + w <= 1 + eps) & (t >= 0), t, np.inf)


def agree(name, kind, got, ref, diag, v, f, rays):
    """(fraction of queries answered as trailbvh did, fraction where the peer's answer is worse:
    a closest point farther away or not a number, a ray's hit farther along or missed).
    Where the peer's answer is better than trailbvh's, trailbvh is wrong: any such closest point,
    or more than 0.1 % of such rays (edges shared by two triangles are hit by one library's
    arithmetic and missed by another's), stop the benchmark."""
    got = np.asarray(got)
    tol = 1e-4 * diag
    if kind == "any hit":
        same = got.astype(bool) == ref
        worse = ref & ~got.astype(bool)  # a blocked ray the peer let through
        better = ~same & ~worse
    else:
        if kind == "closest hit" and name == "trimesh":  # a face index, -1 on a miss
            t, face = ref
            peer_t = np.full(len(got), np.inf)
            hit = got >= 0
            peer_t[hit] = t[hit]
            other = hit & (got != face)  # another face: the t at which the ray meets it
            peer_t[other] = ray_t(v, f, got[other], rays[0][other].astype(np.float64), rays[1][other].astype(np.float64))
            ref_d, got = t, peer_t
        else:  # distances (closest point), t (closest hit; inf on a miss)
            ref_d = ref[0] if kind == "closest hit" else ref
            got = np.where(np.isfinite(got) & (got < 1e30), got, np.inf)  # NaN and misses: inf
        with np.errstate(invalid="ignore"):
            diff = got - ref_d
        same = (np.isinf(got) & np.isinf(ref_d)) | (np.abs(diff) <= tol)
        worse = ~same & ((diff > tol) | (np.isinf(got) & ~np.isinf(ref_d)))
        better = ~same & ~worse
    limit = 0 if kind == "closest" else 0.001
    common.check(
        np.mean(better) <= limit,
        f"{name} {kind}: the peer's answer beats trailbvh's on {int(better.sum())} of {len(got)} queries",
    )
    return float(np.mean(same)), float(np.mean(worse))


def rates(data_dir, name, nq, repeats, one):
    v, f, eye, target = scene(data_dir, name)
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    libs = libraries(one)
    ours = libs["trailbvh"]["build"](v, f)
    q = near_surface(v, f, nq)
    o, d = primary_rays(v, eye, target)
    t, face, _, _ = ours.intersect(o, d)
    so, sd = secondary_rays(v, f, o, d, t, face)
    inputs = {"closest": q, "closest hit": (o, d), "any hit": (so, sd)}
    ref = {"closest": ours.closest_point(q)[1], "any hit": ours.occluded(so, sd)}
    ref["closest hit"] = (t, face)
    rows = []
    for lib, fn in libs.items():
        m = ours if lib == "trailbvh" else fn["build"](v, f)
        if "ray build" in fn:
            fn["ray build"](m)
        for kind in ("closest", "closest hit", "any hit"):
            if kind not in fn:
                continue
            x = inputs[kind]
            if lib == "trimesh" and kind == "closest":
                x = q[:TRIMESH_QUERIES]
            n = len(x) if kind == "closest" else len(x[0])
            want = ref[kind]
            if lib == "trimesh" and kind == "closest":
                want = want[:TRIMESH_QUERIES]
            frac, worse = agree(lib, kind, fn[kind](m, x), want, diag, v, f, x if kind != "closest" else None)
            row = {"data": name, "query": kind, "library": lib, "queries": n, "agree": frac, "peer_worse": worse}
            row.update(common.timing(m, lambda: fn[kind](m, x), n, 1 if lib == "trimesh" else repeats, lib == "trailbvh"))
            rows.append(row)
    return rows


def memory(data_dir, name, lib):
    v, f, _, _ = scene(data_dir, name)
    fn = libraries(False)[lib]

    def build():
        m = fn["build"](v, f)
        if "ray build" in fn:
            fn["ray build"](m)
        return m

    seconds, peak, retained = common.build_memory(build)
    return {"build_s": seconds, "peak_mib": peak, "retained_mib": retained}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(HERE, "..", "..", "..", "shared", "datasets"))
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenes", default=",".join(s[0] for s in SCENES))
    ap.add_argument("--out", default="build/python-bench")
    ap.add_argument("--child", choices=("rates", "memory"))
    ap.add_argument("--scene")
    ap.add_argument("--lib")
    ap.add_argument("--one-core", action="store_true")
    a = ap.parse_args()
    if a.child == "rates":
        print(json.dumps(rates(a.data, a.scene, a.queries, a.repeats, a.one_core)))
        return
    if a.child == "memory":
        print(json.dumps(memory(a.data, a.scene, a.lib)))
        return
    script = os.path.abspath(__file__)
    common_args = ["--data", a.data, "--queries", str(a.queries), "--repeats", str(a.repeats)]
    rows = []
    for name in a.scenes.split(","):
        if not os.path.exists(os.path.join(a.data, dict((s[0], s[1]) for s in SCENES)[name])):
            print(f"(no {name} under {a.data}: skipped)", file=sys.stderr)
            continue
        one = common.child(script, ["--child", "rates", "--scene", name, *common_args], one_core=True)
        allc = common.child(script, ["--child", "rates", "--scene", name, *common_args])
        for r1, ra in zip(one, allc):
            row = {k: r1[k] for k in ("data", "query", "library", "queries", "agree", "peer_worse")}
            row.update(one_thread=r1["rate"], all_threads=ra["rate"])
            if "overhead" in r1:
                row.update(overhead_one=r1["overhead"], overhead_all=ra["overhead"])
            rows.append(row)
        for lib in libraries(False):
            m = common.child(script, ["--child", "memory", "--scene", name, "--lib", lib, *common_args])
            for row in rows:
                if row["data"] == name and row["library"] == lib:
                    row.update(m)
    ours = {(r["data"], r["query"]): r for r in rows if r["library"] == "trailbvh"}
    print("\n| scene | query | library | build s | peak MiB | 1 thread (Mq/s) | all threads (Mq/s) | trailbvh / peer, 1 thread | all threads | answers differing (peer's worse) |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        o = ours[(r["data"], r["query"])]
        ratio = " | " if r is o else f"{o['one_thread'] / r['one_thread']:.1f} | {o['all_threads'] / r['all_threads']:.1f}"
        print(
            f"| {r['data']} | {r['query']} | {r['library']} | {r['build_s']:.2f} | {r['peak_mib']:.0f} |"
            f" {r['one_thread'] / 1e6:.4f} | {r['all_threads'] / 1e6:.4f} | {ratio} |"
            f" {100 * (1 - r['agree']):.2f} % ({100 * r['peer_worse']:.2f} %) |"
        )
    common.finish(rows, ours, a.out, "python_mesh", "Closest point and rays from Python", "scene")

if __name__ == "__main__":
    main()
