"""A square plate with a central circular hole (or inclusion), uniform P1 triangles: the
mesh of the same-problem benchmark (scripts/bench/same_problem.py) and of the scene
without fibers in the tests.

Written with the plain gmsh API in the naming convention of
`pfpetsc.mesh.gmsh_reader.read_msh` (see make_example.py): the 2D group "matrix" (and
"fiber" for an inclusion), the 1D groups "left", "right", "bottom", "top". The right edge
has a vertex at (half, 0): the pin against rigid motion in y that pfpetsc's full cell uses.

    .venv/bin/python meshes/plate_with_hole.py OUT.msh --h 0.01 [--xdmf]
"""
import argparse

import gmsh


def make(path, h, half=0.5, radius=0.1, inclusion=False, xdmf=False):
    """Write `path` (.msh 4.1); with xdmf=True also path[:-4] + ".xdmf" (triangles only,
    2D points: what dolfin reads). Returns (vertices, triangles)."""
    gmsh.initialize(argv=[], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("plate_with_hole")
        geo = gmsh.model.geo
        a = half
        pts = [geo.addPoint(x, y, 0) for x, y in
               [(-a, -a), (a, -a), (a, 0.0), (a, a), (-a, a)]]
        edges = [geo.addLine(pts[i], pts[(i + 1) % 5]) for i in range(5)]
        c = geo.addPoint(0, 0, 0)
        q = [geo.addPoint(x, y, 0) for x, y in
             [(radius, 0), (0, radius), (-radius, 0), (0, -radius)]]
        arcs = [geo.addCircleArc(q[i], c, q[(i + 1) % 4]) for i in range(4)]
        outer = geo.addCurveLoop(edges)
        hole = geo.addCurveLoop(arcs)
        surfaces = {"matrix": [geo.addPlaneSurface([outer, hole])]}
        if inclusion:
            surfaces["fiber"] = [geo.addPlaneSurface([hole])]
        geo.synchronize()
        for name, s in surfaces.items():
            gmsh.model.addPhysicalGroup(2, s, name=name)
        for name, e in {"bottom": [edges[0]], "right": edges[1:3], "top": [edges[3]],
                        "left": [edges[4]]}.items():
            gmsh.model.addPhysicalGroup(1, e, name=name)
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.model.mesh.generate(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(str(path))
        nv = len(gmsh.model.mesh.getNodes()[0])
        types, tags, _ = gmsh.model.mesh.getElements(2)
        ntri = sum(len(t) for t in tags)
    finally:
        gmsh.finalize()
    if xdmf:
        import meshio
        m = meshio.read(str(path))
        tri = m.get_cells_type("triangle")
        meshio.write(str(path)[:-4] + ".xdmf", meshio.Mesh(m.points[:, :2], [("triangle", tri)]))
    return nv, ntri


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--h", type=float, default=0.01)
    ap.add_argument("--half", type=float, default=0.5)
    ap.add_argument("--radius", type=float, default=0.1)
    ap.add_argument("--inclusion", action="store_true")
    ap.add_argument("--xdmf", action="store_true")
    a = ap.parse_args()
    print(make(a.out, a.h, a.half, a.radius, a.inclusion, a.xdmf))
