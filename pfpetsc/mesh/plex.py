"""The distributed DMPlex with cohesive cells, and the local views the FEM layer needs.

Built serially on rank 0 from a `SplitMesh` (cohesive insertion after distribution is
broken in PETSc 3.18: it duplicates dofs), then distributed with overlap 0, so every cell lives on
exactly one rank and closure-only assembly needs no ghost-cell skipping.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from .cohesive import SplitMesh, check_cohesive
from .edges import EDGE_NAMES
from .meshdata import MeshError
from .periodic import minimum_image

# PT-Scotch 7 (PETSc's only graph partitioner on Debian) partitions with several threads
# and then gives a different partition on every run (measured: same mesh, 2 ranks, 5 runs,
# 4 partitions). One thread makes runs reproducible; it is read when Scotch first
# partitions, so setting it here, before any distribute(), is enough. A user's value wins.
os.environ.setdefault("SCOTCH_PTHREAD_NUMBER", "1")

_PT = PETSc.DM.PolytopeType


def _set_label(dm, name: str, points: np.ndarray, values: np.ndarray) -> None:
    dm.createLabel(name)
    label = dm.getLabel(name)
    for v in np.unique(values):
        sel = np.asarray(points[values == v], dtype=PETSc.IntType)
        label.setStratumIS(int(v), PETSc.IS().createGeneral(sel, comm=PETSc.COMM_SELF))


def _serial_dag(dm, sm: SplitMesh | None) -> None:
    """Fill the (still empty) plex on rank 0 with triangles, cohesive cells and vertices."""
    dm.setDimension(2)
    dm.createLabel("celltype")  # before any setCellType, or 4-vertex cells become quads
    if sm is None:
        dm.setChart(0, 0)
        dm.setUp()
        dm.symmetrize()
        dm.stratify()
        return
    M, K, N = len(sm.triangles), len(sm.cohesive), len(sm.points)
    C = M + K
    dm.setChart(0, C + N)
    for c in range(M):
        dm.setConeSize(c, 3)
    for c in range(M, C):
        dm.setConeSize(c, 4)
    dm.setUp()
    tri = (sm.triangles + C).astype(PETSc.IntType)
    coh = (sm.cohesive + C).astype(PETSc.IntType)
    for c in range(M):
        dm.setCone(c, tri[c])
    for k in range(K):
        dm.setCone(M + k, coh[k])
    dm.symmetrize()
    dm.stratify()
    for c in range(M):
        dm.setCellType(c, _PT.TRIANGLE)
    for c in range(M, C):
        dm.setCellType(c, _PT.SEG_PRISM_TENSOR)
    for v in range(C, C + N):
        dm.setCellType(v, _PT.POINT)


def _set_coordinates(dm, coords: np.ndarray) -> None:
    """Vertex coordinates on the (interpolated) plex, one 2-vector per vertex."""
    vs, ve = dm.getDepthStratum(0)
    dm.setCoordinateDim(2)
    cdm = dm.getCoordinateDM()
    sec = PETSc.Section().create(comm=dm.comm)
    sec.setNumFields(1)
    sec.setFieldComponents(0, 2)
    sec.setChart(vs, ve)
    for v in range(vs, ve):
        sec.setDof(v, 2)
        sec.setFieldDof(v, 0, 2)
    sec.setUp()
    _set_local_section(cdm, sec)
    vec = PETSc.Vec().createSeq(2 * (ve - vs), bsize=2, comm=PETSc.COMM_SELF)
    vec.setArray(np.ascontiguousarray(coords, dtype=PETSc.RealType).ravel())
    dm.setCoordinatesLocal(vec)


def _set_local_section(dm, sec) -> None:
    setter = getattr(dm, "setLocalSection", None) or dm.setSection
    setter(sec)


def get_local_section(dm):
    getter = getattr(dm, "getLocalSection", None) or dm.getSection
    return getter()


def build_plex(sm: SplitMesh | None, comm=PETSc.COMM_WORLD) -> PETSc.DMPlex:
    """Serial plex on rank 0 (others empty), interpolated, labelled, with coordinates."""
    rank = comm.getRank()
    dm = PETSc.DMPlex().create(comm=comm)
    dm.setName("pfpetsc")
    _serial_dag(dm, sm if rank == 0 else None)
    dm.interpolate()
    names = ["material", "region", "interface", "source"] + list(EDGE_NAMES)
    if rank == 0 and sm is not None:
        M, K = len(sm.triangles), len(sm.cohesive)
        C = M + K
        vs, ve = dm.getDepthStratum(0)
        if vs != C or ve - vs != len(sm.points):
            raise MeshError("unexpected DMPlex numbering after interpolation "
                            f"(vertices [{vs}, {ve}), expected [{C}, {C + len(sm.points)}))")
        _set_coordinates(dm, sm.points)
        cells = np.arange(M)
        _set_label(dm, "material", cells, sm.cell_material)
        _set_label(dm, "region", cells, sm.cell_region)
        _set_label(dm, "interface", np.arange(M, C), sm.cohesive_fiber)
        for name in EDGE_NAMES:
            e = sm.boundary.get(name, np.zeros((0, 2), dtype=np.int64))
            verts = np.unique(e.ravel()) + C
            faces = np.array([dm.getJoin([int(p + C), int(q + C)])[0] for p, q in e],
                             dtype=np.int64).reshape(-1)
            pts = np.concatenate([verts, faces])
            _set_label(dm, name, pts, np.ones(len(pts), dtype=np.int64))
    else:
        _set_coordinates(dm, np.zeros((0, 2)))
        for name in names:
            dm.createLabel(name)
    for name in names:
        if not dm.hasLabel(name):
            dm.createLabel(name)
    return dm


@dataclass
class LocalMesh:
    """What one rank holds after distribution, as flat numpy arrays in local numbering.

    Vertex arrays are indexed by local vertex index v - vStart. Cells are those of this
    rank (overlap 0: each cell on exactly one rank).
    """

    dm: PETSc.DMPlex
    coords: np.ndarray          # (nv, 2)
    vertex_owned: np.ndarray    # (nv,) bool: this rank owns the vertex (not a point-SF leaf)
    vertex_source: np.ndarray   # (nv,) vertex number in the split serial mesh (output order)
    tri: np.ndarray             # (nt, 3) local vertex indices, CCW
    tri_material: np.ndarray    # (nt,)
    tri_region: np.ndarray      # (nt,)
    tri_source: np.ndarray      # (nt,) cell number in the serial mesh
    coh: np.ndarray             # (nc, 4) local vertex indices [a, b, a', b']
    coh_fiber: np.ndarray       # (nc,)
    coh_source: np.ndarray      # (nc,) cohesive cell number in the serial mesh
    edge_vertices: dict = field(default_factory=dict)  # name -> local vertex indices
    materials: list = field(default_factory=list)
    fibers: list = field(default_factory=list)        # (cx, cy, R) of each fiber
    fiber_materials: list = field(default_factory=list)  # the bulk material of each fiber
    bounds: tuple = ()
    serial: SplitMesh | None = None  # rank 0 keeps the split serial mesh for output
    # periodic cells (mesh/periodic.py): the lattice periods (Lx, Ly), None otherwise; rank 0
    # also keeps how the full split mesh maps onto the identified one (output)
    period: tuple | None = None
    periodicity: object = None
    packing_stats: dict | None = None   # RVEs: the packing's statistics (mesh summary)
    fiber_ids: list | None = None       # RVEs: the packing's fiber of each entry of `fibers`

    def cell_coords(self, conn: np.ndarray) -> np.ndarray:
        """(n, k, 2) vertex coordinates of cells (n, k): on a periodic cell unwrapped about
        each cell's first vertex by the minimum image (a cell across the seam is whole)."""
        x = self.coords[conn]
        if self.period is None or not len(x):
            return x
        return x[:, :1] + minimum_image(x - x[:, :1], self.period)

    def min_image(self, d: np.ndarray) -> np.ndarray:
        """Difference vectors as the shortest lattice translate (identity if not periodic)."""
        return d if self.period is None else minimum_image(d, self.period)

    @property
    def comm(self):
        return self.dm.comm.tompi4py()

    @property
    def vstart(self) -> int:
        return self.dm.getDepthStratum(0)[0]


