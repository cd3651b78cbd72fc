"""P1 vertex fields on the cohesive DMPlex: sections, Dirichlet constraints, dof index maps.

Each field lives on its own clone of the topology DM (displacement: 2 components on every
vertex; damage: 1 component on the vertices of the materials that can crack), so each
sub-problem gets its own Vec/Mat layout and its own solver. Both sides of an interface
have their own vertices (the mesh is split), hence their own copies of every field.

Constrained dofs sit in the local section (the PETSc way): global vectors hold only free dofs,
`setValuesLocal` drops constrained rows and columns through the DM's local-to-global map,
and boundary values live in the local vector.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..mesh.plex import LocalMesh, get_local_section


class FieldSpace:
    """One P1 field (`ncomp` components) on a subset of the vertices.

    Index arrays are built once: `vdof[v, c]` is the local dof of component c at local
    vertex v (-1 where the field has no dof), and `cell_dofs(cells)` gives the (n, 3*ncomp)
    local dofs of triangles, `coh_dofs` the (nc, 4*ncomp) of cohesive cells, ready for
    `Mat.setValuesLocalRCV` and `np.bincount` residual scatters.
    """

    def __init__(self, lm: LocalMesh, name: str, ncomp: int, vertex_mask: np.ndarray | None = None,
                 constraints: dict | None = None):
        self.lm = lm
        self.name = name
        self.ncomp = ncomp
        dm = lm.dm.clone()
        dm.setName(name)
        vs, ve = dm.getDepthStratum(0)
        nv = ve - vs
        mask = np.ones(nv, dtype=bool) if vertex_mask is None else np.asarray(vertex_mask, bool)
        self.vertex_mask = mask
        # constraints: component -> local vertex indices held fixed
        cons = {int(c): np.unique(np.asarray(v, dtype=np.int64)) for c, v in (constraints or {}).items()}
        ncons = np.zeros(nv, dtype=np.int64)
        conmask = np.zeros((nv, ncomp), dtype=bool)
        for c, verts in cons.items():
            verts = verts[mask[verts]]
            conmask[verts, c] = True
        ncons = conmask.sum(axis=1)
        self.constrained = conmask

        # one field per DM, so the section has no field subsections: each of those, and
        # its constraint part, is another chart over every plex point (edges included),
        # 0.16 KiB per cell for the two spaces (docs/rve.md, "The first step's peak")
        sec = PETSc.Section().create(comm=dm.comm)
        cs, ce = dm.getChart()
        sec.setChart(cs, ce)
        for v in np.nonzero(mask)[0]:
            p = int(v + vs)
            sec.setDof(p, ncomp)
            if ncons[v]:
                sec.setConstraintDof(p, int(ncons[v]))
        sec.setUp()
        for v in np.nonzero(ncons)[0]:
            idx = np.nonzero(conmask[v])[0].astype(PETSc.IntType)
            sec.setConstraintIndices(int(v + vs), idx)
        setter = getattr(dm, "setLocalSection", None) or dm.setSection
        setter(sec)
        self.dm = dm
        self.section = get_local_section(dm)
        vdof = np.full((nv, ncomp), -1, dtype=np.int64)
        for v in np.nonzero(mask)[0]:
            vdof[v] = self.section.getOffset(int(v + vs)) + np.arange(ncomp)
        self.vdof = vdof
        self.nlocal_dofs = self.section.getStorageSize()
        g = dm.createGlobalVec()
        self.global_size = g.getSize()
        self.owned_size = g.getLocalSize()
        g.destroy()
        self.lgmap = dm.getLGMap()

    # index maps -------------------------------------------------------------------------
    def cell_dofs(self, verts: np.ndarray) -> np.ndarray:
        """(n, k) local vertex indices -> (n, k*ncomp) local dofs, vertex-major."""
        d = self.vdof[verts]          # (n, k, ncomp)
        if np.any(d < 0):
            raise ValueError(f"field '{self.name}' has no dofs on some of the requested cells")
        return d.reshape(len(verts), verts.shape[1] * self.ncomp)

    # vectors and matrices -----------------------------------------------------------------
    def local_vec(self) -> PETSc.Vec:
        return self.dm.createLocalVec()

    def global_vec(self) -> PETSc.Vec:
        return self.dm.createGlobalVec()

    def matrix(self) -> PETSc.Mat:
        """A matrix with the DM's preallocation (closure-of-star adjacency covers both sides
        of every cohesive cell); adding outside it is an error, not a silent malloc."""
        A = self.dm.createMat()
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        return A

    def to_local(self, g: PETSc.Vec, loc: PETSc.Vec) -> None:
        """Scatter free values from `g` into `loc`; constrained entries of `loc` are kept."""
        self.dm.globalToLocal(g, loc, addv=PETSc.InsertMode.INSERT_VALUES)

    def to_global(self, loc: PETSc.Vec, g: PETSc.Vec, add: bool = True) -> None:
        mode = PETSc.InsertMode.ADD_VALUES if add else PETSc.InsertMode.INSERT_VALUES
        if add:
            g.zeroEntries()
        self.dm.localToGlobal(loc, g, addv=mode)

    def vertex_values(self, loc_array: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """(nv, ncomp) values per local vertex from a local array (fill where no dofs)."""
        out = np.full(self.vdof.shape, fill, dtype=float)
        m = self.vertex_mask
        out[m] = loc_array[self.vdof[m]]
        return out
