#!/usr/bin/env bash
# Idempotent set-up: Debian PETSc/petsc4py/mpi4py/OpenMPI (only when absent), a .venv made
# from the system Python with --system-site-packages, and pfpetsc installed editable with
# its test extras. On a ready machine it only checks a stamp (well under a second).
set -euo pipefail
cd "$(dirname "$0")/.."
SYS_PY=/usr/bin/python3
VENV=.venv
STAMP=$VENV/.pfpetsc-setup

have_system_petsc() {
    [ -x "$SYS_PY" ] && "$SYS_PY" -c "import petsc4py, mpi4py, numpy; petsc4py.init(); from petsc4py import PETSc" >/dev/null 2>&1 \
        && command -v mpirun >/dev/null 2>&1
}

NATIVE_SRC=pfpetsc/native/schur_cholmod.c
NATIVE_LIB=pfpetsc/native/libpfschur.so

if [ -f "$STAMP" ] && [ "$STAMP" -nt pyproject.toml ] && [ "$STAMP" -nt scripts/setup.sh ] \
    && [ "$STAMP" -nt "$NATIVE_SRC" ] && [ -f "$NATIVE_LIB" ] && have_system_petsc; then
    exit 0
fi

if ! have_system_petsc || ! "$SYS_PY" -c "import venv, ensurepip" >/dev/null 2>&1; then
    echo "setup: installing Debian's PETSc, petsc4py, mpi4py, OpenMPI (apt)"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -q
    $SUDO apt-get install -y -q --no-install-recommends \
        python3-petsc4py python3-mpi4py petsc-dev python3-venv python3-pip openmpi-bin
fi

# An optimized BLAS under MUMPS and CHOLMOD: Debian's PETSc links the generic libblas.so.3,
# which is the reference BLAS unless another provider is installed (measured: numeric
# Cholesky 2.2x faster with OpenBLAS, 64k dofs). Speed only, so a failure is a warning.
if ! readlink -f /usr/lib/x86_64-linux-gnu/libblas.so.3 /usr/lib/*/libblas.so.3 2>/dev/null | grep -qi -e openblas -e blis -e mkl; then
    echo "setup: installing OpenBLAS (apt) for the sparse direct solvers"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    if ! $SUDO apt-get install -y -q --no-install-recommends libopenblas0-pthread \
        && ! { $SUDO apt-get update -q && $SUDO apt-get install -y -q --no-install-recommends libopenblas0-pthread; }; then
        echo "setup: warning: OpenBLAS not installed; the direct solvers run on the reference BLAS (about 2x slower)" >&2
    fi
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "setup: creating $VENV from $SYS_PY (--system-site-packages)"
    "$SYS_PY" -m venv --system-site-packages "$VENV"
fi

# Keep numpy on the system numpy's major version: the system petsc4py is compiled against it
# (pip's numpy 2.x breaks Debian 12's petsc4py; Debian 13's is built on numpy 2).
NPMAJ=$("$SYS_PY" -c "import numpy; print(numpy.__version__.split('.')[0])")
echo "numpy>=${NPMAJ}.0,<$((NPMAJ + 1))" > "$VENV/constraints.txt"
echo "setup: installing pfpetsc (editable, with test extras; numpy ${NPMAJ}.x)"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check -c "$VENV/constraints.txt" -e ".[test]"
# The interface Schur-complement factor (pfpetsc/solvers/schur_factor.py, the 2-rank
# default u- and d-solve): a small C library on CHOLMOD and LAPACK, the libraries PETSc
# itself uses. Without it the 2-rank solves fall back to the factor on rank 0, so a failed
# build is a warning.
build_native() {
    gcc -O3 -fopenmp-simd -shared -fPIC -I/usr/include/suitesparse "$NATIVE_SRC" -lcholmod -llapack -lblas \
        -o "$NATIVE_LIB.tmp" && mv "$NATIVE_LIB.tmp" "$NATIVE_LIB"
}
if [ ! -f "$NATIVE_LIB" ] || [ "$NATIVE_SRC" -nt "$NATIVE_LIB" ]; then
    echo "setup: building $NATIVE_LIB (gcc, CHOLMOD, LAPACK)"
    if ! { command -v gcc >/dev/null 2>&1 && [ -f /usr/include/suitesparse/cholmod.h ]; }; then
        SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends gcc libsuitesparse-dev liblapack-dev \
            || echo "setup: warning: gcc or the SuiteSparse headers could not be installed" >&2
    fi
    build_native || echo "setup: warning: $NATIVE_LIB not built; 2-rank solves use the factor on rank 0 (slower)" >&2
fi
"$VENV/bin/python" -c "from petsc4py import PETSc; import numpy, gmsh, meshio, h5py; print('setup: PETSc', '.'.join(map(str, PETSc.Sys.getVersion())), 'numpy', numpy.__version__)"
touch "$STAMP"
