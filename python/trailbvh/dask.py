"""Exact kNN and radius search over point sets partitioned across a Dask cluster.

    import dask.array as da, trailbvh.dask as tbd
    points = da.from_zarr("scan.zarr")              # (N, 3), chunked along the rows
    index = tbd.PointIndex(points, partitions=64)   # one trailbvh index per spatial partition
    d, i = index.query(queries, k=10)               # dask arrays (Q, k): exact, global indices
    lists = index.query_ball_point(queries, r)      # dask array (Q,) of lists: exact

How it works (README "Beyond one machine" has the cost model):

* Partitioning: a kd split of a sample of the points (up to 200,000 rows, drawn chunk by chunk)
  cuts space into ``partitions`` cells by median planes. Every input chunk is cut by those planes
  in one task, and each partition gathers its pieces from every chunk (one shuffle) and builds a
  trailbvh index on the worker that gathered them. The partitions stay there as persisted
  futures; only their boxes (tight bounds of their points) and sizes come back to the client.
  A partition keeps its points in global index order, so the index's ties (equal distances in
  index order) are the global ones.
* kNN: each query goes to its home partition (the cell holding it); the k-th distance found there
  (or ``distance_upper_bound``, or infinity when the home holds fewer than k points) bounds a
  ball, and the query goes on to every other partition whose box that ball reaches. The
  candidates are merged by (distance, global index). Since every partition answers its own k best
  by the same rule and a partition outside the ball holds nothing closer than the bound, the
  merged k best equal the single-machine answer, ties included.
* Radius search: a query goes to every partition whose box is within r; the lists are joined.

Queries are dask arrays (or numpy), results are dask arrays chunked like the queries; nothing
gathers the points or the results on the client. Each task runs the library on one thread
(Dask's workers are the parallelism).
"""

from __future__ import annotations

import math
from typing import Any, List, Optional, Tuple

import numpy as np

import dask
import dask.array as da
from dask.sizeof import sizeof

from . import PointIndex as _LocalIndex
from . import _wide_collapse

__all__ = ["PointIndex"]

_SAMPLE = 200_000
_F32_EPS = float(np.finfo(np.float32).eps)


class _Partition:
    """The points of one partition (in global index order), their global indices and a
    trailbvh index over them. Pickles as the points and indices; the index is rebuilt where it
    is unpickled (when Dask moves or spills a partition)."""

    def __init__(
        self,
        points: np.ndarray,
        ids: np.ndarray,
        arity: int,
        leaf_size: int,
        quantize: bool = False,
        wide_collapse: str = "sah",
    ):
        self.points, self.ids, self.arity, self.leaf_size = points, ids, arity, leaf_size
        self.quantize, self.wide_collapse = quantize, wide_collapse
        self.index = (
            _LocalIndex(
                points, arity=arity, leaf_size=leaf_size, workers=1, quantize=quantize, wide_collapse=wide_collapse
            )
            if len(ids)
            else None
        )

    def __getstate__(self):
        return self.points, self.ids, self.arity, self.leaf_size, self.quantize, self.wide_collapse

    def __setstate__(self, state):
        self.__init__(*state)

    def nbytes(self) -> int:
        return self.points.nbytes + self.ids.nbytes + (self.index.memory_bytes if self.index else 0)

    def summary(self) -> Tuple[int, np.ndarray, int]:
        if not len(self.ids):
            return 0, np.full((2, 3), np.nan), self.nbytes()
        return len(self.ids), np.stack([self.points.min(0), self.points.max(0)]).astype(np.float64), self.nbytes()


@sizeof.register(_Partition)
def _sizeof_partition(p: _Partition) -> int:
    # What Dask counts against a worker's memory limit (and spills when it must).
    return p.nbytes()


# ---- the kd split of a sample: the partition cells ----


