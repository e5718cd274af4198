"""trailbvh: BVH spatial queries with restart-trail traversal.

``PointIndex`` answers k-nearest-neighbour and radius queries with the interface of
``scipy.spatial.cKDTree`` (``query``, ``query_ball_point``); ``MeshIndex`` answers closest-point
queries as ``trimesh.proximity.closest_point`` does, and closest-hit and any-hit rays.
``load_mesh`` and ``load_points`` read OBJ, PLY, OFF, STL meshes and XYZ, PLY, PCD point files.

Every query runs in the compiled library with the GIL released, on ``workers`` threads of its
own (``-1``: every core). Coordinates are float32 inside: float32 input is used as it is, other
dtypes and non-contiguous arrays are converted once. Bad input raises ``ValueError`` with the
library's message, file errors ``OSError``.
"""

from __future__ import annotations

import numbers
from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np

from . import _trailbvh

__all__ = ["PointIndex", "MeshIndex", "load_mesh", "load_points", "TRAVERSALS", "__version__"]
__version__ = "1.5.0"

#: The traversal policies every query accepts; every one gives the same answers.
TRAVERSALS = ("stack",) + tuple(f"short{i}" for i in range(1, 9)) + ("trail", "trail2", "best")

ArrayLike = Any


def _threads(workers: int) -> int:
    """scipy's ``workers``: -1 for every core, else a positive count (0 is the library's 'all')."""
    if not isinstance(workers, numbers.Integral) or isinstance(workers, bool):
        raise ValueError(f"workers must be an integer (got {workers!r})")
    if workers == -1:
        return 0
    if workers < 1:
        raise ValueError(f"workers must be -1 (every core) or >= 1 (got {workers})")
    return int(workers)


def _wide_collapse(wide_collapse: str) -> str:
    if wide_collapse not in ("sah", "greedy"):
        raise ValueError(f"wide_collapse must be 'sah' or 'greedy' (got {wide_collapse!r})")
    return str(wide_collapse)


def _interleave(interleave: int) -> int:
    if not isinstance(interleave, numbers.Integral) or not 0 <= interleave <= _trailbvh.max_interleave:
        raise ValueError(
            f"interleave must be 0 (automatic) to {_trailbvh.max_interleave} queries in flight (got {interleave!r})"
        )
    return int(interleave)


def _traversal(traversal: str) -> str:
    if traversal not in TRAVERSALS:
        raise ValueError(f"unknown traversal {traversal!r} (expected one of {', '.join(TRAVERSALS)})")
    return traversal


def _points(x: ArrayLike, what: str) -> Tuple[np.ndarray, Tuple[int, ...]]:
    """A contiguous float32 (N, 3) view or copy of x (shape tuple + (3,)), and the tuple."""
    a = np.asarray(x)
    if a.dtype == object or not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"{what} must be an array of numbers (got dtype {a.dtype})")
    if a.ndim < 1 or a.shape[-1] != 3:
        raise ValueError(f"{what} must have shape (..., 3) (got {a.shape})")
    lead = a.shape[:-1]
    flat = np.ascontiguousarray(a.reshape(-1, 3), dtype=np.float32)
    return flat, lead


def _stats(index: Any, s: dict) -> None:
    # The core reports {"seconds": ...} always, and the counters too when they were asked for.
    index.last_seconds = s["seconds"]
    if len(s) > 1:
        index.last_stats = s


