"""Displacement constraints as data: the affine map u = T u_free + g(eps) from the free
unknowns and the macro strain eps = (eps_xx, eps_yy, gamma_xy) to the local displacement.

A constraint set is data: a named set of vertices, one displacement component, and how its
value follows from the macro strain, u_c(v) = sum_k coeff[v, k] eps_k. The sets of the
fiber cells (`cell_sets`) are Dirichlet conditions on the cell edges:

- "macro" on an edge: u = eps (x - origin), the normal component only, so the edge moves
  as the macro strain moves it and slides freely along itself;
- "fixed": u_c = 0 (a symmetry line through the origin, or the pin that holds a full
  cell against rigid translation in y).

A periodic cell (mesh/periodic.py) has no edges: the macro strain enters through the lattice
shifts of the cells across the seam (fem/assembly.py), and its one set is the corner vertex,
fixed in both components against rigid translation (`periodic_sets`).

`AffineConstraints` holds the sets resolved on one field space: the constrained local dofs
and their coefficients G (n_c, 3). T is the field space's section: its constrained dofs
are not in the global vector, so a global vector holds exactly the free unknowns, matrix
rows and columns of constrained dofs are dropped on assembly, and `apply` writes g(eps)
into the local vector. The quantity conjugate to the macro strain is G^T r over the cell
area (r: the reactions at the constrained dofs), the average stress of the cell
(`conjugate`). A periodic set (slave = master + eps (x_s - x_m)) fits the same map with
a T that is not a restriction; the solvers only see global vectors and the local scatter.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Sequence

import numpy as np


@dataclass(frozen=True)
class EdgeConstraint:
    edge: str        # "left", "right", "bottom", "top", "pin" or "corner"
    component: int   # 0: u_x, 1: u_y
    kind: str        # "macro": u = eps (x - origin); "fixed": u = 0


@dataclass(frozen=True)
class ResolvedSet:
    """A constraint set on one rank: local vertices (ghosts included), the component, and
    the value per unit macro strain, coeff (nv, 3)."""

    name: str
    vertices: np.ndarray
    component: int
    coeff: np.ndarray


def cell_sets(symmetry: str, controlled: Sequence[bool]) -> List[EdgeConstraint]:
    """The constraint sets of the quarter, half and full fiber cells. `controlled`: which
    of (eps_xx, eps_yy, gamma_xy) the loading prescribes; an uncontrolled eps_yy leaves the
    top (and bottom) edge free, with zero average stress sigma_yy."""
    M, F = "macro", "fixed"
    x_edges = [EdgeConstraint("left", 0, F if symmetry == "quarter" else M),
               EdgeConstraint("right", 0, M)]
    if symmetry == "full":
        y_edges = [EdgeConstraint("bottom", 1, M), EdgeConstraint("top", 1, M)] \
            if controlled[1] else [EdgeConstraint("pin", 1, F)]
    else:
        y_edges = [EdgeConstraint("bottom", 1, F)] + \
            ([EdgeConstraint("top", 1, M)] if controlled[1] else [])
    return x_edges + y_edges


def periodic_sets() -> List[EdgeConstraint]:
    """A periodic cell: its corner vertex held against rigid translation."""
    return [EdgeConstraint("corner", 0, "fixed"), EdgeConstraint("corner", 1, "fixed")]


def resolve(lm, cell, sets: Sequence[EdgeConstraint]) -> List[ResolvedSet]:
    """The edge constraint sets on the local mesh: their vertices and coefficients."""
    x0, y0 = cell.origin
    out = []
    for s in sets:
        v = pin_vertex(lm, cell) if s.edge == "pin" else corner_vertex(lm, cell) \
            if s.edge == "corner" else lm.edge_vertices[s.edge]
        v = np.asarray(v, dtype=np.int64)
        coeff = np.zeros((len(v), 3))
        if s.kind == "macro":
            axis, line = cell.line(s.edge)
            if axis != s.component:
                raise ValueError(f"constraint {s}: only the normal component of an edge "
                                 "follows the macro strain")
            x = lm.coords[v]
            # the normal coordinate is the edge's line, not the vertex coordinate: the edge
            # moves rigidly in its normal direction
            if s.component == 0:
                coeff[:, 0] = line - x0
                coeff[:, 2] = 0.5 * (x[:, 1] - y0)
            else:
                coeff[:, 1] = line - y0
                coeff[:, 2] = 0.5 * (x[:, 0] - x0)
        elif s.kind != "fixed":
            raise ValueError(f"constraint {s}: kind must be 'macro' or 'fixed'")
        out.append(ResolvedSet(f"{s.edge}.{'xy'[s.component]}", v, s.component, coeff))
    return out


def pin_vertex(lm, cell) -> np.ndarray:
    """Every local copy of the right-edge vertex nearest to the cell's centre line y = y0,
    chosen identically on every rank (by its number in the serial mesh)."""
    y0 = 0.5 * (cell.ymin + cell.ymax)
    v = lm.edge_vertices["right"]
    return _nearest_everywhere(lm, v, np.abs(lm.coords[v, 1] - y0))


def corner_vertex(lm, cell) -> np.ndarray:
    """Every local copy of the vertex at the lower left corner (xmin, ymin)."""
    v = np.arange(len(lm.coords))
    return _nearest_everywhere(lm, v, np.hypot(lm.coords[:, 0] - cell.xmin,
                                               lm.coords[:, 1] - cell.ymin))


def _nearest_everywhere(lm, v: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Every local copy of the vertex of `v` with the smallest `dist` over all ranks."""
    own = lm.vertex_owned[v]
    v, dist = v[own], dist[own]
    if len(v):
        d = dist
        i = int(np.argmin(d))
        best = (float(d[i]), int(lm.vertex_source[v[i]]))
    else:
        best = (np.inf, -1)
    win = min(lm.comm.allgather(best))
    return np.nonzero(lm.vertex_source == win[1])[0]