class _Cells:
    """A kd tree of split planes: node j splits on axis[j] at value[j] (x < value: left), or is
    leaf partition leaf[j] (>= 0). It covers all of space: every point has a cell."""

    def __init__(self, sample: np.ndarray, partitions: int):
        self.axis: List[int] = []
        self.value: List[float] = []
        self.left: List[int] = []
        self.right: List[int] = []
        self.leaf: List[int] = []
        self._next = 0
        self._build(np.asarray(sample, dtype=np.float32), partitions)
        self.axis_a = np.array(self.axis, dtype=np.int64)
        self.value_a = np.array(self.value, dtype=np.float32)
        self.left_a = np.array(self.left, dtype=np.int64)
        self.right_a = np.array(self.right, dtype=np.int64)
        self.leaf_a = np.array(self.leaf, dtype=np.int64)

    def _node(self) -> int:
        for lst in (self.axis, self.value, self.left, self.right, self.leaf):
            lst.append(0 if lst is not self.leaf else -1)
        return len(self.leaf) - 1

    def _build(self, s: np.ndarray, parts: int) -> int:
        j = self._node()
        if parts == 1:
            self.leaf[j] = self._next
            self._next += 1
            return j
        lo_parts = parts // 2
        if len(s):
            ext = s.max(0) - s.min(0)
            ax = int(np.argmax(ext))
            c = np.sort(s[:, ax])
            v = float(c[min(len(c) - 1, (len(c) * lo_parts) // parts)])
        else:
            ax, v = 0, 0.0
        self.axis[j], self.value[j] = ax, v
        below = s[:, ax] < v if len(s) else np.zeros(0, dtype=bool)
        self.left[j] = self._build(s[below], lo_parts)
        self.right[j] = self._build(s[~below], parts - lo_parts)
        return j

    def assign(self, x: np.ndarray) -> np.ndarray:
        """The partition of each row of x."""
        node = np.zeros(len(x), dtype=np.int64)
        active = np.flatnonzero(self.leaf_a[node] < 0)
        while len(active):
            n = node[active]
            right = x[active, self.axis_a[n]] >= self.value_a[n]
            node[active] = np.where(right, self.right_a[n], self.left_a[n])
            active = active[self.leaf_a[node[active]] < 0]
        return self.leaf_a[node]


# ---- tasks (run on the workers) ----


def _sample(block: np.ndarray, n: int, seed: int) -> np.ndarray:
    block = np.asarray(block)
    if len(block) <= n:
        return block.astype(np.float32)
    pick = np.random.default_rng(seed).choice(len(block), n, replace=False)
    return block[np.sort(pick)].astype(np.float32)


def _check_block(block: np.ndarray, start: int) -> np.ndarray:
    b = np.ascontiguousarray(block, dtype=np.float32)
    if b.ndim != 2 or b.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3) (a chunk has shape {b.shape})")
    bad = ~np.isfinite(b).all(axis=1)
    if bad.any():
        raise ValueError(f"points: row {start + int(np.flatnonzero(bad)[0])} is not finite")
    return b


def _split(block: np.ndarray, start: int, cells: _Cells, parts: int) -> tuple:
    """One input chunk cut into its pieces, one per partition: (points, global indices)."""
    b = _check_block(block, start)
    home = cells.assign(b)
    order = np.argsort(home, kind="stable")  # within a piece, rows stay in index order
    bounds = np.searchsorted(home[order], np.arange(parts + 1))
    ids = start + order.astype(np.int64)
    return tuple((b[order[bounds[p] : bounds[p + 1]]], ids[bounds[p] : bounds[p + 1]]) for p in range(parts))


def _gather(arity: int, leaf_size: int, quantize: bool, wide_collapse: str, *pieces) -> _Partition:
    pts = np.concatenate([p[0] for p in pieces]) if pieces else np.zeros((0, 3), np.float32)
    ids = np.concatenate([p[1] for p in pieces]) if pieces else np.zeros(0, np.int64)
    return _Partition(np.ascontiguousarray(pts, dtype=np.float32), ids, arity, leaf_size, quantize, wide_collapse)


def _summary(part: _Partition):
    return part.summary()


def _box_distance(qd: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Distance (float64) from each query (float64 rows) to a box (2, 3)."""
    gap = np.maximum(box[0] - qd, 0.0) + np.maximum(qd - box[1], 0.0)
    return np.sqrt(np.einsum("ij,ij->i", gap, gap))


def _slack(qscale: np.ndarray, box: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """How far past `bound` a box may lie and still hold a point the library finds within it:
    its float32 distances round, relative to the coordinates' size (qscale: each query's largest
    absolute coordinate). Going too far only costs a query; too short would lose an answer."""
    scale = qscale + np.nanmax(np.abs(box))
    return 8.0 * _F32_EPS * (scale + np.where(np.isfinite(bound), bound, 0.0))


def _check_queries(queries: np.ndarray) -> np.ndarray:
    """One chunk of queries as contiguous float32 (Q, 3); ValueError when bad."""
    q = np.ascontiguousarray(queries, dtype=np.float32)
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"queries must have shape (Q, 3) (a chunk has shape {q.shape})")
    if not np.isfinite(q).all():
        raise ValueError("queries must be finite (a chunk holds NaN or infinity)")
    return q


def _reaching(q: np.ndarray, boxes, counts, bound: np.ndarray, home: Optional[np.ndarray] = None) -> tuple:
    """Per partition, the (rows, coordinates) of the queries whose ball (radius `bound`, with
    the float32 margin of _slack) reaches its box; empty partitions get none, and neither does
    a query's own home partition when `home` is given."""
    qd = q.astype(np.float64)
    qscale = np.abs(qd).max(axis=1)
    out = []
    for p in range(len(counts)):
        if counts[p] == 0:
            out.append((np.zeros(0, np.int64), np.zeros((0, 3), np.float32)))
            continue
        go = _box_distance(qd, boxes[p]) <= bound + _slack(qscale, boxes[p], bound)
        if home is not None:
            go &= home != p
        rows = np.flatnonzero(go)
        out.append((rows, q[rows]))
    return tuple(out)


def _route_home(queries: np.ndarray, cells: _Cells, parts: int) -> tuple:
    """The queries of one chunk, cut by home partition: per partition (rows, coordinates)."""
    q = _check_queries(queries)
    home = cells.assign(q)
    out = []
    for p in range(parts):
        rows = np.flatnonzero(home == p)
        out.append((rows, q[rows]))
    return tuple(out)


def _knn_piece(part: _Partition, piece, k: int, dub: float):
    """(rows, distances (m, k), global indices (m, k)) of a piece's queries in one partition;
    missing neighbours are inf / -1."""
    rows, q = piece[0], piece[1]
    m = len(rows)
    if m == 0 or part.index is None:
        return rows, np.full((m, k), np.inf), np.full((m, k), -1, np.int64)
    d, i = part.index.query(q, k=k, distance_upper_bound=dub, workers=1)
    # Missing neighbours come back as distance inf and local index n: global index -1.
    i = i.reshape(m, k)
    n = len(part.ids)
    g = part.ids.take(np.minimum(i, n - 1))
    g[i >= n] = -1
    return rows, d.reshape(m, k), g


def _route_more(queries, first, boxes, counts, k: int, dub: float) -> tuple:
    """After the home round: each query's ball (its k-th distance at home, else dub) and the
    other partitions it reaches. Returns the home answers (rows-aligned (Q, k) distances and
    indices) and, per partition, the (rows, coordinates) that must go there."""
    q = np.ascontiguousarray(queries, dtype=np.float32)
    n = len(q)
    d = np.full((n, k), np.inf)
    g = np.full((n, k), -1, np.int64)
    home = np.full(n, -1, np.int64)
    for p, (rows, dp, gp) in enumerate(first):
        d[rows], g[rows], home[rows] = dp, gp, p
    return (d, g) + _reaching(q, boxes, counts, np.minimum(d[:, -1], dub), home)


def _merge_knn(home_d, home_g, k: int, n_total: int, squeeze: bool, *more):
    """The k best of the home answers and every further partition's, by (distance, index).
    Only the rows that got answers from further partitions are merged; the others keep their
    home answer, which is already in that order."""
    n = len(home_d)
    d, i = home_d.copy(), home_g.copy()
    visits = np.ones(n, np.int64)
    extra = [m for m in more if len(m[0])]
    if extra:
        rows_x = np.unique(np.concatenate([m[0] for m in extra]))
        slot = np.full(n, -1, np.int64)
        slot[rows_x] = np.arange(len(rows_x))
        rows = [np.repeat(np.arange(len(rows_x)), k)]
        ds, gs = [home_d[rows_x].ravel()], [home_g[rows_x].ravel()]
        for r, dp, gp in extra:
            rows.append(np.repeat(slot[r], k))
            ds.append(dp.ravel())
            gs.append(gp.ravel())
            np.add.at(visits, r, 1)
        rows_a, d_a, g_a = np.concatenate(rows), np.concatenate(ds), np.concatenate(gs)
        keep = g_a >= 0
        rows_a, d_a, g_a = rows_a[keep], d_a[keep], g_a[keep]
        order = np.lexsort((g_a, d_a, rows_a))
        rows_a, d_a, g_a = rows_a[order], d_a[order], g_a[order]
        start = np.searchsorted(rows_a, np.arange(len(rows_x)))
        rank = np.arange(len(rows_a)) - start[rows_a]
        take = rank < k
        dx = np.full((len(rows_x), k), np.inf)
        gx = np.full((len(rows_x), k), -1, np.int64)
        dx[rows_a[take], rank[take]] = d_a[take]
        gx[rows_a[take], rank[take]] = g_a[take]
        d[rows_x], i[rows_x] = dx, gx
    i[i < 0] = n_total
    if squeeze:
        d, i = d[:, 0], i[:, 0]
    return d, i, visits


def _route_radius(queries, boxes, counts, r: float) -> tuple:
    """The queries of one chunk, per partition within r of them: (rows, coordinates)."""
    q = _check_queries(queries)
    return _reaching(q, boxes, counts, np.full(len(q), r))


def _radius_piece(part: _Partition, piece, r: float):
    """(rows, counts, global indices (CSR)) of a piece's queries in one partition."""
    rows, q = piece
    if len(rows) == 0 or part.index is None:
        return rows, np.zeros(len(rows), np.int64), np.zeros(0, np.int64)
    # The compiled core's compressed rows, not Python lists (the package's own core).
    offsets, idx, _ = part.index._core.radius(
        np.ascontiguousarray(q, dtype=np.float32), r, np.zeros(0, np.float32), False, "stack", 1, 0, False
    )
    return rows, np.diff(offsets), part.ids[idx]


def _merge_radius(n: int, return_length: bool, *pieces):
    count = np.zeros(n, np.int64)
    for rows, c, _ in pieces:
        np.add.at(count, rows, c)
    if return_length:
        return count
    rows_all = np.concatenate([np.repeat(rows, c) for rows, c, _ in pieces] or [np.zeros(0, np.int64)])
    ids_all = np.concatenate([g for _, _, g in pieces] or [np.zeros(0, np.int64)])
    order = np.lexsort((ids_all, rows_all))  # each list sorted by index, as cKDTree's default
    ids_all = ids_all[order]
    out = np.empty(n, dtype=object)
    starts = np.concatenate([[0], np.cumsum(count)])
    for j in range(n):
        out[j] = ids_all[starts[j] : starts[j + 1]].tolist()
    return out


# ---- the client side ----


def _as_dask_points(x: Any, name: str) -> da.Array:
    a = x if isinstance(x, da.Array) else da.from_array(np.asarray(x), chunks=(max(1, min(len(x), 1 << 20)), 3))
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3) (got {a.shape})")
    if any(math.isnan(c) for c in a.chunks[0]):
        a = a.compute_chunk_sizes()
    if len(a.chunks[1]) != 1:
        a = a.rechunk({1: 3})
    return a


class PointIndex:
    """Points partitioned in space across a Dask cluster, one trailbvh index per partition,
    for exact kNN and radius search.

    Parameters
    ----------
    points : dask array or array_like, shape (n, 3)
        The points (float32 is kept as it is; other types are converted in the tasks), chunked
        along the rows. Every chunk is read twice: once for the sample, once for the shuffle.
    partitions : int
        Spatial partitions (each one trailbvh index, on one worker). Default: twice the
        workers' threads.
    client : distributed.Client, optional
        Default: the current client (``distributed.get_client()``).
    arity, leaf_size, quantize, wide_collapse :
        As for ``trailbvh.PointIndex`` (``quantize=True``: each partition's tree in about half the
        memory, same answers; ``wide_collapse``: how each partition's wide tree is collapsed,
        same answers).
    sample : int
        Rows drawn (chunk by chunk) to place the split planes.

    Attributes
    ----------
    n : int
        Number of points.
    partitions : int
    counts : ndarray (partitions,)
        Points in each partition.
    boxes : ndarray (partitions, 2, 3)
        Each partition's bounding box (NaN when empty).
    memory_bytes : int
        Bytes the partitions hold on the workers: their points, global indices and indexes.
    """

    def __init__(
        self,
        points: Any,
        partitions: Optional[int] = None,
        client: Any = None,
        arity: int = 4,
        leaf_size: int = 16,
        sample: int = _SAMPLE,
        quantize: bool = False,
        wide_collapse: str = "sah",
    ):
        from distributed import get_client, wait

        self.client = client if client is not None else get_client()
        if partitions is None:
            partitions = 2 * max(1, sum(self.client.nthreads().values()))
        if int(partitions) != partitions or partitions < 1:
            raise ValueError(f"partitions must be an integer >= 1 (got {partitions!r})")
        if arity not in (2, 4, 8):
            raise ValueError(f"arity must be 2, 4 or 8 (got {arity!r})")
        if not leaf_size >= 1:
            raise ValueError(f"leaf_size must be >= 1 (got {leaf_size!r})")
        if quantize and arity == 2:
            raise ValueError("quantize needs a wide tree: arity 4 or 8 (got arity 2)")
        wide_collapse = _wide_collapse(wide_collapse)
        self.partitions = P = int(partitions)
        pts = _as_dask_points(points, "points")
        self.n = int(pts.shape[0])
        blocks = pts.to_delayed().ravel()
        starts = np.concatenate([[0], np.cumsum(pts.chunks[0])]).astype(np.int64)

        # 1. The split planes, from a sample drawn chunk by chunk.
        per = max(1, -(-int(sample) // max(1, len(blocks))))
        tasks = [dask.delayed(_sample)(b, per, 7919 * j + 1) for j, b in enumerate(blocks)]
        drawn = self.client.compute(tasks, sync=True)
        self._cells = _Cells(np.concatenate(drawn) if drawn else np.zeros((0, 3), np.float32), P)

        # 2. One shuffle: every chunk cut into pieces, every partition gathering its pieces and
        #    building its index where it gathered them; kept there.
        cells = self._cells
        split = [
            dask.delayed(_split, nout=P, pure=True)(b, int(starts[j]), cells, P) for j, b in enumerate(blocks)
        ]
        parts = [
            dask.delayed(_gather, pure=True)(arity, leaf_size, quantize, wide_collapse, *[s[p] for s in split])
            for p in range(P)
        ]
        self._parts = self.client.compute(parts)  # futures: the partitions stay on the workers
        # Where each partition lives: its tasks are pinned there, so that Dask never copies an
        # index to another worker to balance load (a copy costs its memory and a rebuild).
        wait(self._parts)
        who = self.client.who_has(self._parts)
        self._homes = [list(who[f.key]) for f in self._parts]
        summary = self.client.gather(
            [
                self.client.submit(_summary, f, workers=w, allow_other_workers=False, pure=False)
                for f, w in zip(self._parts, self._homes)
            ]
        )
        self.counts = np.array([s[0] for s in summary], dtype=np.int64)
        self.boxes = np.stack([s[1] for s in summary]) if summary else np.zeros((0, 2, 3))
        self.memory_bytes = int(sum(s[2] for s in summary))

    def _on(self, p: int, f, routed, at: int, *args):
        """The task f(partition p, routed[at], *args), to run on the worker holding partition p.
        The piece's getitem is made under the same restriction, so that when Dask fuses the two
        tasks the fused one keeps it."""
        with dask.annotate(workers=self._homes[p], allow_other_workers=False):
            return dask.delayed(f, pure=True)(self._parts[p], routed[at], *args)

    def _start(self, parts, k: int) -> da.Array:
        """Submits the chunks' tasks and returns them as one dask array over their futures.

        Submitted at once, without Dask's graph optimisation: its task fusion drops the worker
        restrictions of fused tasks (dask 2026.11), and a query task that runs away from its
        partition makes Dask copy the whole index to it."""
        if not parts:
            return da.zeros((0,) if k == 1 else (0, k), chunks=1)
        futures = self.client.compute([p[0] for p in parts], optimize_graph=False)
        return da.concatenate([da.from_delayed(f, shape, dtype=dt) for f, (_, shape, dt) in zip(futures, parts)])

    def __len__(self) -> int:
        return self.n

    def query(
        self,
        x: Any,
        k: int = 1,
        distance_upper_bound: float = np.inf,
        return_partitions: bool = False,
    ):
        """The k nearest points of each query, as ``trailbvh.PointIndex.query`` (and
        ``scipy.spatial.cKDTree.query``) answers them on one machine, exactly.

        Parameters
        ----------
        x : dask array or array_like, shape (Q, 3)
            Query points, chunked along the rows; the results are chunked the same way.
        k : int
            Neighbours a query (>= 1).
        distance_upper_bound : float
            Only neighbours closer than this.
        return_partitions : bool
            Also return, per query, how many partitions it was sent to (1: its home only).

        Returns
        -------
        d, i : dask arrays (Q, k) float64 and int64 ((Q,) for k = 1)
            Distances in increasing order (equal ones by index), and global indices into the
            points; missing neighbours are ``inf`` and index ``n``.
        visits : dask array (Q,) int64, with return_partitions
        """
        if int(k) != k or k < 1:
            raise ValueError(f"k must be an integer >= 1 (got {k!r})")
        k = int(k)
        dub = float(distance_upper_bound)
        if not dub > 0:
            raise ValueError(f"distance_upper_bound must be > 0 (got {distance_upper_bound!r})")
        q = _as_dask_points(x, "x")
        P, cells, boxes, counts = self.partitions, self._cells, self.boxes, self.counts
        ds, is_, vs = [], [], []
        for j, block in enumerate(q.to_delayed().ravel()):
            m = int(q.chunks[0][j])
            home = dask.delayed(_route_home, nout=P, pure=True)(block, cells, P)
            first = [self._on(p, _knn_piece, home, p, k, dub) for p in range(P)]
            more = dask.delayed(_route_more, nout=P + 2, pure=True)(block, first, boxes, counts, k, dub)
            second = [self._on(p, _knn_piece, more, 2 + p, k, dub) for p in range(P)]
            merged = dask.delayed(_merge_knn, nout=3, pure=True)(more[0], more[1], k, self.n, k == 1, *second)
            shape = (m,) if k == 1 else (m, k)
            ds.append((merged[0], shape, np.float64))
            is_.append((merged[1], shape, np.int64))
            vs.append((merged[2], (m,), np.int64))
        d, i, v = (self._start(x, 1 if k == 1 else k) for x in (ds, is_, vs))
        return (d, i, v) if return_partitions else (d, i)

    def query_ball_point(self, x: Any, r: float, return_length: bool = False):
        """Every point within distance r (inclusive) of each query, exactly, as
        ``trailbvh.PointIndex.query_ball_point`` with several points.

        Returns a dask array (Q,) of lists of global indices sorted by index (dtype object), or
        of counts (int64) with ``return_length``.
        """
        r = float(r)
        if not r >= 0:
            raise ValueError(f"r must be >= 0 (got {r!r})")
        q = _as_dask_points(x, "x")
        P, boxes, counts = self.partitions, self.boxes, self.counts
        out = []
        for j, block in enumerate(q.to_delayed().ravel()):
            m = int(q.chunks[0][j])
            routed = dask.delayed(_route_radius, nout=P, pure=True)(block, boxes, counts, r)
            pieces = [self._on(p, _radius_piece, routed, p, r) for p in range(P)]
            merged = dask.delayed(_merge_radius, pure=True)(m, bool(return_length), *pieces)
            out.append((merged, (m,), np.int64 if return_length else object))
        return self._start(out, 1)


