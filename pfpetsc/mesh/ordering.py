"""Numbering of vertices and cells along a Hilbert curve, for memory locality.

gmsh numbers nodes by the entity they were generated on, so the three vertices of a
triangle are far apart in memory: on a 182k-cell quarter cell the vertex numbers of one
triangle spanned a third of the whole range (median). Every per-cell gather (u[dofs])
and scatter (bincount into residual and matrix values) then misses the cache. Numbering
vertices and cells along a Hilbert curve keeps neighbours close together in memory; the
sparse matrices and their fill-reducing orderings do not depend on it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

BITS = 16  # grid of 2^16 x 2^16 cells over the bounding box: far below any mesh size


def hilbert_keys(ix: np.ndarray, iy: np.ndarray, bits: int = BITS) -> np.ndarray:
    """Position along the Hilbert curve of order `bits` of the integer grid points
    (ix, iy), 0 <= ix, iy < 2^bits (vectorised xy2d: a loop over the bits only)."""
    x = np.asarray(ix, dtype=np.int64).copy()
    y = np.asarray(iy, dtype=np.int64).copy()
    n = np.int64(1) << bits
    d = np.zeros(x.shape, dtype=np.int64)
    s = n >> 1
    while s > 0:
        rx = (x & s) > 0
        ry = (y & s) > 0
        d += s * s * ((3 * rx.astype(np.int64)) ^ ry.astype(np.int64))
        # rotate the quadrant so that the curve inside it starts and ends where it must
        flip = (~ry) & rx
        x = np.where(flip, n - 1 - x, x)
        y = np.where(flip, n - 1 - y, y)
        swap = ~ry
        x, y = np.where(swap, y, x), np.where(swap, x, y)
        s >>= 1
    return d


def hilbert_order(xy: np.ndarray, bits: int = BITS) -> np.ndarray:
    """Permutation that sorts the points xy (n, 2) along a Hilbert curve over their box."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) == 0:
        return np.zeros(0, dtype=np.int64)
    lo = xy.min(axis=0)
    span = float(np.max(xy.max(axis=0) - lo)) or 1.0
    q = np.minimum(((xy - lo) / span * (1 << bits)).astype(np.int64), (1 << bits) - 1)
    return np.argsort(hilbert_keys(q[:, 0], q[:, 1], bits), kind="stable")


def renumber_split_mesh(sm):
    """The same split mesh with vertices and triangles in Hilbert order (cohesive cells
    keep their order; every field that holds a vertex or a triangle number is mapped)."""
    vorder = hilbert_order(sm.points)
    vnew = np.empty_like(vorder)
    vnew[vorder] = np.arange(len(vorder))
    tri = vnew[sm.triangles]
    corder = hilbert_order(sm.points[sm.triangles].mean(axis=1)) if len(tri) else vorder[:0]
    cnew = np.empty_like(corder)
    cnew[corder] = np.arange(len(corder))
    return dataclasses.replace(
        sm,
        points=sm.points[vorder],
        triangles=tri[corder],
        cell_material=sm.cell_material[corder],
        cell_region=sm.cell_region[corder],
        cohesive=vnew[sm.cohesive],
        cohesive_neg_cell=cnew[sm.cohesive_neg_cell],
        cohesive_pos_cell=cnew[sm.cohesive_pos_cell],
        source_node=sm.source_node[vorder],
        boundary={k: vnew[e] for k, e in sm.boundary.items()},
    )