def by_component(sets: Sequence[ResolvedSet]) -> dict:
    """{component: constrained local vertices}, what a FieldSpace's section needs."""
    out: dict = {}
    for s in sets:
        out.setdefault(s.component, []).append(s.vertices)
    return {c: np.unique(np.concatenate(vs)) for c, vs in out.items()}


class AffineConstraints:
    """The resolved constraint sets on a field space: local dofs and coefficients G."""

    def __init__(self, space, sets: Sequence[ResolvedSet], area: float):
        dofs = [space.vdof[s.vertices, s.component] for s in sets]
        coeff = [s.coeff for s in sets]
        dofs = np.concatenate(dofs + [np.zeros(0, dtype=np.int64)]).astype(np.int64)
        coeff = np.concatenate(coeff + [np.zeros((0, 3))])
        keep = dofs >= 0            # vertices without this field's dofs
        dofs, coeff = dofs[keep], coeff[keep]
        order = np.argsort(dofs, kind="stable")
        dofs, coeff = dofs[order], coeff[order]
        dup = np.flatnonzero(dofs[1:] == dofs[:-1])
        if dup.size and not np.array_equal(coeff[dup], coeff[dup + 1]):
            raise ValueError("a displacement dof is in two constraint sets with different "
                             "values")
        first = np.ones(len(dofs), dtype=bool)
        first[dup + 1] = False
        self.dofs = dofs[first]
        self.coeff = np.ascontiguousarray(coeff[first])
        self.area = float(area)
        self.sets = list(sets)

    def apply(self, u: np.ndarray, eps: np.ndarray) -> None:
        """Write the constrained values g(eps) into the local displacement array."""
        c = self.coeff
        u[self.dofs] = c[:, 0] * eps[0] + c[:, 1] * eps[1] + c[:, 2] * eps[2]

    def conjugate(self, r_local: np.ndarray) -> np.ndarray:
        """This rank's part of G^T r / area: the average stress (sxx, syy, sxy) conjugate to
        the macro strain, from the local internal forces r (sum it over ranks: each local
        cell contributes once)."""
        return self.coeff.T @ r_local[self.dofs] / self.area
