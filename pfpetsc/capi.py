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
def _seqaij_array():
    lib = _libpetsc()
    fns = []
    for name in ("MatSeqAIJGetArray", "MatSeqAIJRestoreArray"):
        f = getattr(lib, name)
        f.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]
        f.restype = ctypes.c_int
        fns.append(f)
    return fns


@contextlib.contextmanager
def seqaij_values(A: PETSc.Mat, nnz: int):
    """The `nnz` values of an assembled SeqAIJ matrix, in its CSR order, as a writable
    numpy view for the duration of the block (MatSeqAIJGetArray). Leaving the block
    restores the array, which marks the matrix as changed for its preconditioners."""
    get, restore = _seqaij_array()
    ptr = ctypes.c_void_p()
    err = get(ctypes.c_void_p(A.handle), ctypes.byref(ptr))
    if err:
        raise PETSc.Error(err)
    try:
        yield np.ctypeslib.as_array((ctypes.c_double * nnz).from_address(ptr.value))
    finally:
        err = restore(ctypes.c_void_p(A.handle), ctypes.byref(ptr))
        if err:
            raise PETSc.Error(err)
