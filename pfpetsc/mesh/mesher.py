"""gmsh meshes of generated geometries (`cell.Geometry`): one fiber (quarter/half/full
symmetry), two fibers, any cell with fibers inside or cut by its edges.

Built with gmsh's OpenCASCADE kernel.  The rectangle and the disk(s) are
fragmented together, so fiber and matrix share the interface curves and the
mesh is conforming (the cohesive-cell builder splits those nodes later).

Mesh size (all with gmsh background fields, nothing from points/curvature):

* ``h_fine`` on each interface and in a band of ``fine_band`` fiber radii
  outside it -- the debonding crack lives there;
* ``h_fine`` in a vertical strip ``|x - cx| <= fine_strip * R`` through each
  fiber centre, spanning the cell, in the matrix only: the load axis is x,
  so the debond kinks into a matrix crack running roughly along y there
  (``fine_strip = 0`` disables the strip);
* linear grading to ``h_coarse`` over ``grading`` (default 2 R) outside those
  zones; inside a fiber the size grades from ``h_fine`` at the interface to
  ``h_coarse`` over the same distance (fibers do not crack).

Physical groups: 2D "matrix", "fiber" (all fibers); 1D "interface" (all
fiber--matrix curves, never the cut straight edges of a quarter/half fiber),
"left", "right", "bottom", "top" (the whole cell edges, fiber pieces on a
symmetry line included).  These are exactly the names `read_msh` expects, so
a written ``.msh`` reads back into the same `MeshData`.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

from .gmsh_reader import _gmsh, gmsh_session, mesh_from_gmsh_model
from . import cell as cell_geometry
from .cell import Geometry
from .meshdata import MeshData, MeshError

__all__ = ["mesh_geometry", "single_fiber", "two_fibers"]

Fiber = Tuple[float, float, float]

# Options set for every generated mesh.  Frontal-Delaunay (6) gives good
# triangles with strongly graded size fields; everything else pins the mesh
# to linear triangles sized by the background field only.
_MESH_OPTIONS = {
    "Mesh.Algorithm": 6,
    "Mesh.ElementOrder": 1,
    "Mesh.RecombineAll": 0,
    "Mesh.SubdivisionAlgorithm": 0,
    "Mesh.MeshSizeExtendFromBoundary": 0,
    "Mesh.MeshSizeFromPoints": 0,
    "Mesh.MeshSizeFromCurvature": 0,
    "Mesh.MshFileVersion": 4.1,
    "Mesh.Binary": 0,
    "Mesh.SaveAll": 0,
}


def single_fiber(radius: float, cell: float, symmetry: str, h_fine: float, h_coarse: float,
                 fine_band: float = 0.5, fine_strip: float = 1.2,
                 grading: Optional[float] = None, msh_path=None,
                 h_interface: Optional[float] = None, offset_x: float = 0.0) -> MeshData:
    """The mesh of `cell.single_fiber(radius, cell, symmetry, offset_x)`: a square cell of
    side ``cell`` centred at the origin with one fiber of ``radius`` at (offset_x, 0);
    symmetry "quarter" -> [0, cell/2]^2, "half" -> the upper half, "full" -> all of it."""
    return mesh_geometry(cell_geometry.single_fiber(radius, cell, symmetry, offset_x), h_fine,
                         h_coarse, fine_band, fine_strip, grading, msh_path, h_interface)


def two_fibers(radius: float, cell: float, distance: float, angle_deg: float,
               h_fine: float, h_coarse: float, fine_band: float = 0.5, fine_strip: float = 1.2,
               grading: Optional[float] = None, radius2: Optional[float] = None,
               msh_path=None, h_interface: Optional[float] = None) -> MeshData:
    """The mesh of `cell.two_fibers(...)`: fiber 0 at the origin, fiber 1 at ``distance``
    (centre to centre) in the direction ``angle_deg`` from the load axis x."""
    return mesh_geometry(cell_geometry.two_fibers(radius, cell, distance, angle_deg, radius2),
                         h_fine, h_coarse, fine_band, fine_strip, grading, msh_path, h_interface)


# --------------------------------------------------------------------------
def mesh_geometry(geometry: Geometry, h_fine, h_coarse, fine_band=0.5, fine_strip=1.2,
                  grading=None, msh_path=None, h_interface=None) -> MeshData:
    """Mesh a generated geometry with gmsh (the size fields of the module docstring); the
    fiber surfaces are grouped by their material, the interface curves in "interface"."""
    c = geometry.cell
    domain = (c.xmin, c.xmax, c.ymin, c.ymax)
    fibers = [(f.x, f.y, f.radius) for f in geometry.fibers]
    cell_geometry.check_positive(h_fine=h_fine, h_coarse=h_coarse)
    if h_interface is None:
        h_interface = h_fine
    cell_geometry.check_positive(h_interface=h_interface)
    if h_interface > h_fine:
        raise MeshError(f"h_interface ({h_interface}) must not exceed h_fine ({h_fine})")
    if h_fine > h_coarse:
        raise MeshError(f"h_fine ({h_fine}) must not exceed h_coarse ({h_coarse})")
    if grading is None:
        grading = 2.0 * fibers[0][2]
    cell_geometry.check_positive(grading=grading)
    for k, v in (("fine_band", fine_band), ("fine_strip", fine_strip)):
        if not (math.isfinite(v) and v >= 0):
            raise MeshError(f"{k} must be >= 0, got {v!r}")

    gmsh = _gmsh()
    options = dict(_MESH_OPTIONS, **{"Mesh.MeshSizeMax": float(h_coarse)})
    with gmsh_session(options):
        matrix, fiber_surfs, interface, edges = _build_geometry(gmsh, domain, fibers)
        model = gmsh.model
        model.addPhysicalGroup(2, matrix, name="matrix")
        for mat in dict.fromkeys(f.material for f in geometry.fibers):
            model.addPhysicalGroup(2, [s for f, group in zip(geometry.fibers, fiber_surfs)
                                       if f.material == mat for s in group], name=mat)
        model.addPhysicalGroup(1, interface, name="interface")
        for nm, curves in edges.items():
            model.addPhysicalGroup(1, curves, name=nm)
        _size_fields(gmsh, fibers, matrix, fiber_surfs, h_fine, h_coarse, fine_band,
                     fine_strip, grading, h_interface)
        model.mesh.generate(2)
        if msh_path is not None:
            gmsh.write(str(msh_path))
        return mesh_from_gmsh_model(fibers=fibers, h_fine=float(h_fine), h_coarse=float(h_coarse),
                                    source="generated mesh")


def _build_geometry(gmsh, domain, fibers: Sequence[Fiber]):
    """Rectangle fragmented with the (clipped) disks.

    Returns matrix surface tags, per-fiber surface tags, interface curve tags
    and the outer curve tags of each cell edge."""
    occ = gmsh.model.occ
    x0, x1, y0, y1 = domain
    rect = occ.addRectangle(x0, y0, 0.0, x1 - x0, y1 - y0)
    disks = []
    for cx, cy, r in fibers:
        d = occ.addDisk(cx, cy, 0.0, r, r)
        if not (x0 < cx - r and cx + r < x1 and y0 < cy - r and cy + r < y1):
            # Fiber cut by a symmetry line: keep only its part in the cell.
            out, _ = occ.intersect([(2, d)], [(2, rect)], removeObject=True, removeTool=False)
            if not out:
                raise MeshError(f"fiber at ({cx}, {cy}) does not intersect the cell")
            disks.append([t for _, t in out])
        else:
            disks.append([d])
    tools = [(2, t) for group in disks for t in group]
    _, out_map = occ.fragment([(2, rect)], tools)
    occ.synchronize()

    # out_map[0]: pieces of the rectangle (matrix *and* the fiber overlap);
    # out_map[1 + j]: pieces of tool j.  The matrix is what belongs to the
    # rectangle only.
    tool_pieces = []
    k = 1
    for group in disks:
        pieces = set()
        for _ in group:
            pieces.update(t for _, t in out_map[k])
            k += 1
        tool_pieces.append(sorted(pieces))
    all_fiber = set().union(*map(set, tool_pieces))
    matrix = sorted({t for _, t in out_map[0]} - all_fiber)
    if not matrix:
        raise MeshError("no matrix left after fragmenting the cell with the fibers")

    def curves_of(surfs):
        return {abs(t) for _, t in gmsh.model.getBoundary([(2, s) for s in surfs],
                                                          combined=False, oriented=False)}

    matrix_curves = curves_of(matrix)
    # Interface = curves shared by a fiber and the matrix; the straight cut
    # edges of a quarter/half fiber belong to the fiber only.
    interface = sorted(set().union(*(curves_of(p) & matrix_curves for p in tool_pieces)))

    # Outer boundary = boundary of the union of all surfaces; classify each
    # straight piece by sampling points on it (exact, unlike OCC bounding
    # boxes which carry a tolerance margin).
    outer = gmsh.model.getBoundary([(2, s) for s in matrix + sorted(all_fiber)],
                                   combined=True, oriented=False)
    tol = 1e-9 * max(x1 - x0, y1 - y0)
    lines = {"left": (0, x0), "right": (0, x1), "bottom": (1, y0), "top": (1, y1)}
    edges = {nm: [] for nm in lines}
    for _, c in outer:
        c = abs(c)
        lo, hi = gmsh.model.getParametrizationBounds(1, c)
        ts = [lo[0] + f * (hi[0] - lo[0]) for f in (0.0, 0.31, 0.5, 0.77, 1.0)]
        xyz = gmsh.model.getValue(1, c, ts)
        pts = [(xyz[3 * i], xyz[3 * i + 1]) for i in range(len(ts))]
        hit = [nm for nm, (ax, v) in lines.items() if all(abs(p[ax] - v) <= tol for p in pts)]
        if len(hit) != 1:
            raise MeshError(f"internal: outer curve {c} is not on exactly one cell edge ({hit})")
        edges[hit[0]].append(c)
    for nm, cs in edges.items():
        if not cs:
            raise MeshError(f"internal: no curve on the {nm!r} cell edge")
    return matrix, tool_pieces, interface, edges


def _size_fields(gmsh, fibers, matrix, fiber_surfs, h_fine, h_coarse, fine_band,
                 fine_strip, grading, h_interface):
    """Background size = Min over fibers of Max(outside ramp, inside ramp),
    and over strips (restricted to the matrix).  Distances are analytic
    (MathEval): exact for circles and cheap to evaluate."""
    f = gmsh.model.mesh.field

    def num(v):
        return repr(float(v))

    def math_eval(expr):
        t = f.add("MathEval")
        f.setString(t, "F", expr)
        return t

    def threshold(in_field, dist_min, dist_max, size_min=h_fine, size_max=h_coarse):
        t = f.add("Threshold")
        f.setNumber(t, "InField", in_field)
        f.setNumber(t, "SizeMin", size_min)
        f.setNumber(t, "SizeMax", size_max)
        f.setNumber(t, "DistMin", dist_min)
        f.setNumber(t, "DistMax", dist_max)
        return t

    sizes = []
    for cx, cy, r in fibers:
        rho = f"sqrt((x-({num(cx)}))^2+(y-({num(cy)}))^2)"
        band = fine_band * r
        # Outside: fine up to `band` from the interface (and everywhere
        # inside, where r - R < 0), then linear to h_coarse.
        outside = threshold(math_eval(f"{rho}-{num(r)}"), band, band + grading)
        # Inside: fine at the interface (and everywhere outside, where
        # R - r < 0), coarsening towards the fiber centre.
        inside = threshold(math_eval(f"{num(r)}-{rho}"), 0.0, grading)
        both = f.add("Max")
        f.setNumbers(both, "FieldsList", [outside, inside])
        sizes.append(both)
        if h_interface < h_fine:
            # Interface tractions need more points than the bulk crack (a few elements per quarter circle at least): a
            # finer size on the circle itself, grading to h_fine over a few elements.
            sizes.append(threshold(math_eval(f"abs({rho}-{num(r)})"), 0.0,
                                   4.0 * h_fine, h_interface, h_fine))
        if fine_strip > 0:
            w = fine_strip * r
            strip = threshold(math_eval(f"abs(x-({num(cx)}))"), w, w + grading)
            # Only in the matrix: the strip would otherwise make the whole
            # fiber fine (it is wider than the fiber).  IncludeBoundary keeps
            # the interface curve under the strip too, which is fine anyway.
            restricted = f.add("Restrict")
            f.setNumber(restricted, "InField", strip)
            f.setNumbers(restricted, "SurfacesList", list(matrix))
            sizes.append(restricted)
    total = f.add("Min")
    f.setNumbers(total, "FieldsList", sizes)
    f.setAsBackgroundMesh(total)
