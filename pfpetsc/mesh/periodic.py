"""Periodic cells: opposite edges identified, so the mesh is a torus (pure numpy).

The displacement of a periodic cell under the macro displacement gradient H is
u(x + a) = u(x) + H a for every lattice vector a = (k Lx, m Ly): u - H x is periodic. The
mesh carries that as topology. Every node of the right edge is identified with its partner
on the left edge (x - Lx), every node of the top edge with its partner on the bottom edge
(y - Ly), so the four corners become one vertex. A vertex then holds the displacement of its
master position; a cell that used a slave node sees it through its corner's lattice shift
a (the cell's vertex coordinates are unwrapped by the minimum image, `LocalMesh.cell_coords`)
and adds H a to that corner's displacement (`fem.assembly.BulkOperator`). Damage and
history need nothing: they are periodic.

Why topology and not constraint equations on a non-periodic mesh: the DMPlex, its sections,
its matrix preallocation and its partitioner then see the coupling across the seam as
ordinary adjacency, on any number of ranks, and the cohesive cells of fibers cut by the cell
edges need no special case (design notes, section 8, on MOOSE's trouble there).

Matching: both copies of a split interface node lie on the edge (the matrix-side original
and the fiber-side copy); each is matched with the partner of the same kind (the material
of the triangles that use it). A mesh whose
edges do not match node by node is not periodic and is refused with the first node that has
no partner.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .cohesive import SplitMesh
from .meshdata import MeshError, fmt_xy


@dataclass
class Periodicity:
    """How the identified mesh relates to the full split mesh (kept on rank 0 for output).

    master: (N_full,) the identified vertex each full point is; shift: (N_full, 2) the lattice
    vector from that vertex's position to the point; full: the split mesh before
    identification (every point, seam triangles at their true place)."""

    period: tuple
    master: np.ndarray
    shift: np.ndarray
    full: SplitMesh


def _match(sm: SplitMesh, kind: np.ndarray, slave_edge: str, master_edge: str, axis: int,
           period: float, tol: float):
    """(slave points, master points) of two opposite edges, matched in order; `kind` per
    point tells the two copies of a split node apart (the material of its triangles)."""
    def side(name):
        v = np.unique(sm.boundary.get(name, np.zeros((0, 2), np.int64)))
        copy = kind[v]
        along = sm.points[v, 1 - axis]
        order = np.lexsort((copy, np.round(along / tol)))
        return v[order], along[order], copy[order]

    vs, a_s, c_s = side(slave_edge)
    vm, a_m, c_m = side(master_edge)
    if len(vs) != len(vm) or len(vs) == 0:
        n = min(len(vs), len(vm))
        bad = np.flatnonzero((np.abs(a_s[:n] - a_m[:n]) > tol) | (c_s[:n] != c_m[:n]))
        k = int(bad[0]) if len(bad) else n - 1 if n else 0
        where = fmt_xy(sm.points[vs[k]]) if len(vs) else "(none)"
        raise MeshError(f"the mesh is not periodic: the {slave_edge} edge has {len(vs)} nodes "
                        f"and the {master_edge} edge {len(vm)} (first mismatch near {where}); "
                        "a periodic cell needs matching nodes on opposite edges (gmsh "
                        "mesh.setPeriodic)")
    bad = np.flatnonzero((np.abs(a_s - a_m) > tol) | (c_s != c_m))
    if len(bad):
        k = int(bad[0])
        raise MeshError(f"the mesh is not periodic: the node at {fmt_xy(sm.points[vs[k]])} on "
                        f"the {slave_edge} edge has no partner on the {master_edge} edge "
                        f"(nearest candidate {fmt_xy(sm.points[vm[k]])}); a periodic cell "
                        "needs matching nodes on opposite edges (gmsh mesh.setPeriodic)")
    gap = sm.points[vs, axis] - sm.points[vm, axis]
    if np.any(np.abs(gap - period) > tol):
        raise MeshError(f"the mesh is not periodic: the {slave_edge} and {master_edge} edges "
                        f"are not one period ({period:.6g}) apart")
    return vs, vm


def identify(sm: SplitMesh, bounds) -> tuple[SplitMesh, Periodicity]:
    """The torus of a split mesh with matching opposite edges (module docstring)."""
    xmin, xmax, ymin, ymax = map(float, bounds)
    period = (xmax - xmin, ymax - ymin)
    tol = 1e-8 * max(period)
    n = len(sm.points)
    master = np.arange(n)
    kind = np.full(n, -1, dtype=np.int64)
    np.maximum.at(kind, sm.triangles.ravel(), np.repeat(sm.cell_material, 3))
    for slave_edge, master_edge, axis in (("right", "left", 0), ("top", "bottom", 1)):
        vs, vm = _match(sm, kind, slave_edge, master_edge, axis, period[axis], tol)
        master[vs] = vm
    for _ in range(3):               # the top-right corner: top -> bottom-right -> left
        master = master[master]
    x = sm.points[sm.triangles]
    extent = x.max(axis=1) - x.min(axis=1)
    if np.any(extent >= 0.5 * np.asarray(period)):
        # the cells across the seam are found by the minimum image (LocalMesh.cell_coords)
        raise MeshError("periodic cell: a triangle spans half the cell or more (the mesh is "
                        "too coarse for the cell); refine it")
    keep = master == np.arange(n)
    new = np.cumsum(keep) - 1
    vmaster = new[master]
    tri = vmaster[sm.triangles]
    shift = sm.points - sm.points[master]
    ident = dataclasses.replace(
        sm, points=sm.points[keep], triangles=tri, cohesive=vmaster[sm.cohesive],
        source_node=sm.source_node[keep],
        boundary={k: np.zeros((0, 2), np.int64) for k in sm.boundary})
    return ident, Periodicity(period, vmaster, shift, sm)


def minimum_image(d: np.ndarray, period) -> np.ndarray:
    """The lattice translate of difference vectors d (..., 2) nearest to zero."""
    L = np.asarray(period, dtype=float)
    return d - L * np.round(d / L)
