"""Geometry as data: the modelled cell and its fibers, and the generated geometries.

A `Geometry` is a `Cell` (the modelled rectangle, which part of the whole cell it is, and
the point the macro strain is measured from) plus a list of `Fiber`s (centre, radius,
material, interface). The generators of the scene's `geometry.kind` build one from the
geometry parameters (`GEOMETRIES`); a user mesh (`kind = "msh"`) brings its own, read off
the mesh (`geometry_of`). Pure Python and numpy: no gmsh, no PETSc.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

from .meshdata import MeshError


@dataclass(frozen=True)
class Fiber:
    x: float
    y: float
    radius: float
    material: str      # the bulk material of the fiber
    interface: str     # the interface law of its boundary ("interface": the scene's)


@dataclass(frozen=True)
class Cell:
    """The modelled rectangle [xmin, xmax] x [ymin, ymax]; `symmetry` says which part of the
    whole cell it is ("quarter": the upper right quarter, "half": the upper half, "full"), or
    that it is a periodic cell ("periodic": opposite edges identified, mesh/periodic.py)."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float
    symmetry: str

    @property
    def origin(self) -> Tuple[float, float]:
        """Centre of the whole cell (a symmetry point of a quarter or half cell): the macro
        strain moves a point x by eps (x - origin)."""
        if self.symmetry == "periodic":
            # the corner held against translation: eps_xx (xmax - x0) is the jump of u_x
            # across the cell
            return self.xmin, self.ymin
        x0 = self.xmin if self.symmetry == "quarter" else 0.5 * (self.xmin + self.xmax)
        y0 = self.ymin if self.symmetry in ("quarter", "half") else 0.5 * (self.ymin + self.ymax)
        return x0, y0

    @property
    def area(self) -> float:
        return (self.xmax - self.xmin) * (self.ymax - self.ymin)

    def line(self, edge: str) -> Tuple[int, float]:
        """(axis, coordinate) of a cell edge: left is x = xmin, top is y = ymax, ..."""
        return {"left": (0, self.xmin), "right": (0, self.xmax), "bottom": (1, self.ymin),
                "top": (1, self.ymax)}[edge]


@dataclass(frozen=True)
class Geometry:
    cell: Cell
    fibers: Tuple[Fiber, ...]

    def mirrors(self) -> list:
        """Per fiber, (about the horizontal, about the vertical line through its centre):
        whether its interface continues as a mirror image beyond the modelled cell (its
        centre lies on a symmetry line of a quarter or half cell)."""
        c = self.cell
        tol = 1e-9 * max(c.xmax - c.xmin, c.ymax - c.ymin)
        return [(c.symmetry in ("quarter", "half") and abs(f.y - c.ymin) <= tol,
                 c.symmetry == "quarter" and abs(f.x - c.xmin) <= tol) for f in self.fibers]


def _domain(symmetry: str, cell: float) -> Tuple[float, float, float, float]:
    half = 0.5 * cell
    return {"quarter": (0.0, half, 0.0, half), "half": (-half, half, 0.0, half),
            "full": (-half, half, -half, half)}[symmetry]


def check_positive(**values) -> None:
    for k, v in values.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise MeshError(f"{k} must be a positive number, got {v!r}")


def single_fiber(radius: float, cell: float, symmetry: str, offset_x: float = 0.0) -> Geometry:
    """One fiber of `radius` in a square cell of side `cell` centred at the origin, its centre
    at (`offset_x`, 0) (on the x axis, the load axis); the modelled part is the quarter
    [0, cell/2]^2, the upper half or all of it. A quarter cell needs the centre on its
    symmetry lines (offset_x = 0)."""
    check_positive(radius=radius, cell=cell)
    if symmetry not in ("quarter", "half", "full"):
        raise MeshError(f"symmetry must be one of ['full', 'half', 'quarter'], got {symmetry!r}")
    if not (isinstance(offset_x, (int, float)) and math.isfinite(offset_x)):
        raise MeshError(f"offset_x must be a finite number, got {offset_x!r}")
    if offset_x != 0.0 and symmetry == "quarter":
        raise MeshError(f"offset_x = {offset_x}: a quarter cell needs the fiber centre on its "
                        f"symmetry lines (offset_x = 0); use symmetry \"half\" or \"full\"")
    if not abs(offset_x) + radius < 0.5 * cell:
        raise MeshError(f"fiber radius {radius} at offset_x = {offset_x} does not fit strictly "
                        f"inside the cell (needs |offset_x| + radius < cell/2 = {0.5 * cell})")
    return Geometry(Cell(*_domain(symmetry, cell), symmetry),
                    (Fiber(float(offset_x), 0.0, float(radius), "fiber", "interface"),))


def two_fibers(radius: float, cell: float, distance: float, angle_deg: float,
               radius2: float | None = None) -> Geometry:
    """Full square cell [-cell/2, cell/2]^2; fiber 0 (`radius`) at the origin, fiber 1
    (`radius2`, default `radius`) centred at `distance (cos a, sin a)`, a = `angle_deg`
    from the x (load) axis: `distance` is the centre-to-centre distance."""
    r1 = float(radius)
    r2 = float(radius if radius2 is None else radius2)
    check_positive(radius=r1, radius2=r2, cell=cell, distance=distance)
    a = math.radians(angle_deg)
    c2 = (distance * math.cos(a), distance * math.sin(a))
    if not distance > r1 + r2:
        raise MeshError(f"fibers overlap: centre distance {distance} <= r1 + r2 = {r1 + r2}")
    half = 0.5 * cell
    fibers = (Fiber(0.0, 0.0, r1, "fiber", "interface"),
              Fiber(c2[0], c2[1], r2, "fiber", "interface"))
    for i, f in enumerate(fibers):
        if not (abs(f.x) + f.radius < half and abs(f.y) + f.radius < half):
            raise MeshError(f"fiber {i} (centre ({f.x:.6g}, {f.y:.6g}), radius {f.radius}) does "
                            f"not fit strictly inside the cell [-{half}, {half}]^2")
    return Geometry(Cell(*_domain("full", cell), "full"), fibers)


def single_fiber_from(gp) -> Geometry:
    return single_fiber(gp.radius, gp.cell, gp.symmetry, gp.offset_x)


def two_fibers_from(gp) -> Geometry:
    return two_fibers(gp.radius, gp.cell, gp.distance, gp.angle, gp.radius2)


# geometry.kind -> the geometry of the scene's geometry parameters; "msh" is read off the
# user's mesh (`geometry_of`)
GEOMETRIES = {"single_fiber": single_fiber_from, "two_fibers": two_fibers_from}


def geometry_of(bounds, fibers, symmetry: str) -> Geometry:
    """The geometry of a mesh: its bounding box and its fibers (cx, cy, R, material)."""
    return Geometry(Cell(*map(float, bounds), symmetry),
                    tuple(Fiber(float(f[0]), float(f[1]), float(f[2]), str(f[3]), "interface")
                          for f in fibers))
