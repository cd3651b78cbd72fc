"""Resident memory after each set-up stage of a scene, and after its first step.

    python scripts/bench/setup_memory.py SCENE [key=value ...] [--trace] [--trim] [--peaks]
    mpirun -n 2 python scripts/bench/setup_memory.py SCENE ...

On several ranks every rank prints its own lines, prefixed "[rank]" (some stages run on
rank 0 alone), and after the first step the ranks' resident sets and high-water marks with
their sums.

Wraps the set-up functions (mesh generation, splitting, distribution, spaces, the
operators, the solvers) and prints, after each, the process's resident set (VmRSS), its
high-water mark (VmHWM) and with --trace numpy's traced memory (current / peak,
tracemalloc). --trim returns freed heap memory to the system after each stage
(malloc_trim), which shows what a stage keeps rather than what the allocator retains.
--peaks wraps the methods of the operators and problems for the first step and prints,
per method, by how much the high-water mark rose while it ran (not counting the methods it
called): where the peak is reached (docs/rve.md, "The first step's peak").
PETSc's own allocations: add PETSC_OPTIONS="-malloc_view" (docs/rve.md).
"""
from __future__ import annotations

import ctypes
import sys
import time
import tracemalloc


def status_mib() -> dict:
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(("VmRSS", "VmHWM")):
                k, v = line.split(":")
                out[k] = int(v.split()[0]) / 1024
    return out


class Stages:
    def __init__(self, trim: bool, rank: int = 0, size: int = 1):
        self.prefix = f"[{rank}] " if size > 1 else ""
        self.t0 = time.perf_counter()
        self.last = status_mib()["VmRSS"]
        self.libc = ctypes.CDLL("libc.so.6") if trim else None

    def report(self, name: str) -> None:
        if self.libc is not None:
            self.libc.malloc_trim(0)
        r = status_mib()
        if tracemalloc.is_tracing():
            cur, peak = tracemalloc.get_traced_memory()
            name = f"{name} [numpy {cur / 2**20:.0f} / peak {peak / 2**20:.0f} MiB]"
        print(f"{self.prefix}{time.perf_counter() - self.t0:7.1f} s  {name:60s} RSS {r['VmRSS']:8.0f} MiB "
              f"({r['VmRSS'] - self.last:+7.0f})  HWM {r['VmHWM']:8.0f}", flush=True)
        self.last = r["VmRSS"]

    def wrap(self, module, name: str) -> None:
        f = getattr(module, name)

        def timed(*a, **k):
            out = f(*a, **k)
            self.report(f"{module.__name__.rsplit('.', 1)[-1]}.{name}")
            return out
        setattr(module, name, timed)


class Rises:
    """The rise of VmHWM inside each wrapped method, less its wrapped callees' rises."""

    def __init__(self):
        self.self_rise: dict = {}
        self.stack = []      # [hwm at entry, callees' rise]

    def wrap_class(self, cls) -> None:
        for name, f in list(vars(cls).items()):
            if name.startswith("__") or not callable(f) or isinstance(f, (staticmethod,
                                                                          classmethod)):
                continue
            setattr(cls, name, self._wrapped(f, f"{cls.__name__}.{name}"))

    def _wrapped(self, f, label):
        def w(*a, **k):
            self.stack.append([status_mib()["VmHWM"], 0.0])
            try:
                return f(*a, **k)
            finally:
                hwm0, inner = self.stack.pop()
                rise = status_mib()["VmHWM"] - hwm0
                self.self_rise[label] = self.self_rise.get(label, 0.0) + rise - inner
                if self.stack:
                    self.stack[-1][1] += rise
        return w

    def report(self) -> None:
        print("high-water mark rises in the first step (MiB, each method less its callees):")
        for label, r in sorted(self.self_rise.items(), key=lambda kv: -kv[1]):
            if r >= 0.5:
                print(f"  {label:50s} {r:8.0f}")


def main(argv) -> int:
    flags = {a for a in argv if a.startswith("--")}
    args = [a for a in argv if not a.startswith("--")]
    if not args or flags - {"--trace", "--trim", "--peaks"}:
        print(__doc__, file=sys.stderr)
        return 2
    if "--trace" in flags:
        tracemalloc.start()
    import pfpetsc.mesh.build as build
    import pfpetsc.problem.displacement as disp
    import pfpetsc.problem.simulation as simm
    from pfpetsc.scene import load_scene
    from pfpetsc.scene.params import Params
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    st = Stages("--trim" in flags, comm.rank, comm.size)
    for name in ("generate", "split_interfaces", "renumber_split_mesh", "identify",
                 "distribute"):
        st.wrap(build, name)
    for name in ("make_spaces", "material_arrays", "BulkOperator", "interface_law",
                 "NewtonSolver"):
        st.wrap(disp, name)
    for name in ("DisplacementProblem", "DamageProblem", "EnergyLedger"):
        st.wrap(simm, name)
    params = Params.from_scene(load_scene(args[0], args[1:]))
    st.report("start")
    sim = simm.Simulation(params)
    st.report("Simulation")
    rises = None
    if "--peaks" in flags:
        import pfpetsc.fem.assembly as asm
        import pfpetsc.fem.damage_ops as dops
        import pfpetsc.fem.scatter as scatter
        import pfpetsc.problem.damage as dmg
        rises = Rises()
        for cls in (disp.DisplacementProblem, dmg.DamageProblem, asm.BulkOperator,
                    asm.CohesiveOperator, dops.DamageOperator, scatter.ElementScatter):
            rises.wrap_class(cls)
    sim.disp.set_load(params.loading.initial_step)
    stats = sim.stag.solve()
    st.report(f"first step ({stats.staggered} staggered, {stats.newton} Newton)")
    if rises is not None:
        rises.report()
    if comm.size > 1:
        mem = comm.gather(status_mib(), root=0)
        if comm.rank == 0:
            for key in ("VmRSS", "VmHWM"):
                each = " / ".join(f"{m[key]:.0f}" for m in mem)
                print(f"{key} per rank {each} MiB, sum {sum(m[key] for m in mem):.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
