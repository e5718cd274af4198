import numpy as np
import pytest


def point_sets():
    rng = np.random.default_rng(7)
    uniform = rng.random((3000, 3))
    centres = rng.random((30, 3))
    clustered = centres[rng.integers(0, 30, 3000)] + 0.005 * rng.standard_normal((3000, 3))
    duplicates = np.repeat(rng.random((150, 3)), 20, axis=0)
    return {"uniform": uniform, "clustered": clustered, "duplicates": duplicates}


@pytest.fixture(params=["uniform", "clustered", "duplicates"])
def points(request):
    return point_sets()[request.param]


@pytest.fixture
def queries():
    rng = np.random.default_rng(11)
    return rng.random((400, 3))