class PointIndex:
    """A BVH over 3D points, for k-nearest-neighbour and radius queries: a drop-in for
    ``scipy.spatial.cKDTree`` for those two calls.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        The points, float32 or float64 (or integers), any memory order. They are copied into
        the index (in leaf order); the array may change or go away afterwards.
    arity : {2, 4, 8}
        Children per node of the tree (default 4, the fastest for kNN).
    leaf_size : int
        Points per leaf (default 16, leaves filled).
    workers : int
        Threads for the build (-1: every core).
    quantize : bool
        Arity 4 or 8 only: store child boxes as 8-bit planes (a 4-wide node in one cache line);
        the same answers in less memory, usually a little slower (default False).
    wide_collapse : {"sah", "greedy"}
        Arity 4 or 8: how the wide tree is made from the binary one, by the least SAH cost
        (default) or by the older greedy rule; the same answers. See docs/RESULTS.md, "The wide
        trees collapsed by the SAH".

    Attributes
    ----------
    n : int
        Number of points. ``m`` is 3.
    quantized : bool
        Whether the tree's child boxes are quantised (``quantize``).
    last_stats : dict or None
        Traversal counters of the last query made with ``stats=True``, and its ``seconds``.
    last_seconds : float or None
        Wall time of the last query's call into the compiled library (the traversal itself,
        without the conversions to and from numpy): what a C++ caller of the same batch would
        time. The query's own wall time minus this is the binding's overhead.
    """

    def __init__(
        self,
        points: ArrayLike,
        arity: int = 4,
        leaf_size: int = 16,
        workers: int = -1,
        quantize: bool = False,
        wide_collapse: str = "sah",
    ):
        data, lead = _points(points, "points")
        if len(lead) != 1:
            raise ValueError(f"points must have shape (n, 3) (got {np.shape(points)})")
        if arity not in (2, 4, 8):
            raise ValueError(f"arity must be 2, 4 or 8 (got {arity!r})")
        self._core = _trailbvh.PointIndex(
            data, int(arity), int(leaf_size), _threads(workers), bool(quantize), _wide_collapse(wide_collapse)
        )
        self.n = int(data.shape[0])
        self.m = 3
        self.arity = int(arity)
        self.quantized = bool(self._core.quantized)
        self.last_stats: Optional[dict] = None
        self.last_seconds: Optional[float] = None

    @property
    def size(self) -> int:
        """Number of points (``n``)."""
        return self.n

    @property
    def memory_bytes(self) -> int:
        """Bytes the index holds: its trees and its copy of the points."""
        return int(self._core.memory_bytes)

    def query(
        self,
        x: ArrayLike,
        k: Union[int, Sequence[int]] = 1,
        eps: float = 0,
        p: float = 2,
        distance_upper_bound: float = np.inf,
        workers: int = 1,
        *,
        traversal: str = "stack",
        interleave: int = 0,
        stats: bool = False,
    ):
        """Query the index for nearest neighbours, as ``scipy.spatial.cKDTree.query``.

        Parameters
        ----------
        x : array_like, last dimension 3
            An array of points to query.
        k : int or Sequence[int]
            The number of nearest neighbours to return, or a list of the k-th nearest neighbours
            to return, starting from 1.
        eps : nonnegative float
            Accepted for scipy compatibility; the answers are always exact (which satisfies any
            eps).
        p : float
            Only 2 (Euclidean) is supported; anything else raises ValueError.
        distance_upper_bound : nonnegative float
            Return only neighbours closer than this distance (strictly, as scipy).
        workers : int
            Threads of the library's own (-1: every core).
        traversal : str
            How the tree is walked (one of ``TRAVERSALS``); every one gives the same answer.
        interleave : int
            Queries in flight per thread (1 to 64; 0: automatic, by index size).
        stats : bool
            Record the traversal counters in ``last_stats``.

        Returns
        -------
        d : float or array of floats
            The distances to the nearest neighbours. If x has shape ``tuple + (3,)``, d has shape
            ``tuple + (k,)``; when k == 1 (an int) the last dimension is squeezed. Missing
            neighbours (k > n, or beyond ``distance_upper_bound``) are ``inf``.
        i : integer or array of integers
            The neighbours' indices into the points, shaped as d; missing neighbours are ``n``.

        Notes
        -----
        Neighbours at equal distances come in order of index (scipy promises no order among
        ties). Distances are computed in float32 and returned as float64, so they agree with
        scipy's (computed in float64) to float32's precision.
        """
        if p != 2:
            raise ValueError(f"trailbvh answers Euclidean (p = 2) queries only (got p = {p!r})")
        if not eps >= 0:
            raise ValueError(f"eps must be >= 0 (got {eps!r})")
        if not distance_upper_bound >= 0:
            raise ValueError(f"distance_upper_bound must be >= 0 (got {distance_upper_bound!r})")
        if isinstance(k, numbers.Integral) and not isinstance(k, bool):
            ks = None
            if k < 1:
                raise ValueError(f"k must be >= 1 (got {k})")
            kmax = int(k)
        else:
            ks = np.asarray(k, dtype=np.intp).ravel()
            if ks.size == 0 or np.any(ks < 1):
                raise ValueError(f"k must be an int >= 1 or a sequence of ranks >= 1 (got {k!r})")
            kmax = int(ks.max())
        flat, lead = _points(x, "x")
        d2, idx, s = self._core.knn(
            flat,
            kmax,
            float(distance_upper_bound),
            _traversal(traversal),
            _threads(workers),
            _interleave(interleave),
            bool(stats),
        )
        _stats(self, s)
        d = np.sqrt(d2, dtype=np.float64)
        i = idx.astype(np.intp, copy=False)
        if np.isfinite(distance_upper_bound):
            far = ~(d < distance_upper_bound)  # strictly within the bound, as scipy
            d[far] = np.inf
            i[far] = self.n
        if ks is not None:
            d, i = d[:, ks - 1], i[:, ks - 1]
            return d.reshape(lead + (ks.size,)), i.reshape(lead + (ks.size,))
        if kmax == 1:
            d, i = d[:, 0], i[:, 0]
            if lead == ():
                return d[0], i[0]
            return d.reshape(lead), i.reshape(lead)
        return d.reshape(lead + (kmax,)), i.reshape(lead + (kmax,))

    def query_ball_point(
        self,
        x: ArrayLike,
        r: ArrayLike,
        p: float = 2.0,
        eps: float = 0,
        workers: int = 1,
        return_sorted: Optional[bool] = None,
        return_length: bool = False,
        *,
        traversal: str = "stack",
        interleave: int = 0,
        stats: bool = False,
    ):
        """Find all points within distance r of point(s) x, as
        ``scipy.spatial.cKDTree.query_ball_point``.

        Parameters
        ----------
        x : array_like, shape tuple + (3,)
            The point or points to search for neighbours of.
        r : array_like, float
            The radius of points to return (inclusive), broadcast to the shape of x's leading
            dimensions.
        p, eps :
            p must be 2; eps >= 0 is accepted and the answer is exact.
        workers : int
            Threads of the library's own (-1: every core).
        return_sorted : bool or None
            True: each list sorted by index; False: in order of distance (then index); None
            (scipy's default): sorted for several points, distance order for a single point.
        return_length : bool
            Return the number of points within r instead of the lists.
        traversal, interleave, stats :
            As for ``query``.

        Returns
        -------
        results : list or array of lists
            For a single point, a list of the indices of its neighbours; for an array of points,
            an object array of shape tuple holding such lists (or ints, with return_length).
        """
        if p != 2:
            raise ValueError(f"trailbvh answers Euclidean (p = 2) queries only (got p = {p!r})")
        if not eps >= 0:
            raise ValueError(f"eps must be >= 0 (got {eps!r})")
        flat, lead = _points(x, "x")
        ra = np.asarray(r, dtype=np.float64)
        if ra.ndim == 0:
            rv = float(ra)
            if not rv >= 0:
                raise ValueError(f"r must be >= 0 (got {rv!r})")
            each = np.zeros(0, dtype=np.float32)
            per_query = False
        else:
            try:
                rb = np.broadcast_to(ra, lead)
            except ValueError:
                raise ValueError(f"r of shape {ra.shape} does not broadcast to the query shape {lead}") from None
            each = np.ascontiguousarray(rb.ravel(), dtype=np.float32)
            if each.size and not np.all(each >= 0):
                raise ValueError("r must be >= 0 (and not NaN)")
            rv = 0.0
            per_query = True
        args = (flat, rv, each, per_query, _traversal(traversal), _threads(workers), _interleave(interleave), bool(stats))
        if return_length:
            offsets, _, s = self._core.radius(*args)
            _stats(self, s)
            c = np.diff(offsets).astype(np.intp)
            return int(c[0]) if lead == () else c.reshape(lead)
        sort = (lead != ()) if return_sorted is None else bool(return_sorted)
        # The lists are built in the compiled core (rows sorted there on the workers).
        out = np.empty(flat.shape[0], dtype=object)
        _stats(self, self._core.radius_lists(*args, sort, out))
        if lead == ():
            return out[0]
        return out.reshape(lead)


