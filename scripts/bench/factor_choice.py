#!/usr/bin/env python
"""Sparse direct solvers on the u-operator of the same-problem plate (issue 15): numeric
factorization and triangular solve times of CHOLMOD, MUMPS (Cholesky and LU), UMFPACK,
SuperLU and PETSc's own Cholesky, on one matrix written by a pfpetsc run
(``-u_ksp_view_mat binary:A.bin``; the first matrix in the file is used).

    .venv/bin/pfpetsc run plate_100k.toml --out /tmp/x --force -q \\
        --set loading.max_strain=2e-4 -u_ksp_view_mat binary:/tmp/A100.bin
    OMP_NUM_THREADS=1 .venv/bin/python scripts/bench/factor_choice.py /tmp/A100.bin

Each time is the minimum of --reps (refactorization: the numeric phase alone, after the
symbolic one; solve: KSPSolve with preonly, one right-hand side). Each line also gives the
process's resident set (VmRSS) before the first factorization and after the solves, and
its high-water mark (VmHWM), in MiB: run one candidate per process (`--only NAME`) for the
memory of that factor alone (docs/solvers.md, the direct limit).
"""
import argparse
import time

from petsc4py import PETSc

CANDIDATES = {
    "cholmod": ("cholesky", "cholmod", {}),
    "cholmod-supernodal": ("cholesky", "cholmod", {"mat_cholmod_factor": "SUPERNODAL"}),
    "cholmod-simplicial": ("cholesky", "cholmod", {"mat_cholmod_factor": "SIMPLICIAL"}),
    "cholmod-nd": ("cholesky", "cholmod", {"pc_factor_mat_ordering_type": "nd"}),
    "cholmod-metis-only": ("cholesky", "cholmod", {"mat_cholmod_default_nesdis": "true"}),
    "mumps-cholesky": ("cholesky", "mumps", {}),
    "mumps-cholesky-metis": ("cholesky", "mumps", {"mat_mumps_icntl_7": 5}),
    "mumps-lu": ("lu", "mumps", {}),
    "umfpack": ("lu", "umfpack", {}),
    "superlu": ("lu", "superlu", {}),
    "petsc-nd": ("cholesky", "petsc", {"pc_factor_mat_ordering_type": "nd"}),
    # CHOLMOD's factor with pfpetsc's own triangular sweeps (on one rank: no interface)
    "schur-factor": ("python", None, {"pc_python_type": "pfpetsc.solvers.schur_factor.SchurFactor"}),
}


def memory_mib() -> dict:
    """VmRSS and VmHWM of this process in MiB (Linux; empty elsewhere)."""
    out = {}
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(("VmRSS", "VmHWM")):
                    k, v = line.split(":")
                    out[k] = int(v.split()[0]) / 1024
    except OSError:
        pass
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("matrix")
    ap.add_argument("--only", default=",".join(CANDIDATES))
    ap.add_argument("--reps", type=int, default=3)
    a, _ = ap.parse_known_args()
    A = PETSc.Mat().load(PETSc.Viewer().createBinary(a.matrix, "r"))
    n = A.getSize()[0]
    print(f"matrix: {n} rows, {int(A.getInfo()['nz_used'])} nonzeros")
    b = A.createVecLeft()
    b.setRandom()
    x = b.duplicate()
    opts = PETSc.Options()
    for name in a.only.split(","):
        pc_type, solver, extra = CANDIDATES[name]
        prefix = name.replace("-", "_") + "_"
        for k, v in extra.items():
            opts[(prefix if k.startswith("pc_") else "") + k] = v
        ksp = PETSc.KSP().create()
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(A)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType(pc_type)
        if solver is not None:
            pc.setFactorSolverType(solver)
        ksp.setFromOptions()
        before = memory_mib()
        t = time.perf_counter()
        ksp.setUp()
        first = time.perf_counter() - t
        num = []
        for _ in range(a.reps):
            A.shift(0.0)     # a new state of the same matrix: the numeric phase runs again
            A.assemble()
            t = time.perf_counter()
            pc.setUp()
            num.append(time.perf_counter() - t)
        sol = []
        for _ in range(3 * a.reps):
            t = time.perf_counter()
            ksp.solve(b, x)
            sol.append(time.perf_counter() - t)
        r = b.duplicate()
        A.mult(x, r)
        r.axpy(-1.0, b)
        print(f"{name:22s} symbolic+numeric {first:7.3f} s  numeric {min(num):7.3f} s  "
              f"solve {1e3 * min(sol):7.2f} ms  |r|/|b| {r.norm() / b.norm():.1e}", flush=True)
        after = memory_mib()
        if before and after:
            print(f"{'':22s} RSS {before['VmRSS']:.0f} -> {after['VmRSS']:.0f} MiB "
                  f"(+{after['VmRSS'] - before['VmRSS']:.0f}), HWM {after['VmHWM']:.0f} MiB, "
                  f"{1024 * (after['VmHWM'] - before['VmRSS']) / n:.2f} KiB per row above the "
                  f"matrix", flush=True)
        for k in extra:
            opts.delValue((prefix if k.startswith("pc_") else "") + k)
        ksp.destroy()


if __name__ == "__main__":
    main()