def _label_values(dm, name: str, points: np.ndarray, default=-1) -> np.ndarray:
    out = np.full(len(points), default, dtype=np.int64)
    label = dm.getLabel(name)
    ids = dm.getLabelIdIS(name).getIndices()
    base = points[0] if len(points) else 0
    for v in ids:
        p = dm.getStratumIS(name, int(v)).getIndices()
        sel = p[(p >= base) & (p < base + len(points))] - base
        out[sel] = v
    del label
    return out


def localize(dm: PETSc.DMPlex, sm: SplitMesh | None, source: np.ndarray,
             materials, fibers, bounds, period=None) -> LocalMesh:
    """Flatten the local part of the distributed plex into numpy arrays (once, at set-up)."""
    cs, ce = dm.getHeightStratum(0)
    vs, ve = dm.getDepthStratum(0)
    nv = ve - vs
    ctype = np.array([dm.getCellType(c) for c in range(cs, ce)], dtype=np.int64)
    tri_cells = np.nonzero(ctype == _PT.TRIANGLE)[0] + cs
    coh_cells = np.nonzero(ctype == _PT.SEG_PRISM_TENSOR)[0] + cs
    if len(tri_cells) + len(coh_cells) != ce - cs:
        raise MeshError("the mesh holds cells that are neither triangles nor cohesive cells")

    def closure_vertices(cells, nvert):
        out = np.empty((len(cells), nvert), dtype=np.int64)
        for i, c in enumerate(cells):
            cl = dm.getTransitiveClosure(int(c))[0]
            out[i] = cl[(cl >= vs) & (cl < ve)] - vs
        return out

    tri = closure_vertices(tri_cells, 3)
    coh = closure_vertices(coh_cells, 4)
    sec = dm.getCoordinateSection()
    xl = dm.getCoordinatesLocal().getArray().reshape(-1, 2)
    off = np.array([sec.getOffset(v) for v in range(vs, ve)], dtype=np.int64) // 2
    coords = xl[off] if nv else np.zeros((0, 2))
    # Orient triangles CCW (closure order follows cone orientation).
    if len(tri):
        x = coords[tri] if period is None else \
            coords[tri][:, :1] + minimum_image(coords[tri] - coords[tri][:, :1], period)
        area2 = ((x[:, 1, 0] - x[:, 0, 0]) * (x[:, 2, 1] - x[:, 0, 1])
                 - (x[:, 2, 0] - x[:, 0, 0]) * (x[:, 1, 1] - x[:, 0, 1]))
        flip = area2 < 0
        tri[flip] = tri[flip][:, [0, 2, 1]]

    leaves = np.zeros(0, dtype=np.int64)
    if dm.comm.getSize() > 1:
        _, lv, _ = dm.getPointSF().getGraph()
        leaves = np.asarray(lv, dtype=np.int64)
    owned = np.ones(nv, dtype=bool)
    lv = leaves[(leaves >= vs) & (leaves < ve)] - vs
    owned[lv] = False

    allcells = np.arange(cs, ce)
    mat = _label_values(dm, "material", allcells)
    reg = _label_values(dm, "region", allcells)
    fib = _label_values(dm, "interface", allcells)
    edge_vertices = {}
    for name in EDGE_NAMES:
        if dm.getLabelSize(name) and dm.getStratumSize(name, 1):
            p = dm.getStratumIS(name, 1).getIndices()
            edge_vertices[name] = np.sort(p[(p >= vs) & (p < ve)] - vs)
        else:
            edge_vertices[name] = np.zeros(0, dtype=np.int64)

    M_serial = len(sm.triangles) if sm is not None else 0
    src_cells = source[cs:ce] if len(source) else np.zeros(0, dtype=np.int64)
    C_serial = comm_bcast_int(dm, M_serial + (len(sm.cohesive) if sm is not None else 0))
    M_serial = comm_bcast_int(dm, M_serial)
    vsrc = source[vs:ve] - C_serial
    lm = LocalMesh(
        dm=dm, coords=coords, vertex_owned=owned, vertex_source=vsrc,
        tri=tri, tri_material=mat[tri_cells - cs], tri_region=reg[tri_cells - cs],
        tri_source=src_cells[tri_cells - cs],
        coh=coh, coh_fiber=fib[coh_cells - cs], coh_source=src_cells[coh_cells - cs] - M_serial,
        edge_vertices=edge_vertices, materials=list(materials), fibers=list(fibers),
        bounds=tuple(bounds), serial=sm, period=None if period is None else tuple(period))
    check_local(lm, _side_neighbours(dm, coh_cells, tri_cells))
    return lm


