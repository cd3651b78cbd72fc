"""An exact Cholesky solve whose work divides over the ranks: each rank factors its own
block, and the interface between the blocks is solved through its dense Schur complement.

Why: on one rank CG on a reused CHOLMOD factor is the fastest u- and d-solve, but the
factor does not divide over ranks (PCTELESCOPE and PCREDUNDANT repeat the serial solve,
MUMPS's distributed triangular solves are slower than CHOLMOD's serial ones), and no
iterative method tried comes within 5x of it (docs/bench/scaling_status.md).

How (`pfpetsc/native/schur_cholmod.c`): a rank's interface dofs G are its owned rows that
couple to other ranks' rows; the rest, its interior I, couples only to its own rows. Each
rank factors its diagonal block (the owned rows and columns, a principal submatrix, so SPD)
with the interface ordered last; the factor's last block gives the rank's part of the
interface Schur complement, and the global one is those parts plus the couplings between
the ranks' interfaces (the off-diagonal blocks' entries):
    S = blockdiag_r(A_GrGr - A_GrIr A_Ir^-1 A_IrGr) + offdiag(A_GG).
A solve is one forward sweep on each rank (condensing its right-hand side onto G), one
dense solve with S (on every rank, after an all-gather of the condensed right-hand sides),
and one backward sweep on each rank: the work of one solve on a block of 1/nranks the size.
S is dense: fine for 2 ranks' cut (a few thousand dofs); it grows with the ranks.

Used as a PETSc Python preconditioner: `-u_pc_type python -u_pc_python_type
pfpetsc.solvers.schur_factor.SchurFactor` (or `-d_...`). Factor failures (an operator
that is not SPD, on any rank) set the PC's failed reason, so KSP stops with
DIVERGED_PCSETUP_FAILED, which the solvers check.
"""
from __future__ import annotations

import atexit
import ctypes
import functools
import os

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..capi import mpiaij_blocks, nonzero_state, pc_set_failed_reason, seqaij_row_ij, \
    seqaij_values
from .profiling import phase

LIBRARY = os.path.join(os.path.dirname(os.path.dirname(__file__)), "native", "libpfschur.so")
PC_FACTOR_NUMERIC_ZEROPIVOT = 2
PC_FACTOR_OTHER = 4
# CHOLMOD's ordering methods (cholmod_core.h) by the numbers pfs_ordering returns
_ORDERINGS = {0: "natural", 1: "given", 2: "amd", 3: "metis", 4: "nesdis"}
_ANALYSIS_ERRORS = {1: "CHOLMOD's analysis failed", 2: "the interface could not be ordered last",
                    3: "out of memory"}


class NativeMissing(RuntimeError):
    pass


@functools.lru_cache(maxsize=None)
def _lib() -> ctypes.CDLL:
    if not os.path.exists(LIBRARY):
        raise NativeMissing(f"{LIBRARY} is missing: `make setup` (scripts/setup.sh) builds it "
                            "with gcc from schur_cholmod.c (needs libsuitesparse-dev)")
    lib = ctypes.CDLL(LIBRARY)
    P, I, D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    IP = ctypes.POINTER(ctypes.c_int)
    sig = {"pfs_new": (P, [I, P, P, I, P, IP]), "pfs_free": (None, [P]),
           "pfs_factor": (I, [P, P, IP]), "pfs_schur": (I, [P, P]),
           "pfs_condense": (I, [P, P, P]), "pfs_expand": (I, [P, P, P]),
           "pfs_factor_entries": (D, [P]),
           "pfs_ordering": (I, [P, ctypes.POINTER(D), ctypes.POINTER(D)]),
           "pfs_dense_factor": (I, [I, P]), "pfs_dense_solve": (I, [I, P, P]),
           "pfs_sweeps_baseline": (I, [I])}
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    return lib


def available() -> bool:
    try:
        _lib()
    except (NativeMissing, OSError):
        return False
    return True


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def _positions(sorted_keys: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, bool]:
    """Where each of `keys` is in `sorted_keys`, and whether all are there."""
    pos = np.minimum(np.searchsorted(sorted_keys, keys), max(len(sorted_keys) - 1, 0))
    return pos, bool(len(sorted_keys) and np.array_equal(sorted_keys[pos], keys))


# PCs with this context, to be emptied before PetscFinalize: petsc4py 3.18 destroys the
# objects left at exit inside PetscFinalize, where calling back into Python (PCReset_Python)
# crashes the interpreter. This handler is registered after petsc4py's, so it runs first.
_LIVE: list = []


def _register(pc: PETSc.PC) -> None:
    if not any(p.handle == pc.handle for p in _LIVE):
        _LIVE.append(pc)


@atexit.register
def _release() -> None:
    while _LIVE:
        pc = _LIVE.pop()
        if pc.handle:
            pc.setType(PETSc.PC.Type.NONE)


