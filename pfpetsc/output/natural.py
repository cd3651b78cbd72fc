"""Per-rank rows to and from PETSc vectors in the natural numbering, for parallel HDF5.

The natural numbering is that of the split serial mesh (see gather.py): its points
("vertex"), triangles ("cell") and cohesive cells ("interface"). A natural vector is an
MPI Vec of N rows of k values (block size k) in PETSc's default layout, so every rank
holds a contiguous block of rows and PETSc's HDF5 viewer writes an (N, k) dataset (1-D
for k = 1) collectively: no rank ever holds a whole field, unlike gather.py's
gather-to-rank-0.

For the files of a periodic cell, vertex fields live on the full mesh (its points are
the identified vertices repeated across the seams, mesh/periodic.py). `full=True` builds
that layout: a second scatter copies each full point's vertex, and the displacement is
unfolded by the macro gradient, u + H a, with the lattice vector a of each point.

The scatters are built once per (kind, k) and reused; the vectors they fill are reused
too (a write copies nothing to rank 0). All methods but `n_rows` are collective over
`lm.comm`.
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from .gather import serial_counts

__all__ = ["NaturalLayout", "KINDS"]

KINDS = ("vertex", "cell", "interface")


class NaturalLayout:
    def __init__(self, lm, full: bool = False):
        self.lm = lm
        self.comm = lm.dm.getComm()
        mc = self.comm.tompi4py()
        n_points, n_tri, n_coh = serial_counts(lm)
        self.sizes = {"vertex": n_points, "cell": n_tri, "interface": n_coh}
        owned = np.asarray(lm.vertex_owned, dtype=bool)
        # rows this rank contributes (owned vertices only: a ghost is another rank's row)
        self._out_rows = {"vertex": np.flatnonzero(owned)}
        # PETSc's index type (32 bit in this build)
        self._src = {"vertex": np.asarray(lm.vertex_source, dtype=PETSc.IntType),
                     "cell": np.asarray(lm.tri_source, dtype=PETSc.IntType),
                     "interface": np.asarray(lm.coh_source, dtype=PETSc.IntType)}
        self.periodic = bool(mc.bcast(getattr(lm, "periodicity", None) is not None
                                      if mc.Get_rank() == 0 else None, root=0))
        self.full = bool(full) and self.periodic
        self._master = self._shift = None
        if self.full:
            self._distribute_unfolding(mc)
        self._fwd: dict = {}     # (kind, k) -> (rows vec, natural vec, scatter)
        self._unf: dict = {}     # k -> (full vec, scatter)
        self._back: dict = {}    # (kind, k) -> (local seq vec, scatter)
        self._checked: set = set()   # kinds whose numbering was checked

    # ---------------------------------------------------------------------------------
    def n_rows(self, kind: str) -> int:
        """Rows of the natural vector `to_natural` fills (the full mesh's points for vertex
        fields of a `full` layout)."""
        if kind == "vertex" and self.full:
            return self._n_full
        return self.sizes[kind]

    def to_natural(self, kind: str, values, macro=None, unfold_as_displacement=False):
        """Collective: values per local row ((n,) or (n, k), float) into the natural Vec of
        this (kind, k), returned (reused: valid until the next call for the same kind and
        k). Vertex rows are all local vertices, ghosts included (only owned ones count).
        With a `full` layout, vertex fields land on the full mesh; with
        `unfold_as_displacement` the first two columns gain H a, H = [[exx, 0], [gxy, eyy]]
        from `macro` = (exx, eyy, gxy)."""
        a = np.asarray(values, dtype=np.float64)
        if a.ndim == 1:
            a = a[:, None]
        if kind == "vertex":
            a = a[self._out_rows["vertex"]]
            src = self._src["vertex"][self._out_rows["vertex"]]
        else:
            src = self._src[kind]
        k = int(self.comm.tompi4py().allreduce(a.shape[1], op=MPI.MAX))
        key = (kind, k)
        if key not in self._fwd:
            self._fwd[key] = self._forward(kind, src, self.sizes[kind], k)
        rows, nat, sc = self._fwd[key]
        rows.getArray()[:] = a.reshape(-1)
        sc.scatter(rows, nat, addv=PETSc.InsertMode.INSERT_VALUES,
                   mode=PETSc.ScatterMode.FORWARD)
        if kind != "vertex" or not self.full:
            return nat
        if k not in self._unf:
            self._unf[k] = self._unfolding(nat, k)
        out, sc2 = self._unf[k]
        sc2.scatter(nat, out, addv=PETSc.InsertMode.INSERT_VALUES,
                    mode=PETSc.ScatterMode.FORWARD)
        if unfold_as_displacement and macro is not None:
            exx, eyy, gxy = map(float, macro)
            H = np.array([[exx, 0.0], [gxy, eyy]])
            arr = out.getArray().reshape(-1, k)
            arr[:, :2] += self._shift @ H.T
        return out

    def from_natural(self, kind: str, nat: PETSc.Vec) -> np.ndarray:
        """Collective: a natural Vec (serial numbering, not the full mesh) back to every
        local row, (n, k): all local vertices (ghosts included), cells or cohesive cells."""
        k = nat.getBlockSize()
        key = (kind, k)
        if key not in self._back:
            src = self._src[kind]
            loc = PETSc.Vec().createSeq(len(src) * k, bsize=k, comm=PETSc.COMM_SELF)
            ix = PETSc.IS().createBlock(k, src, comm=PETSc.COMM_SELF)
            self._back[key] = (loc, PETSc.Scatter().create(nat, ix, loc, None))
            ix.destroy()
        loc, sc = self._back[key]
        sc.scatter(nat, loc, addv=PETSc.InsertMode.INSERT_VALUES,
                   mode=PETSc.ScatterMode.FORWARD)
        return loc.getArray().reshape(-1, k).copy()

    def natural_vec(self, kind: str, k: int) -> PETSc.Vec:
        """A new natural Vec of (kind, k) on the serial numbering (e.g. to load into)."""
        return PETSc.Vec().createMPI((PETSc.DECIDE, self.sizes[kind] * k), bsize=k,
                                     comm=self.comm)

    def destroy(self) -> None:
        for group in (self._fwd.values(), self._unf.values(), self._back.values()):
            for objs in group:
                for o in objs:
                    o.destroy()
        self._fwd, self._unf, self._back = {}, {}, {}

    # ---------------------------------------------------------------------------------
    def _forward(self, kind: str, src, n_total: int, k: int):
        """The scatter of (kind, k); once per kind, a check that the ranks' source numbers
        are a permutation of the natural numbering (else every rank raises)."""
        mc = self.comm.tompi4py()
        bad = int(np.count_nonzero((src < 0) | (src >= n_total)))
        if mc.allreduce(bad):
            raise ValueError(f"natural numbering: {mc.allreduce(bad)} source number(s) "
                             f"outside [0, {n_total}): the distributed mesh's numbering is "
                             "corrupt")
        rows = PETSc.Vec().createMPI((len(src) * k, PETSc.DECIDE), bsize=k, comm=self.comm)
        nat = PETSc.Vec().createMPI((PETSc.DECIDE, n_total * k), bsize=k, comm=self.comm)
        start = rows.getOwnershipRange()[0] // k
        ix = PETSc.IS().createBlock(k, np.arange(start, start + len(src), dtype=PETSc.IntType),
                                    comm=self.comm)
        iy = PETSc.IS().createBlock(k, src, comm=self.comm)
        sc = PETSc.Scatter().create(rows, ix, nat, iy)
        ix.destroy()
        iy.destroy()
        if kind not in self._checked:
            self._checked.add(kind)
            # every natural row must receive exactly one value
            rows.set(1.0)
            nat.set(0.0)
            sc.scatter(rows, nat, addv=PETSc.InsertMode.ADD_VALUES,
                       mode=PETSc.ScatterMode.FORWARD)
            a = nat.getArray()
            dup, miss = mc.allreduce(int(np.sum(a > 1.5))), mc.allreduce(int(np.sum(a < 0.5)))
            if dup or miss:
                raise ValueError(f"natural numbering: the ranks' source numbers are not a "
                                 f"permutation of the {n_total} rows ({dup} given more than "
                                 f"once, {miss} missing)")
        return rows, nat, sc

    def _distribute_unfolding(self, mc) -> None:
        """Each rank's block of the full mesh's points: the vertex each copies, its lattice
        vector (rank 0 holds them whole; sent once)."""
        per = self.lm.periodicity if mc.Get_rank() == 0 else None
        n_full = mc.bcast(len(per.master) if per is not None else None, root=0)
        self._n_full = int(n_full)
        probe = PETSc.Vec().createMPI((PETSc.DECIDE, self._n_full), comm=self.comm)
        ranges = probe.getOwnershipRanges()
        probe.destroy()
        counts = [int(ranges[r + 1] - ranges[r]) for r in range(mc.Get_size())]
        displs = [int(x) for x in ranges[:-1]]
        lo = counts[mc.Get_rank()]
        self._master = np.empty(lo, dtype=PETSc.IntType)
        self._shift = np.empty((lo, 2), dtype=np.float64)
        send = None if per is None else np.ascontiguousarray(per.master, dtype=PETSc.IntType)
        mc.Scatterv(None if send is None else [send, (counts, displs)], self._master, root=0)
        send = None if per is None else np.ascontiguousarray(per.shift, dtype=np.float64)
        mc.Scatterv(None if send is None else
                    [send.reshape(-1), ([2 * c for c in counts], [2 * d for d in displs])],
                    self._shift.reshape(-1), root=0)

    def _unfolding(self, nat: PETSc.Vec, k: int):
        out = PETSc.Vec().createMPI((len(self._master) * k, self._n_full * k), bsize=k,
                                    comm=self.comm)
        start = out.getOwnershipRange()[0] // k
        ix = PETSc.IS().createBlock(k, self._master, comm=self.comm)
        iy = PETSc.IS().createBlock(k, np.arange(start, start + len(self._master),
                                                 dtype=PETSc.IntType), comm=self.comm)
        sc = PETSc.Scatter().create(nat, ix, out, iy)
        ix.destroy()
        iy.destroy()
        return out, sc
