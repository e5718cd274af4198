"""Type stubs of trailbvh's compiled core (python/src/module.cpp). Use the trailbvh package."""
from typing import Tuple

import numpy as np
import numpy.typing as npt

max_interleave: int

class PointIndex:
    def __init__(
        self,
        points: npt.NDArray[np.float32],
        arity: int,
        leaf_size: int,
        threads: int,
        quantize: bool,
        wide_collapse: str = "sah",
    ) -> None: ...
    @property
    def size(self) -> int: ...
    @property
    def arity(self) -> int: ...
    @property
    def quantized(self) -> bool: ...
    @property
    def memory_bytes(self) -> int: ...
    def knn(
        self,
        queries: npt.NDArray[np.float32],
        k: int,
        max_radius: float,
        traversal: str,
        threads: int,
        interleave: int,
        stats: bool,
    ) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.int64], dict]: ...
    def radius(
        self,
        queries: npt.NDArray[np.float32],
        r: float,
        r_each: npt.NDArray[np.float32],
        per_query: bool,
        traversal: str,
        threads: int,
        interleave: int,
        stats: bool,
    ) -> Tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], dict]: ...
    def radius_lists(
        self,
        queries: npt.NDArray[np.float32],
        r: float,
        r_each: npt.NDArray[np.float32],
        per_query: bool,
        traversal: str,
        threads: int,
        interleave: int,
        stats: bool,
        sort_by_index: bool,
        out: npt.NDArray[np.object_],
    ) -> dict: ...

class MeshIndex:
    def __init__(
        self,
        vertices: npt.NDArray[np.float32],
        faces: npt.NDArray[np.int64],
        arity: int,
        leaf_size: int,
        threads: int,
        quantize: bool,
        spatial_splits: float,
        wide_collapse: str = "sah",
    ) -> None: ...
    @property
    def size(self) -> int: ...
    @property
    def arity(self) -> int: ...
    @property
    def quantized(self) -> bool: ...
    @property
    def memory_bytes(self) -> int: ...
    def closest_point(
        self, queries: npt.NDArray[np.float32], max_distance: float, traversal: str, threads: int, interleave: int, stats: bool
    ) -> Tuple[
        npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.float32], dict
    ]: ...
    def intersect(
        self,
        origins: npt.NDArray[np.float32],
        directions: npt.NDArray[np.float32],
        tmax: npt.NDArray[np.float32],
        traversal: str,
        threads: int,
        interleave: int,
        stats: bool,
    ) -> Tuple[
        npt.NDArray[np.float32], npt.NDArray[np.int64], npt.NDArray[np.float32], npt.NDArray[np.float32], dict
    ]: ...
    def occluded(
        self,
        origins: npt.NDArray[np.float32],
        directions: npt.NDArray[np.float32],
        tmax: npt.NDArray[np.float32],
        traversal: str,
        threads: int,
        interleave: int,
        stats: bool,
    ) -> Tuple[npt.NDArray[np.bool_], dict]: ...

def load_mesh(path: str) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]: ...
def load_points(path: str, drop_non_finite: bool) -> npt.NDArray[np.float32]: ...
