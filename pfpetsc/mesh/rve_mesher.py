"""The periodic gmsh mesh of a random fiber packing (`packing.Packing`): the RVE cell.

The cell [0, L]^2 is fragmented with every image of every fiber that meets it
(`packing.images`: a fiber cut by an edge appears once on each side), so fibers and
matrix share their interface curves. The right edge is meshed as the translate of the left
one and the top as the translate of the bottom (gmsh `mesh.setPeriodic`): nodes on opposite
edges match, which `periodic.identify` relies on.

Sizes: ``h_fine`` everywhere in the matrix (a matrix crack may run anywhere in an RVE),
``h_interface`` on the interfaces, grading inside each fiber to ``h_coarse`` over
``grading`` from its surface (fibers do not crack).

Physical groups as for the other generated cells: 2D "matrix" and "fiber", 1D "interface",
"left", "right", "bottom", "top". The fibers of the `MeshData` are the images (cx, cy, R);
`fiber_ids` maps each image to its fiber of the packing.
"""
from __future__ import annotations

from typing import List

from .gmsh_reader import _gmsh, gmsh_session, mesh_from_gmsh_model
from .meshdata import MeshData, MeshError
from .mesher import _MESH_OPTIONS, _build_geometry
from .packing import Packing, images


def image_list(packing: Packing):
    """[(cx, cy, R)] of every image meeting the cell, and the fiber id of each."""
    im = images(packing)
    return [(x, y, r) for x, y, r, _ in im], [i for *_, i in im]


def mesh_packing(packing: Packing, h_fine: float, h_coarse: float, h_interface=None,
                 grading=None, msh_path=None) -> MeshData:
    """The periodic mesh of `packing` (see the module docstring)."""
    h_interface = h_fine if h_interface is None else h_interface
    if not 0 < h_interface <= h_fine <= h_coarse:
        raise MeshError(f"mesh sizes need 0 < h_interface ({h_interface}) <= h_fine "
                        f"({h_fine}) <= h_coarse ({h_coarse})")
    L = packing.cell
    fibers, ids = image_list(packing)
    if grading is None:
        grading = 2.0 * float(packing.radii.mean()) if packing.n else L
    gmsh = _gmsh()
    with gmsh_session(dict(_MESH_OPTIONS, **{"Mesh.MeshSizeMax": float(h_coarse)})):
        model = gmsh.model
        matrix, fiber_surfs, interface, edges = _build_geometry(gmsh, (0.0, L, 0.0, L),
                                                                fibers)
        model.addPhysicalGroup(2, matrix, name="matrix")
        if fibers:
            model.addPhysicalGroup(2, [s for g in fiber_surfs for s in g], name="fiber")
            model.addPhysicalGroup(1, interface, name="interface")
        for nm, curves in edges.items():
            model.addPhysicalGroup(1, curves, name=nm)
        _set_periodic(gmsh, edges, L)
        _size_fields(gmsh, matrix, fiber_surfs, interface, h_fine, h_coarse, h_interface,
                     grading)
        model.mesh.generate(2)
        if msh_path is not None:
            gmsh.write(str(msh_path))
        md = mesh_from_gmsh_model(fibers=fibers or None, h_fine=float(h_fine),
                                  h_coarse=float(h_coarse), source="generated RVE mesh")
    md.fiber_ids = list(ids)
    md.packing_stats = packing_report(packing, md)
    return md


def packing_report(packing: Packing, md: MeshData) -> dict:
    """What `pfpetsc mesh` reports of a packing: the Vf of the disks and of the meshed
    (polygonal) fibers, the nearest-neighbour surface gaps, and Ripley's K against complete
    spatial randomness as L(r) - r = sqrt(K / pi) - r at 8 radii (0 for CSR, negative at
    short range for a hard-core pattern)."""
    from .packing_stats import stats
    s = stats(packing, n_r=8)
    fib = md.cell_material != md.materials.index("matrix")
    L = packing.cell
    out = {"n_fibers": s["n"], "cell": s["cell"], "vf": s["vf"],
           "vf_mesh": float(md.areas()[fib].sum() / L ** 2), "min_gap": s["min_gap"],
           "nn_gap": s["nn_gap"]}
    out["ripley"] = {"r": [float(v) for v in s["r"]],
                     "L_minus_r": [float(v) for v in s["L_minus_r"]]}
    return out