def comm_bcast_int(dm, value: int) -> int:
    return dm.comm.tompi4py().bcast(int(value), root=0)


def _side_neighbours(dm, coh_cells, tri_cells) -> np.ndarray:
    """(nc, 2) local triangle index on the negative and positive side, -1 if not on this rank.

    After interpolation a cohesive cone is [f-, f+, t_a, t_b]; the side's triangle is the
    other cell in the face's support.
    """
    cs = dm.getHeightStratum(0)[0]
    tindex = np.full(dm.getHeightStratum(0)[1] - cs, -1, dtype=np.int64)
    tindex[tri_cells - cs] = np.arange(len(tri_cells))
    out = np.full((len(coh_cells), 2), -1, dtype=np.int64)
    for i, c in enumerate(coh_cells):
        cone = dm.getCone(int(c))
        for side in range(2):
            for q in dm.getSupport(int(cone[side])):
                if q != c and tindex[q - cs] >= 0:
                    out[i, side] = tindex[q - cs]
    return out


def check_local(lm: LocalMesh, sides: np.ndarray) -> None:
    """Checks after distribution, collectively: coincident pairs and consistent normals.

    The full neighbour check runs serially before distribution (`check_cohesive`); here
    we check what distribution could have broken. With overlap 0 a side's triangle may
    live on another rank; those cells are checked on the rank that has the neighbour.
    """
    msg = ""
    if len(lm.coh):
        x = lm.cell_coords(lm.coh)
        scale = max(np.ptp(lm.coords, axis=0).max(), 1e-300)
        gap = np.maximum(np.linalg.norm(x[:, 0] - x[:, 2], axis=1),
                         np.linalg.norm(x[:, 1] - x[:, 3], axis=1))
        if np.any(gap > 1e-12 * scale):
            k = int(np.argmax(gap))
            msg = (f"cohesive cell at ({x[k, 0, 0]:.6g}, {x[k, 0, 1]:.6g}): vertex pairs do not "
                   "coincide after distribution")
        t = x[:, 1] - x[:, 0]
        nrm = np.stack([t[:, 1], -t[:, 0]], axis=1)
        mid = 0.5 * (x[:, 0] + x[:, 1])
        for side, sign, name in ((0, -1.0, "negative"), (1, 1.0, "positive")):
            has = sides[:, side] >= 0
            cen = lm.cell_coords(lm.tri[sides[has, side]]).mean(axis=1)
            s = sign * np.einsum("ij,ij->i", nrm[has], lm.min_image(cen - mid[has]))
            if not msg and np.any(s <= 0):
                k = np.nonzero(has)[0][int(np.argmin(s))]
                msg = (f"cohesive cell at ({x[k, 0, 0]:.6g}, {x[k, 0, 1]:.6g}): its normal does "
                       f"not point from the negative side to the positive side ({name} side)")
        for side, name in ((0, "negative"), (1, "positive")):
            if not msg and lm.dm.comm.getSize() == 1 and np.any(sides[:, side] < 0):
                k = int(np.nonzero(sides[:, side] < 0)[0][0])
                msg = (f"cohesive cell at ({x[k, 0, 0]:.6g}, {x[k, 0, 1]:.6g}) has no "
                       f"{name}-side neighbour")
    msgs = lm.comm.allgather(msg)
    bad = [m for m in msgs if m]
    if bad:
        raise MeshError(bad[0])


