"""PETSc C functions that petsc4py 3.18 does not wrap, called through ctypes on the
libpetsc that petsc4py itself loaded (so on the same objects and options database)."""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools

import numpy as np
from petsc4py import PETSc


@functools.lru_cache(maxsize=None)
def _libpetsc() -> ctypes.CDLL:
    # the very library petsc4py is linked to: a second copy would have its own state
    with open("/proc/self/maps") as maps:
        for line in maps:
            path = line.split()[-1]
            name = path.rsplit("/", 1)[-1]
            if name.startswith("libpetsc") and ".so" in name:
                return ctypes.CDLL(path)
    found = ctypes.util.find_library("petsc_real") or ctypes.util.find_library("petsc")
    if found is None:
        raise RuntimeError("libpetsc not found among the loaded libraries")
    return ctypes.CDLL(found)


_INT = {4: ctypes.c_int32, 8: ctypes.c_int64}[PETSc.IntType(0).itemsize]


@functools.lru_cache(maxsize=None)
def _snes_set_lag_preconditioner():
    f = _libpetsc().SNESSetLagPreconditioner
    f.argtypes = [ctypes.c_void_p, _INT]
    f.restype = ctypes.c_int
    return f


def snes_set_lag_preconditioner(snes: PETSc.SNES, lag: int) -> None:
    """SNESSetLagPreconditioner: -2 rebuilds the preconditioner at the next Jacobian and
    then keeps it (lag -1), -1 keeps it, 1 rebuilds at every Jacobian (PETSc's default).
    SNES applies it right after the user's Jacobian callback, which may set it."""
    err = _snes_set_lag_preconditioner()(ctypes.c_void_p(snes.handle), _INT(lag))
    if err:
        raise PETSc.Error(err)


@functools.lru_cache(maxsize=None)
def _seqaij_array(read: bool = False):
    lib = _libpetsc()
    fns = []
    names = ("MatSeqAIJGetArrayRead", "MatSeqAIJRestoreArrayRead") if read else \
        ("MatSeqAIJGetArray", "MatSeqAIJRestoreArray")
    for name in names:
        f = getattr(lib, name)
        f.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]
        f.restype = ctypes.c_int
        fns.append(f)
    return fns


@contextlib.contextmanager
def seqaij_values(A: PETSc.Mat | int, nnz: int, read: bool = False):
    """The `nnz` values of an assembled SeqAIJ matrix (a Mat or a handle: a block of an
    MPIAIJ one, `mpiaij_blocks`), in its CSR order, as a writable numpy view for the
    duration of the block (MatSeqAIJGetArray). Leaving the block restores the array, which
    marks the matrix as changed for its preconditioners; with `read`, a view not to be
    written (MatSeqAIJGetArrayRead), which leaves the matrix's state as it was."""
    get, restore = _seqaij_array(read)
    ptr = ctypes.c_void_p()
    handle = A if isinstance(A, int) else A.handle
    err = get(ctypes.c_void_p(handle), ctypes.byref(ptr))
    if err:
        raise PETSc.Error(err)
    try:
        yield np.ctypeslib.as_array((ctypes.c_double * nnz).from_address(ptr.value))
    finally:
        err = restore(ctypes.c_void_p(handle), ctypes.byref(ptr))
        if err:
            raise PETSc.Error(err)


def _check(err: int) -> None:
    if err:
        raise PETSc.Error(err)


@functools.lru_cache(maxsize=None)
def _fn(name: str, *argtypes):
    f = getattr(_libpetsc(), name)
    f.argtypes = list(argtypes)
    f.restype = ctypes.c_int
    return f


_P = ctypes.c_void_p
_PP = ctypes.POINTER(ctypes.c_void_p)


def mpiaij_blocks(A: PETSc.Mat) -> tuple[int, int, np.ndarray]:
    """MatMPIAIJGetSeqAIJ: the handles of an MPIAIJ matrix's diagonal and off-diagonal
    SeqAIJ blocks (owned by A, valid while its nonzero pattern stays: `nonzero_state`)
    and a copy of the global column of each of the off-diagonal block's columns."""
    ad, ao, cmap = _P(), _P(), _P()
    _check(_fn("MatMPIAIJGetSeqAIJ", _P, _PP, _PP, _PP)(
        _P(A.handle), ctypes.byref(ad), ctypes.byref(ao), ctypes.byref(cmap)))
    m, n = _INT(), _INT()
    _check(_fn("MatGetSize", _P, ctypes.POINTER(_INT), ctypes.POINTER(_INT))(
        ao, ctypes.byref(m), ctypes.byref(n)))
    garray = np.zeros(0, dtype=PETSc.IntType)
    if n.value and cmap.value:
        garray = np.ctypeslib.as_array((_INT * n.value).from_address(cmap.value)).copy()
    return ad.value, ao.value, garray


def seqaij_row_ij(handle: int) -> tuple[np.ndarray, np.ndarray]:
    """Copies of a SeqAIJ matrix's row pointers and column indices (MatGetRowIJ, no
    shift, rows not compressed into inodes)."""
    n, ia, ja, done = _INT(), _P(), _P(), ctypes.c_int()
    args = (_P(handle), _INT(0), ctypes.c_int(0), ctypes.c_int(0), ctypes.byref(n),
            ctypes.byref(ia), ctypes.byref(ja), ctypes.byref(done))
    types = (_P, _INT, ctypes.c_int, ctypes.c_int, ctypes.POINTER(_INT), _PP, _PP,
             ctypes.POINTER(ctypes.c_int))
    _check(_fn("MatGetRowIJ", *types)(*args))
    if not done.value:
        raise PETSc.Error(56)   # PETSC_ERR_SUP: no row structure to give
    try:
        ai = np.ctypeslib.as_array((_INT * (n.value + 1)).from_address(ia.value)).copy()
        nnz = int(ai[-1])
        aj = (np.ctypeslib.as_array((_INT * nnz).from_address(ja.value)).copy() if nnz
              else np.zeros(0, dtype=PETSc.IntType))
    finally:
        _check(_fn("MatRestoreRowIJ", *types)(*args))
    return ai, aj


def nonzero_state(A: PETSc.Mat) -> int:
    """MatGetNonzeroState: changes whenever the matrix's nonzero pattern changes."""
    state = ctypes.c_int64()
    _check(_fn("MatGetNonzeroState", _P, ctypes.POINTER(ctypes.c_int64))(
        _P(A.handle), ctypes.byref(state)))
    return state.value


def pc_set_failed_reason(pc: PETSc.PC, reason: int) -> None:
    """PCSetFailedReason (for a Python preconditioner whose set-up failed: KSP then stops
    with DIVERGED_PCSETUP_FAILED)."""
    _check(_fn("PCSetFailedReason", _P, ctypes.c_int)(_P(pc.handle), ctypes.c_int(reason)))


def release_free_memory() -> None:
    """Give the heap's free pages back to the system (glibc's malloc_trim; nothing
    elsewhere). After a set-up that frees large temporaries between allocations that
    stay, glibc keeps the freed pages resident: 0.9 GiB after the first weighted product
    of an 875k-cell plate (ElementScatter.add_weighted, docs/solvers.md)."""
    try:
        trim = ctypes.CDLL(None).malloc_trim
    except (AttributeError, OSError):
        return
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    trim(0)