def _endpoints(gmsh, c: int):
    lo, hi = gmsh.model.getParametrizationBounds(1, c)
    xyz = gmsh.model.getValue(1, c, [lo[0], hi[0]])
    return sorted([(xyz[0], xyz[1]), (xyz[3], xyz[4])])


def _set_periodic(gmsh, edges: dict, L: float) -> None:
    """Right = left + (L, 0), top = bottom + (0, L), curve by curve (the edges are split
    where fibers cross them; a periodic packing splits opposite edges at matching points)."""
    tol = 1e-7 * L
    for slave, master, (dx, dy) in (("right", "left", (L, 0.0)), ("top", "bottom", (0.0, L))):
        ends = {m: _endpoints(gmsh, m) for m in edges[master]}
        pairs: List = []
        for s in edges[slave]:
            es = _endpoints(gmsh, s)
            hit = [m for m, em in ends.items()
                   if all(abs(ps[0] - pm[0] - dx) <= tol and abs(ps[1] - pm[1] - dy) <= tol
                          for ps, pm in zip(es, em))]
            if len(hit) != 1:
                raise MeshError(f"internal: the {slave} edge piece {es} has no periodic "
                                f"partner on the {master} edge")
            pairs.append((s, hit[0]))
        if len(pairs) != len(edges[master]):
            raise MeshError(f"internal: the {slave} and {master} edges are split differently")
        T = [1, 0, 0, dx, 0, 1, 0, dy, 0, 0, 1, 0, 0, 0, 0, 1]
        gmsh.model.mesh.setPeriodic(1, [s for s, _ in pairs], [m for _, m in pairs], T)


def _size_fields(gmsh, matrix, fiber_surfs, interface, h_fine, h_coarse, h_interface,
                 grading) -> None:
    """h_fine in the matrix; in the fibers h_interface at the surface grading to h_coarse;
    finer than h_fine on the interfaces when h_interface < h_fine."""
    f = gmsh.model.mesh.field
    const = f.add("MathEval")
    f.setString(const, "F", repr(float(h_fine)))
    in_matrix = f.add("Restrict")
    f.setNumber(in_matrix, "InField", const)
    f.setNumbers(in_matrix, "SurfacesList", list(matrix))
    sizes = [in_matrix]
    surfs = [s for g in fiber_surfs for s in g]
    if surfs:
        dist = f.add("Distance")
        f.setNumbers(dist, "CurvesList", list(interface))
        f.setNumber(dist, "Sampling", 200)
        ramp = f.add("Threshold")
        f.setNumber(ramp, "InField", dist)
        f.setNumber(ramp, "SizeMin", h_interface)
        f.setNumber(ramp, "SizeMax", h_coarse)
        f.setNumber(ramp, "DistMin", 0.0)
        f.setNumber(ramp, "DistMax", grading)
        in_fibers = f.add("Restrict")
        f.setNumber(in_fibers, "InField", ramp)
        f.setNumbers(in_fibers, "SurfacesList", surfs)
        sizes.append(in_fibers)
        if h_interface < h_fine:
            near = f.add("Threshold")
            f.setNumber(near, "InField", dist)
            f.setNumber(near, "SizeMin", h_interface)
            f.setNumber(near, "SizeMax", h_fine)
            f.setNumber(near, "DistMin", 0.0)
            f.setNumber(near, "DistMax", 4.0 * h_fine)
            sizes.append(near)
    total = f.add("Min")
    f.setNumbers(total, "FieldsList", sizes)
    f.setAsBackgroundMesh(total)
