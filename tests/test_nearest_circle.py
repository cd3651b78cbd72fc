"""mesh.from_arrays.nearest_circle (each interface edge to its fiber without the dense
edges x fibers matrix, issue 17) gives exactly np.argmin over that matrix: on points on the
circles, points far from every circle (the fall-back search), ties, one circle and radii
that differ."""
import numpy as np
import pytest

from pfpetsc.mesh.from_arrays import nearest_circle


def dense(points, circles):
    d = np.abs(np.hypot(points[:, None, 0] - circles[None, :, 0],
                        points[:, None, 1] - circles[None, :, 1]) - circles[None, :, 2])
    return np.argmin(d, axis=1)


def packing(rng, n, r=1.0, spread=0.0):
    """n non-overlapping circles on a jittered lattice, radii r (1 +- spread)."""
    side = int(np.ceil(np.sqrt(n)))
    ij = np.array([(i, j) for i in range(side) for j in range(side)])[:n]
    centres = 3.2 * r * ij + rng.uniform(-0.2, 0.2, (n, 2)) * r
    radii = r * (1.0 + spread * rng.uniform(-1, 1, n))
    return np.c_[centres, radii]


@pytest.mark.parametrize("n,spread", [(1, 0.0), (7, 0.0), (200, 0.0), (200, 0.3)])
def test_equals_the_dense_argmin(n, spread):
    rng = np.random.default_rng(n)
    c = packing(rng, n, spread=spread)
    k = rng.integers(0, n, 5000)
    a = rng.uniform(0, 2 * np.pi, 5000)
    on = c[k, :2] + (c[k, 2] * (1 + rng.normal(0, 1e-3, 5000)))[:, None] * np.c_[np.cos(a), np.sin(a)]
    lo, hi = c[:, :2].min(axis=0) - 5, c[:, :2].max(axis=0) + 5
    anywhere = rng.uniform(lo, hi, (3000, 2))          # many need the fall-back search
    for pts in (on, anywhere, np.r_[on, anywhere]):
        got = nearest_circle(pts, c, block=257)
        assert np.array_equal(got, dense(pts, c))
    assert np.array_equal(nearest_circle(on, c), k)    # on a circle: that circle


def test_ties_go_to_the_lowest_index_as_argmin():
    c = np.array([[0.0, 0.0, 1.0], [4.0, 0.0, 1.0], [2.0, 3.0, 1.0], [0.0, 0.0, 1.0]])
    pts = np.array([[2.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [2.0, 1.5], [50.0, -7.0]])
    assert np.array_equal(nearest_circle(pts, c), dense(pts, c))
    assert nearest_circle(pts, c)[2] == 0                # circles 0 and 3 coincide


def test_tiny_circles_far_apart_need_no_dense_grid():
    """Cells of side 2 R = 2e-7 over a domain of 1: a dense per-cell count would need 2.5e13
    entries; the search keys only the occupied cells."""
    c = np.array([[0.0, 0.0, 1e-7], [1.0, 1.0, 1e-7], [0.3, 0.9, 1e-7]])
    pts = np.array([[1e-7, 0.0], [1.0, 1.0 + 1e-7], [0.5, 0.5], [0.3, 0.9 - 1e-7]])
    assert np.array_equal(nearest_circle(pts, c), dense(pts, c))


def test_empty_inputs():
    assert nearest_circle(np.zeros((0, 2)), np.array([[0.0, 0.0, 1.0]])).shape == (0,)
