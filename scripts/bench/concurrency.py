#!/usr/bin/env python
"""Can two processes run the solver's own kernels at once as fast as one alone? The
machine side of issue 17's "2 ranks ≥ 1.7× faster": memory bandwidth and caches shared by
the cores, measured on the u-operator's kernels rather than on a synthetic stream.

    .venv/bin/pfpetsc run plate_1m.toml --out /tmp/x --force -q \\
        --set loading.max_strain=2e-4 -u_ksp_view_mat binary:/tmp/A1m.bin
    .venv/bin/python scripts/bench/concurrency.py /tmp/A1m.bin [--reps 20]

The driver starts the worker (this file with --worker) once alone and then twice at the
same time (``mpirun -n 2``, each rank on its own copy of the matrix through COMM_SELF: no
communication, only shared hardware). Each worker times, after a warm-up, MatMult
(sparse matrix-vector product: bandwidth-bound), a CHOLMOD numeric factorization and its
triangular solves (MatSolve: bandwidth- and latency-bound), pfpetsc's own triangular
sweeps on the same kind of factor (`sweeps`, schur_factor.py, where its library is built),
and a vector AXPY stream.
Reported: the time per call alone, with two at once (the slower worker), and their
ratio: 1.0 means the second core costs the first nothing, 2.0 that the two share one
core's worth of memory traffic. Each time is the median of --reps calls.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cli_runs  # noqa: E402


def worker(path: str, reps: int) -> dict:
    from petsc4py import PETSc
    A = PETSc.Mat().load(PETSc.Viewer().createBinary(path, "r", comm=PETSc.COMM_SELF))
    x, y = A.createVecs()
    x.setRandom()
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOperators(A)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("cholesky")
    pc.setFactorSolverType("cholmod")
    ksp.setUp()
    z = x.duplicate()
    # the default factor since 2026-12-18: CHOLMOD's, with pfpetsc's own sweeps
    from pfpetsc.solvers import schur_factor
    sweeps = None
    if schur_factor.available():
        sweeps = PETSc.PC().create(PETSc.COMM_SELF)
        sweeps.setType("python")
        sweeps.setPythonContext(schur_factor.SchurFactor())
        sweeps.setOperators(A)
        sweeps.setUp()

    def med(fn, n):
        fn()                                    # warm-up
        ts = []
        for _ in range(n):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        return statistics.median(ts)

    factor = [2.0]

    def refactor():
        # new values (exact powers of two, so A comes back bit for bit): PCSetUp refactors,
        # the numeric phase only (MatScale by 1 would be skipped)
        A.scale(factor[0])
        factor[0] = 1.0 / factor[0]
        pc.setUp()

    big = PETSc.Vec().createSeq(20_000_000, comm=PETSc.COMM_SELF)
    big.set(1.0)
    big2 = big.duplicate()
    big2.set(2.0)
    out = {"rows": A.getSize()[0], "nonzeros": int(A.getInfo()["nz_used"]),
           "matmult_s": med(lambda: A.mult(x, y), reps * 5),
           "matsolve_s": med(lambda: pc.apply(x, z), reps),
           "factor_s": med(refactor, max(3, reps // 4)),
           "axpy_20M_s": med(lambda: big.axpy(1.5, big2), reps)}
    if sweeps is not None:
        out["sweeps_s"] = med(lambda: sweeps.apply(x, z), reps)
    return out


def launch(path: str, reps: int, n: int) -> list:
    env = cli_runs.run_env()
    cmd = ["mpirun", "-n", str(n), "--bind-to", "core", sys.executable,
           os.path.abspath(__file__), "--worker", path, "--reps", str(reps)]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"worker failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return [json.loads(ln) for ln in p.stdout.splitlines() if ln.startswith("{")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("matrix")
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if not os.path.exists(a.matrix):
        print(f"concurrency: {a.matrix}: no such file", file=sys.stderr)
        return 2
    if a.reps < 1:
        print(f"concurrency: --reps {a.reps}: allowed an integer >= 1", file=sys.stderr)
        return 2
    if a.worker:
        out = worker(a.matrix, a.reps)
        # rank 0 prints every rank's line: two ranks writing to the same pipe at once merged
        # their lines now and then (a JSONDecodeError in CI, 2026-12-17)
        from mpi4py import MPI
        everyone = MPI.COMM_WORLD.gather(out, root=0)
        if MPI.COMM_WORLD.Get_rank() == 0:
            for r in everyone:
                print(json.dumps(r), flush=True)
        return 0
    alone = launch(a.matrix, a.reps, 1)[0]
    pair = launch(a.matrix, a.reps, 2)
    print(f"matrix {a.matrix}: {alone['rows']} rows, {alone['nonzeros']} nonzeros; "
          f"{time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores")
    print("| kernel | alone [ms] | two at once, slower [ms] | ratio |")
    print("|---|---|---|---|")
    for k in ("matmult_s", "matsolve_s", "sweeps_s", "factor_s", "axpy_20M_s"):
        if k not in alone:
            continue
        both = max(p[k] for p in pair)
        print(f"| {k[:-2]} | {alone[k] * 1e3:.4g} | {both * 1e3:.4g} | {both / alone[k]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
