"""What the Python benchmarks share: timing, the one-core / all-core child processes, peak memory
of a build, and the output (a Markdown table, a CSV and a plot).

"One thread" means one core for every library: the measurement runs in a child process pinned to
CPU 0 (sched_setaffinity before any library starts its thread pool), so libraries that take no
thread argument (pykdtree's OpenMP, Open3D's and Embree's TBB) run on one thread as well, and
libraries that do take one are given 1. "All threads" is a child on every core, each library at its
own maximum (workers=-1, nthreads=0, or its default).
"""

import csv
import json
import os
import subprocess
import sys
import time


def pin_to_one_core():
    """Pin this process to one CPU; call before importing the libraries measured."""
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    os.environ["OMP_NUM_THREADS"] = "1"


def median_seconds(f, repeats):
    t = []
    for _ in range(repeats):
        a = time.perf_counter()
        f()
        t.append(time.perf_counter() - a)
    return sorted(t)[len(t) // 2]


def timing(index, f, n, repeats, ours):
    """{"rate": queries/s (median of `repeats` calls of f)}, and for trailbvh (ours) "overhead":
    the median over the same calls of each call's wall time over the compiled library's own time
    for its batch (index.last_seconds)."""
    if not ours:
        return {"rate": n / median_seconds(f, repeats)}
    wall, ratio = [], []
    for _ in range(repeats):
        a = time.perf_counter()
        f()
        wall.append(time.perf_counter() - a)
        ratio.append(wall[-1] / index.last_seconds)
    return {"rate": n / sorted(wall)[len(wall) // 2], "overhead": sorted(ratio)[len(ratio) // 2]}


def finish(rows, ours, out, stem, title, first_column):
    """The binding-overhead table of trailbvh's rows (`ours`), then OUT/STEM.csv and OUT/STEM.png."""
    print("\nBinding overhead (trailbvh's Python call over the compiled library's time for the same batch):\n")
    print(f"| {first_column} | query | 1 thread | all threads |")
    print("|---|---|---:|---:|")
    for r in ours.values():
        print(f"| {r['data']} | {r['query']} | {r['overhead_one']:.2f} | {r['overhead_all']:.2f} |")
    write_csv(rows, os.path.join(out, stem + ".csv"))
    groups = list(dict.fromkeys((r["data"], r["query"]) for r in rows))
    plot(rows, os.path.join(out, stem + ".png"), title, groups)


def status_kib(field):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{field} not in /proc/self/status")


def build_memory(build):
    """(seconds, peak MiB above the RSS before, retained MiB) of build(); the result is kept alive
    until the RSS after it has been read. Run in a fresh process for figures that do not depend on
    what was freed before (see child())."""
    with open("/proc/self/clear_refs", "w") as f:  # resets VmHWM (the peak) to the current RSS
        f.write("5")
    before = status_kib("VmRSS")
    a = time.perf_counter()
    obj = build()
    seconds = time.perf_counter() - a
    peak, after = status_kib("VmHWM"), status_kib("VmRSS")
    del obj
    return seconds, (peak - before) / 1024.0, (after - before) / 1024.0


def child(script, args, one_core=False):
    """Runs `script --child ...` in a fresh interpreter and returns the JSON it prints last."""
    cmd = [sys.executable, script, *args] + (["--one-core"] if one_core else [])
    out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def check(ok, what):
    if not ok:
        raise SystemExit(f"MISMATCH: {what}")


def write_csv(rows, path):
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    keys = sorted({k for r in rows for k in r})
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def plot(rows, path, title, groups):
    """One bar group per (data, query) in `groups` order, bars per library, one-thread rate as the
    bar and the all-thread rate as a dot; a log scale. Skipped when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print(f"(no matplotlib: {path} not drawn)", file=sys.stderr)
        return
    libs = []
    for r in rows:
        if r["library"] not in libs:
            libs.append(r["library"])
    width = 0.8 / max(1, len(libs))
    fig, ax = plt.subplots(figsize=(max(8, 1.1 * len(groups)), 4.5))
    for j, lib in enumerate(libs):
        xs, one, allt = [], [], []
        for g, key in enumerate(groups):
            for r in rows:
                if r["library"] == lib and (r["data"], r["query"]) == key:
                    xs.append(g + (j - (len(libs) - 1) / 2) * width)
                    one.append(r["one_thread"])
                    allt.append(r["all_threads"])
        if xs:
            ax.bar(xs, one, width, label=lib)
            ax.plot(xs, allt, "k.", markersize=4)
    ax.set_yscale("log")
    ax.set_ylabel("queries per second (bar: 1 thread, dot: all threads)")
    ax.set_xticks(range(len(groups)))
    ax.set_xticklabels([f"{d}\n{q}" for d, q in groups], fontsize=7)
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=110)
