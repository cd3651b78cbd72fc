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


def dense_periodic(points, circles, period):
    """The former search of Simulation._nearest_fiber: every circle through its minimum
    image, the signed distance to its surface, strict < (the lowest index on ties)."""
    from pfpetsc.mesh.periodic import minimum_image
    best = np.full(len(points), np.inf)
    near = np.zeros(len(points), dtype=np.int64)
    for k, c in enumerate(circles):
        dist = np.linalg.norm(minimum_image(points - c[:2], period), axis=1) - c[2]
        closer = dist < best
        best[closer], near[closer] = dist[closer], k
    return near


@pytest.mark.parametrize("n,spread", [(1, 0.0), (9, 0.0), (150, 0.2)])
def test_periodic_equals_the_minimum_image_search(n, spread):
    """Points outside the circles of a periodic cell (as the damage dofs of an RVE): the
    nearest circle through the lattice images is the one of the search over every circle's
    minimum image; circles near and across the cell's edges included."""
    from pfpetsc.mesh.from_arrays import nearest_circle_periodic
    rng = np.random.default_rng(10 + n)
    c = packing(rng, n, spread=spread)
    side = int(np.ceil(np.sqrt(n)))
    period = (3.2 * side, 3.2 * side)
    c[:, :2] -= 1.0                       # some centres below 0: across the cell's edge
    pts = rng.uniform(0.0, 1.0, (20000, 2)) * period
    d = np.min(np.abs(np.hypot(pts[:, None, 0] - c[None, :, 0], pts[:, None, 1] - c[None, :, 1])
                      - c[None, :, 2]), axis=1)
    pts = pts[d > 1e-3]                   # outside the circles, as matrix vertices are
    inside = np.hypot(pts[:, None, 0] - c[None, :, 0], pts[:, None, 1] - c[None, :, 1]) < c[None, :, 2]
    pts = pts[~inside.any(axis=1)]
    got = nearest_circle_periodic(pts, c, period)
    ref = dense_periodic(pts, c, period)
    assert len(pts) > 1000
    assert np.array_equal(got, ref)
    # near the edges, some points' nearest circle is through an image
    plain = np.argmin([np.hypot(*(pts - ci[:2]).T) - ci[2] for ci in c], axis=0)
    assert n == 1 or np.any(plain != ref)
    assert np.array_equal(nearest_circle_periodic(pts, c, None), nearest_circle(pts, c))
