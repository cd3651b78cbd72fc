#!/usr/bin/env python
"""The u-Jacobian and the damage Hessian of a scene assembled in place (the matrix's own
value arrays, `fem/scatter.py`) against the general path (setValuesLocalCSR), alternated
in one process per rank, on any number of ranks.

    python scripts/bench/assembly_paths.py SCENE [key=value ...] [--reps N]
    mpirun -n 2 python scripts/bench/assembly_paths.py SCENE ...

Each time is the median over --reps assemblies (zeroEntries, the operators' adds,
assemble), the slowest rank's, with a barrier before each. Both paths fill matrices of
the same pattern; the script checks that they are equal.
"""
from __future__ import annotations

import sys
import time

import numpy as np


def main(argv) -> int:
    reps = 20
    if "--reps" in argv:
        i = argv.index("--reps")
        reps = int(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    from mpi4py import MPI
    from pfpetsc.problem.simulation import Simulation
    from pfpetsc.scene import load_scene
    from pfpetsc.scene.params import Params
    comm = MPI.COMM_WORLD
    sim = Simulation(Params.from_scene(load_scene(argv[0], argv[1:] + ["output.fields=false"])))
    P, D = sim.disp, sim.dmg
    rng = np.random.default_rng(1 + comm.rank)
    P.d[:] = np.clip(P.d + rng.uniform(0.0, 0.5, size=len(P.d)), 0.0, 1.0)
    x = P.A.createVecRight()
    x.setArray(rng.normal(scale=1e-4, size=x.getLocalSize()))
    D._psi = rng.uniform(0.0, 1.0, size=len(D.cells))

    def u_jac(A):
        P.jacobian(x, A)

    def d_hess(A):
        D.hessian(D.x, A)

    rows = []
    for name, build, A0, scatter in (("u-Jacobian", u_jac, P.A, P.bulk.scatter),
                                     ("d-Hessian", d_hess, D.A, D.op.scatter)):
        build(A0)
        build(A0)                 # decided: in place from now on
        if scatter._mat_order(A0) is None:
            raise SystemExit(f"{name}: the in-place path does not apply")
        general = A0.duplicate()
        scatter._mat_orders[general.handle] = (general, None)
        times = {"in place": [], "setValuesLocalCSR": []}
        for _ in range(reps):
            for label, A in (("in place", A0), ("setValuesLocalCSR", general)):
                comm.Barrier()
                t = time.perf_counter()
                build(A)
                times[label].append(comm.allreduce(time.perf_counter() - t, op=MPI.MAX))
        general.axpy(-1.0, A0)
        diff = general.norm() / A0.norm()
        rows.append((name, *(1e3 * float(np.median(v)) for v in times.values()), diff))
    if comm.rank == 0:
        print(f"{comm.size} rank(s), {reps} assemblies each, median ms (slowest rank)")
        print(f"{'':12s} {'in place':>10s} {'setValuesLocalCSR':>18s}  relative difference")
        for name, a, b, diff in rows:
            print(f"{name:12s} {a:10.2f} {b:18.2f}  {diff:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