class MeshIndex:
    """A BVH over a triangle mesh: closest points (as ``trimesh.proximity.closest_point``),
    closest-hit and any-hit rays.

    Parameters
    ----------
    vertices : array_like, shape (V, 3)
        Vertex positions, float32 or float64.
    faces : array_like of integers, shape (F, 3)
        Vertex indices of each triangle.
    arity : {2, 4, 8}
        Children per node (default 8, the fastest for rays).
    leaf_size : int
        Triangles per leaf at most (default 4).
    workers : int
        Threads for the build (-1: every core).
    quantize : bool
        As for ``PointIndex`` (default False).
    spatial_splits : float
        Spatial splits (SBVH): a triangle may be referenced from several leaves, each reference
        bounding only its part, up to ``1 + spatial_splits`` references a triangle (default 0: none).
        A slower build (3-10x) for faster rays and closest points where large triangles
        overlap; the same answers. See docs/RESULTS.md, "Spatial splits".
    wide_collapse : {"sah", "greedy"}
        As for ``PointIndex`` (default "sah").

    Attributes
    ----------
    quantized, last_stats, last_seconds :
        As for ``PointIndex``.
    """

    def __init__(
        self,
        vertices: ArrayLike,
        faces: ArrayLike,
        arity: int = 8,
        leaf_size: int = 4,
        workers: int = -1,
        quantize: bool = False,
        spatial_splits: float = 0.0,
        wide_collapse: str = "sah",
    ):
        v, lead = _points(vertices, "vertices")
        if len(lead) != 1:
            raise ValueError(f"vertices must have shape (V, 3) (got {np.shape(vertices)})")
        f = np.asarray(faces)
        if f.ndim != 2 or f.shape[1] != 3 or not (np.issubdtype(f.dtype, np.integer) or f.size == 0):
            raise ValueError(f"faces must be an (F, 3) array of integers (got shape {f.shape}, dtype {f.dtype})")
        if arity not in (2, 4, 8):
            raise ValueError(f"arity must be 2, 4 or 8 (got {arity!r})")
        f = np.ascontiguousarray(f, dtype=np.int64)
        self._core = _trailbvh.MeshIndex(
            v,
            f,
            int(arity),
            int(leaf_size),
            _threads(workers),
            bool(quantize),
            float(spatial_splits),
            _wide_collapse(wide_collapse),
        )
        self.arity = int(arity)
        self.quantized = bool(self._core.quantized)
        self.last_stats: Optional[dict] = None
        self.last_seconds: Optional[float] = None

    @property
    def size(self) -> int:
        """Number of triangles."""
        return int(self._core.size)

    @property
    def memory_bytes(self) -> int:
        """Bytes the index holds: its trees and its copy of the triangles."""
        return int(self._core.memory_bytes)

    def closest_point(
        self,
        points: ArrayLike,
        workers: int = 1,
        *,
        max_distance: float = np.inf,
        return_barycentric: bool = False,
        traversal: str = "stack",
        interleave: int = 0,
        stats: bool = False,
    ):
        """The closest point on the mesh to each of ``points``, as
        ``trimesh.proximity.closest_point(mesh, points)``.

        Returns
        -------
        closest : (m, 3) float64
            The closest point on the mesh (NaN where nothing is within ``max_distance``).
        distance : (m,) float64
            Its distance (inf where nothing was found).
        triangle_id : (m,) int64
            The triangle it lies on (-1 where nothing was found); ties go to the lowest index.
        barycentric : (m, 3) float64, with ``return_barycentric=True``
            Weights of the triangle's three vertices.
        """
        if not max_distance >= 0:
            raise ValueError(f"max_distance must be >= 0 (got {max_distance!r})")
        flat, lead = _points(points, "points")
        pts, d2, face, uv, s = self._core.closest_point(
            flat, float(max_distance), _traversal(traversal), _threads(workers), _interleave(interleave), bool(stats)
        )
        _stats(self, s)
        closest = pts.astype(np.float64).reshape(lead + (3,))
        distance = np.sqrt(d2).reshape(lead)
        triangle_id = face.reshape(lead)
        if not return_barycentric:
            return closest, distance, triangle_id
        u, v = uv[:, 0].astype(np.float64), uv[:, 1].astype(np.float64)
        bary = np.stack([1.0 - u - v, u, v], axis=-1).reshape(lead + (3,))
        return closest, distance, triangle_id, bary

    def _rays(self, origins: ArrayLike, directions: ArrayLike, tmax: ArrayLike):
        o, lead = _points(origins, "origins")
        d, lead_d = _points(directions, "directions")
        if lead != lead_d:
            raise ValueError(f"origins {np.shape(origins)} and directions {np.shape(directions)} differ in shape")
        t = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, dtype=np.float32), lead).ravel())
        return o, d, t, lead

    def intersect(
        self,
        origins: ArrayLike,
        directions: ArrayLike,
        tmax: ArrayLike = np.inf,
        workers: int = 1,
        *,
        traversal: str = "stack",
        interleave: int = 0,
        stats: bool = False,
    ):
        """The closest hit of each ray ``origins + t * directions``, t in [0, tmax].

        Returns ``(t, face, u, v)``: t (float32) is inf and face -1 on a miss; u and v are the
        barycentric weights of the triangle's second and third vertex (the hit point is
        ``(1 - u - v) v0 + u v1 + v v2``). Equal t keeps the lowest face index.
        """
        o, d, t, lead = self._rays(origins, directions, tmax)
        tt, face, u, v, s = self._core.intersect(
            o, d, t, _traversal(traversal), _threads(workers), _interleave(interleave), bool(stats)
        )
        _stats(self, s)
        return tt.reshape(lead), face.reshape(lead), u.reshape(lead), v.reshape(lead)

    def occluded(
        self,
        origins: ArrayLike,
        directions: ArrayLike,
        tmax: ArrayLike = np.inf,
        workers: int = 1,
        *,
        traversal: str = "stack",
        interleave: int = 0,
        stats: bool = False,
    ):
        """Whether each ray hits anything with t in [0, tmax]: a bool array."""
        o, d, t, lead = self._rays(origins, directions, tmax)
        blocked, s = self._core.occluded(
            o, d, t, _traversal(traversal), _threads(workers), _interleave(interleave), bool(stats)
        )
        _stats(self, s)
        return blocked.reshape(lead)


def load_mesh(path) -> Tuple[np.ndarray, np.ndarray]:
    """Reads a mesh file (OBJ, PLY, OFF, STL): ``(vertices (V, 3) float32, faces (F, 3) int64)``;
    polygons become triangle fans. Raises OSError naming the file when it is missing or
    malformed."""
    return _trailbvh.load_mesh(str(path))


def load_points(path, drop_non_finite: bool = False) -> np.ndarray:
    """Reads a point file (XYZ text, PLY vertices, PCD ASCII/binary/binary_compressed):
    ``(N, 3) float32``. Non-finite points raise ValueError unless ``drop_non_finite``."""
    return _trailbvh.load_points(str(path), bool(drop_non_finite))