def distribute(sm: SplitMesh | None, materials, fibers, bounds,
               comm=PETSc.COMM_WORLD, partitioner: str | None = None,
               period=None) -> LocalMesh:
    """Build on rank 0, check, distribute (overlap 0) and flatten the local part."""
    rank = comm.getRank()
    err = ""
    # a periodic mesh is checked before its edges are identified (mesh/build.py): on the
    # torus the vertex coordinates of cells across the seam are not their positions
    if rank == 0 and sm is not None and period is None:
        try:
            check_cohesive(sm.points, sm.triangles, sm.cohesive,
                           sm.cohesive_neg_cell, sm.cohesive_pos_cell)
        except MeshError as e:
            err = str(e)
    err = comm.tompi4py().bcast(err, root=0)
    if err:
        raise MeshError(err)
    dm = build_plex(sm, comm)
    cs, ce = dm.getChart()
    src0 = np.arange(cs, ce, dtype=np.int64)
    # No dm.setFromOptions() here: on PETSc 3.18 it makes the migration SF returned by
    # distribute() map to garbage roots (measured). The partitioner still reads its options
    # (-petscpartitioner_type ...).
    if comm.getSize() > 1:
        part = dm.getPartitioner()
        if partitioner:
            part.setType(partitioner)
        part.setFromOptions()
        sf = dm.distribute(overlap=0)
        cs2, ce2 = dm.getChart()
        source = np.full(ce2 - cs2, -1, dtype=np.int64)
        if sf is not None:
            root = src0.astype(np.int32)
            leaf = np.full(ce2 - cs2, -1, dtype=np.int32)
            sf.bcastBegin(MPI.INT, root, leaf, MPI.REPLACE)
            sf.bcastEnd(MPI.INT, root, leaf, MPI.REPLACE)
            source = leaf.astype(np.int64)
        else:
            source = src0
    else:
        source = src0
    return localize(dm, sm, source, materials, fibers, bounds, period)
