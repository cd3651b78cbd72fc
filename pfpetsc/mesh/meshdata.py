"""Serial, solver-independent 2D mesh container for fiber/matrix cells.

`MeshData` is what the gmsh layer hands to the rest of pfpetsc: plain numpy
arrays, built on rank 0 and distributed by the caller.  It knows nothing
about PETSc or MPI.

The mesh is *conforming*: a fiber--matrix interface edge is one node pair
shared by a matrix triangle and a fiber triangle.  The cohesive-cell builder
duplicates those nodes later; keeping the mesh conforming here means a single
code path serves generated and user meshes.

`mesh.from_arrays.build_mesh_data` turns raw arrays (as read from gmsh) into a
validated `MeshData`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from .edges import EdgeTable, has_directed_edge

# A triangle is degenerate when 2*area / (longest edge)^2 is below this, i.e.
# its smallest height is < 1e-10 of its longest edge.  Scale-independent, so
# it works the same for meshes in mm or in m.
_DEGENERATE_REL = 1e-10


class MeshError(ValueError):
    """Invalid mesh or invalid mesh-generation parameters."""


@dataclass
class MeshData:
    """A 2D linear triangle mesh of a fiber/matrix cell.

    Attributes
    ----------
    points : (N, 2) float64
        Node coordinates; only nodes used by triangles, indices 0-based.
    triangles : (M, 3) int64
        Node indices, every triangle counter-clockwise.
    materials : list of str
        Material names; ``cell_material`` indexes into it.  "matrix" comes
        first when present.
    cell_material : (M,) int64
    cell_region : (M,) int64
        0 for matrix, i+1 for the triangles of the i-th fiber, -1 when a
        non-matrix region cannot be attributed to exactly one fiber.
    interface_edges : (K, 2) int64
        Node pairs of the fiber--matrix interface edges, oriented so that the
        fiber-side triangle (the non-"matrix" one; between two other
        materials the larger material index) is on the left: the edges run
        counter-clockwise around each fiber.
    interface_fiber : (K,) int64
        Index into ``fibers`` of each interface edge.
    fibers : list of (cx, cy, R)
        Exact for generated meshes, fitted to the interface for user meshes.
    boundary : dict name -> (E, 2) int64
        Outer edges "left", "right", "bottom", "top" (x = xmin, x = xmax,
        y = ymin, y = ymax).
    bounds : (xmin, xmax, ymin, ymax)
    periodic : bool
        Opposite edges match node by node and are identified (mesh/periodic.py).
    fiber_ids : list of int or None
        RVEs: the fiber of the packing each entry of ``fibers`` is an image of.
    h_fine, h_coarse : float or None
        Requested sizes for generated meshes; None for user meshes (use
        ``edge_lengths()`` for the actual ones).
    """

    points: np.ndarray
    triangles: np.ndarray
    materials: List[str]
    cell_material: np.ndarray
    cell_region: np.ndarray
    interface_edges: np.ndarray
    interface_fiber: np.ndarray
    fibers: List[Tuple[float, float, float]]
    boundary: Dict[str, np.ndarray]
    bounds: Tuple[float, float, float, float]
    h_fine: Optional[float] = None
    h_coarse: Optional[float] = None
    source: str = field(default="", compare=False)
    # a periodic cell (opposite edges matched node by node; mesh/periodic.py) and, for
    # generated RVEs, the packing's fiber id of each entry of `fibers` (its images)
    periodic: bool = False
    fiber_ids: Optional[List[int]] = None
    packing_stats: Optional[dict] = field(default=None, compare=False)

    # ---------------------------------------------------------------- sizes
    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    def material_index(self, name: str) -> int:
        try:
            return self.materials.index(name)
        except ValueError:
            raise MeshError(f"no material {name!r} in mesh (materials: {self.materials})") from None

    def fiber_materials(self) -> List[str]:
        """The bulk material of each fiber: the most common one of its region ("" when no
        triangle is attributed to it)."""
        nmat, nfib = len(self.materials), len(self.fibers)
        sel = (self.cell_region > 0) & (self.cell_region <= nfib)
        counts = np.bincount((self.cell_region[sel] - 1) * nmat + self.cell_material[sel],
                             minlength=nfib * nmat).reshape(nfib, nmat)
        return [self.materials[int(c.argmax())] if c.sum() else "" for c in counts]

    # ------------------------------------------------------------- geometry
    def areas(self) -> np.ndarray:
        """Signed triangle areas (positive for counter-clockwise)."""
        return signed_areas(self.points, self.triangles)

    def material_area(self, name: str) -> float:
        mask = self.cell_material == self.material_index(name)
        return float(np.sum(self.areas()[mask]))

    def edge_lengths(self) -> Tuple[float, float]:
        """(h_min, h_max) over all triangle edges."""
        p = self.points[self.triangles]                     # (M, 3, 2)
        d = p - np.roll(p, -1, axis=1)
        lengths = np.hypot(d[..., 0], d[..., 1])
        return float(lengths.min()), float(lengths.max())

    def interface_edge_lengths(self) -> np.ndarray:
        d = self.points[self.interface_edges[:, 1]] - self.points[self.interface_edges[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    def interface_length(self) -> float:
        return float(np.sum(self.interface_edge_lengths()))

    def interface_neighbours(self) -> np.ndarray:
        """(K, 2) triangle indices on the (right, left) side of each interface
        edge, i.e. (matrix side, fiber side) for the standard orientation."""
        count, t0, t1 = EdgeTable(self.triangles, self.n_points).neighbours(self.interface_edges)
        if np.any(count != 2):
            raise MeshError("interface edge without two neighbouring triangles; run check()")
        # The left triangle of the directed edge (a, b) is the one that
        # contains it as a -> b in its CCW node order.
        left0 = has_directed_edge(self.triangles[t0], self.interface_edges)
        return np.where(left0[:, None], np.stack([t1, t0], 1), np.stack([t0, t1], 1))

    # ----------------------------------------------------------- validation
    def check(self) -> "MeshData":
        """Validate the mesh; raise MeshError with a clear message, else
        return self (so it can be chained)."""
        return self._check(None)

    def _check(self, table: Optional["EdgeTable"]) -> "MeshData":
        self._check_arrays()
        self._check_triangles()
        self._check_edges(table if table is not None else
                          EdgeTable(self.triangles, self.n_points))
        return self

    def _check_arrays(self) -> None:
        """Shapes, index ranges, compact nodes."""
        pts, tri = self.points, self.triangles
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise MeshError(f"points must have shape (N, 2), got {pts.shape}")
        if tri.ndim != 2 or tri.shape[1] != 3:
            raise MeshError(f"triangles must have shape (M, 3), got {tri.shape}")
        n, m = pts.shape[0], tri.shape[0]
        if m == 0:
            raise MeshError("mesh has no triangles")
        check_indices("triangles", tri, n)
        check_indices("interface_edges", self.interface_edges.reshape(-1, 2), n)
        for name, edges in self.boundary.items():
            check_indices(f"boundary[{name!r}]", edges.reshape(-1, 2), n)
        used = np.zeros(n, dtype=bool)
        used[tri.ravel()] = True
        if not np.all(used):
            raise MeshError(f"{int(n - used.sum())} node(s) are not used by any triangle "
                            "(points must be compacted)")

        for name, arr, length in (("cell_material", self.cell_material, m),
                                  ("cell_region", self.cell_region, m),
                                  ("interface_fiber", self.interface_fiber,
                                   self.interface_edges.shape[0])):
            if arr.shape != (length,):
                raise MeshError(f"{name} must have shape ({length},), got {arr.shape}")
        if m and (self.cell_material.min() < 0 or self.cell_material.max() >= len(self.materials)):
            raise MeshError("cell_material has indices outside materials "
                            f"{self.materials}")
        if self.interface_fiber.size and (self.interface_fiber.min() < 0
                                          or self.interface_fiber.max() >= len(self.fibers)):
            raise MeshError(f"interface_fiber has indices outside the {len(self.fibers)} fibers")

    def _check_triangles(self) -> None:
        """Orientation and degeneracy, relative to each triangle's own size."""
        pts, tri = self.points, self.triangles
        area2 = 2.0 * self.areas()
        p = pts[tri]
        d = p - np.roll(p, -1, axis=1)
        lmax2 = np.max(d[..., 0] ** 2 + d[..., 1] ** 2, axis=1)
        degenerate = np.abs(area2) <= _DEGENERATE_REL * lmax2
        if np.any(degenerate):
            i = int(np.flatnonzero(degenerate)[0])
            raise MeshError(f"{int(degenerate.sum())} degenerate triangle(s), e.g. triangle {i} "
                            f"at {fmt_xy(p[i].mean(0))} (nodes {tri[i].tolist()})")
        if np.any(area2 < 0):
            i = int(np.flatnonzero(area2 < 0)[0])
            raise MeshError(f"{int((area2 < 0).sum())} clockwise triangle(s), e.g. triangle {i} "
                            f"at {fmt_xy(p[i].mean(0))}; triangles must be counter-clockwise")

    def _check_edges(self, table: "EdgeTable") -> None:
        """Interface edges: exactly one triangle on each side, of different materials;
        boundary edges: free edges (edges of exactly one triangle)."""
        pts = self.points
        if self.interface_edges.size:
            count, t0, t1 = table.neighbours(self.interface_edges)
            mid = pts[self.interface_edges].mean(axis=1)
            bad = count != 2
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise MeshError(f"{int(bad.sum())} interface edge(s) are not shared by exactly two "
                                f"triangles, e.g. at {fmt_xy(mid[i])} ({int(count[i])} neighbour(s))")
            same = self.cell_material[t0] == self.cell_material[t1]
            if np.any(same):
                i = int(np.flatnonzero(same)[0])
                raise MeshError(f"{int(same.sum())} interface edge(s) have the same material "
                                f"({self.materials[self.cell_material[t0[i]]]!r}) on both sides, "
                                f"e.g. at {fmt_xy(mid[i])}")
        for name, edges in self.boundary.items():
            if edges.size == 0:
                continue
            count, _, _ = table.neighbours(edges)
            bad = count != 1
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise MeshError(f"boundary {name!r}: {int(bad.sum())} edge(s) are not on the mesh "
                                f"boundary, e.g. at {fmt_xy(pts[edges[i]].mean(0))} "
                                f"({int(count[i])} neighbouring triangles)")

    def summary(self) -> str:
        hmin, hmax = self.edge_lengths()
        counts = np.bincount(self.cell_material, minlength=len(self.materials))
        mats = ", ".join(f"{nm}: {int(c)}" for nm, c in zip(self.materials, counts))
        return (f"{self.n_triangles} triangles ({mats}), {self.n_points} nodes, "
                f"{len(self.fibers)} fiber(s), {self.interface_edges.shape[0]} interface edges "
                f"(length {self.interface_length():.6g}), h in [{hmin:.3g}, {hmax:.3g}]")


# -------------------------------------------------------------------------- helpers
def fmt_xy(xy) -> str:
    return f"({float(xy[0]):.6g}, {float(xy[1]):.6g})"


def signed_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    a, b, c = (points[triangles[:, k]] for k in range(3))
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                  - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def check_indices(what: str, idx: np.ndarray, n: int) -> None:
    if idx.size == 0:
        return
    if not np.issubdtype(idx.dtype, np.integer):
        raise MeshError(f"{what} must be integer node indices, got {idx.dtype}")
    bad = (idx < 0) | (idx >= n)
    if np.any(bad):
        raise MeshError(f"{what}: unknown node index {int(idx[bad][0])} "
                        f"(valid: 0..{n - 1}), {int(bad.sum())} in total")