class SchurFactor:
    """PCPYTHON context (see the module's doc)."""

    def __init__(self):
        self._h = None          # the native handle
        self._state = None      # the operator's pattern the analysis was made for
        self._failed = False    # the last set-up failed (the PC's failed reason is set)
        self.stats = {"analyses": 0, "factorizations": 0, "applies": 0,
                      "interface": 0, "factor_entries": 0.0, "ordering": None,
                      "interior_entries": {}}

    def create(self, pc: PETSc.PC) -> None:
        # registered as soon as PETSc makes the PC (from the options too), not at its
        # first set-up: a run may end before its first solve
        _register(pc)

    def destroy(self, pc=None):
        if self._h is not None:
            _lib().pfs_free(self._h)
            self._h = None

    # -- set-up -----------------------------------------------------------------------
    @staticmethod
    def _pattern_key(P: PETSc.Mat, blocks) -> tuple:
        # another matrix may have the same nonzero state: the handles tell them apart
        return (P.handle, blocks[:2], nonzero_state(P))

    def _blocks(self, P: PETSc.Mat):
        if P.getComm().getSize() == 1:
            return P.handle, None, np.zeros(0, dtype=PETSc.IntType)
        return mpiaij_blocks(P)

    def _analyze(self, P: PETSc.Mat, blocks) -> str | None:
        """The symbolic analysis on every rank; what failed (the same on every rank), or
        None."""
        lib = _lib()
        self.destroy()
        comm = P.getComm().tompi4py()
        ad, ao, garray = blocks
        ia, ja = seqaij_row_ij(ad)
        n = len(ia) - 1
        if ao is not None:
            oi, oj = seqaij_row_ij(ao)
            rows = np.flatnonzero(np.diff(oi) > 0).astype(np.int32)
        else:
            oi, oj = np.zeros(n + 1, dtype=np.int32), np.zeros(0, dtype=np.int32)
            rows = np.zeros(0, dtype=np.int32)
        self._ia = np.ascontiguousarray(ia, dtype=np.int32)
        self._ja = np.ascontiguousarray(ja, dtype=np.int32)
        self._gamma = rows
        info = ctypes.c_int()
        h = lib.pfs_new(n, _ptr(self._ia), _ptr(self._ja), len(rows), _ptr(rows),
                        ctypes.byref(info))
        worst = comm.allreduce(0 if h else -int(info.value) or 1, op=MPI.MAX)
        if worst:
            if h:
                lib.pfs_free(h)
            return _ANALYSIS_ERRORS.get(worst, f"error {worst}")
        self._h = h
        # the global interface: each rank's interface rows, in rank order (so sorted)
        rstart = P.getOwnershipRange()[0]
        mine = (rows + rstart).astype(np.int64)
        counts = np.array(comm.allgather(len(rows)), dtype=np.int64)
        self._counts = counts
        self._offsets = np.concatenate([[0], np.cumsum(counts)])
        self._rank = comm.Get_rank()
        gamma_all = np.empty(int(counts.sum()), dtype=np.int64)
        comm.Allgatherv([mine, MPI.INT64_T], [gamma_all, counts, MPI.INT64_T])
        self._nG = len(gamma_all)
        # the off-diagonal block's entries (all on interface rows), as positions in S
        if ao is not None and len(oj):
            r_local = np.repeat(np.arange(n, dtype=np.int64), np.diff(oi))
            rpos, rok = _positions(gamma_all, r_local + rstart)
            cpos, cok = _positions(gamma_all, garray[oj].astype(np.int64))
            symmetric = rok and cok
            opos = rpos * self._nG + cpos
        else:
            symmetric = True
            opos = np.zeros(0, dtype=np.int64)
        if not comm.allreduce(symmetric, op=MPI.LAND):
            return "the coupling between the ranks is not structurally symmetric"
        # every rank's coupling positions in S, gathered once: only their values change
        self._onnz = len(oj)
        self._ocounts = np.array(comm.allgather(len(opos)), dtype=np.int64)
        self._allpos = np.empty(int(self._ocounts.sum()), dtype=np.int64)
        comm.Allgatherv([opos, MPI.INT64_T], [self._allpos, self._ocounts, MPI.INT64_T])
        self._S = np.zeros((self._nG, self._nG))
        self._g = np.zeros(self._nG)
        self._state = self._pattern_key(P, blocks)
        self.stats["analyses"] += 1
        self.stats["interface"] = self._nG
        self.stats["factor_entries"] = comm.allreduce(lib.pfs_factor_entries(h))
        amd, metis = ctypes.c_double(), ctypes.c_double()
        self.stats["ordering"] = _ORDERINGS.get(
            lib.pfs_ordering(h, ctypes.byref(amd), ctypes.byref(metis)), "other")
        self.stats["interior_entries"] = {"amd": amd.value, "metis": metis.value}
        return None

    def setUp(self, pc: PETSc.PC) -> None:
        _register(pc)
        _, P = pc.getOperators()
        blocks = self._blocks(P)
        if self._h is None or self._pattern_key(P, blocks) != self._state:
            with phase("schur-analysis"):
                error = self._analyze(P, blocks)
            if error is not None:
                self._state = None
                PETSc.Sys.syncPrint(f"SchurFactor ({pc.getOptionsPrefix() or ''}): the "
                                    f"analysis failed: {error}", comm=P.getComm())
                PETSc.Sys.syncFlush(comm=P.getComm())
                pc_set_failed_reason(pc, PC_FACTOR_OTHER)
                self._failed = True
                return
        lib = _lib()
        comm = P.getComm().tompi4py()
        ad, ao, _ = blocks
        minor = ctypes.c_int()
        ng = len(self._gamma)
        T = np.empty((ng, ng))
        with phase("schur-factor"):
            with seqaij_values(ad, int(self._ia[-1]), read=True) as a:
                status = lib.pfs_factor(self._h, _ptr(a), ctypes.byref(minor))
            if status == 0:
                status = lib.pfs_schur(self._h, _ptr(T))
            failed = comm.allreduce(1 if status else 0, op=MPI.MAX)
        if failed:
            pc_set_failed_reason(pc, PC_FACTOR_NUMERIC_ZEROPIVOT)
            self._failed = True
            return
        with phase("schur-interface-factor"):
            failed = self._interface_factor(comm, ao, T)
        if failed:
            pc_set_failed_reason(pc, PC_FACTOR_NUMERIC_ZEROPIVOT)
            self._failed = True
            return
        self._failed = False
        pc_set_failed_reason(pc, 0)   # PC_NOERROR: PETSc 3.18 keeps an earlier failure
        self.stats["factorizations"] += 1

    def _interface_factor(self, comm, ao, T) -> bool:
        """The global interface Schur complement from the ranks' parts T and the
        off-diagonal blocks' couplings, Cholesky-factored on every rank; True if it failed."""
        lib = _lib()
        S = self._S
        S.fill(0.0)
        # every rank's block of S, then the couplings between the blocks
        blocks = np.empty(int((self._counts ** 2).sum()))
        comm.Allgatherv([T.ravel(), MPI.DOUBLE], [blocks, self._counts ** 2, MPI.DOUBLE])
        at = 0
        for q, m in enumerate(self._counts):
            m = int(m)
            o = int(self._offsets[q])
            S[o:o + m, o:o + m] = blocks[at:at + m * m].reshape(m, m)
            at += m * m
        del blocks
        if ao is not None:
            with seqaij_values(ao, self._onnz, read=True) as v:
                vals = np.array(v, dtype=np.float64)
        else:
            vals = np.zeros(0)
        allval = np.empty(len(self._allpos))
        comm.Allgatherv([vals, MPI.DOUBLE], [allval, self._ocounts, MPI.DOUBLE])
        S.ravel()[self._allpos] += allval
        status = lib.pfs_dense_factor(self._nG, _ptr(S))
        return bool(comm.allreduce(1 if status else 0, op=MPI.MAX))

    # -- application ------------------------------------------------------------------
    def apply(self, pc: PETSc.PC, x: PETSc.Vec, y: PETSc.Vec) -> None:
        lib = _lib()
        if self._failed:
            y.set(np.nan)
            return
        b = x.getArray(readonly=True)
        ng = len(self._gamma)
        o = int(self._offsets[self._rank])
        g = self._g
        mine = np.empty(ng)
        with phase("schur-sweeps"):
            if lib.pfs_condense(self._h, _ptr(np.ascontiguousarray(b)), _ptr(mine)):
                raise PETSc.Error(76)
        with phase("schur-interface-solve"):
            comm = pc.getComm().tompi4py()
            comm.Allgatherv([mine, MPI.DOUBLE], [g, self._counts, MPI.DOUBLE])
            if lib.pfs_dense_solve(self._nG, _ptr(self._S), _ptr(g)):
                raise PETSc.Error(76)
        out = y.getArray()
        with phase("schur-sweeps"):
            if lib.pfs_expand(self._h, _ptr(np.ascontiguousarray(g[o:o + ng])), _ptr(out)):
                raise PETSc.Error(76)
        y.stateIncrease()   # written through the array: cached norms are stale
        self.stats["applies"] += 1

    def view(self, pc, viewer=None):
        s = self.stats
        PETSc.Sys.Print(f"  SchurFactor: interface {s['interface']} dofs, factor entries "
                        f"{s['factor_entries']:.3e} (all ranks; {s['ordering']} ordering on "
                        f"rank 0), {s['factorizations']} "
                        f"factorizations, {s['applies']} applications",
                        comm=pc.getComm())
