#!/usr/bin/env python
"""Benchmark of the displacement sub-problem (assembly, residual, u-solve, linear solvers).

Two parts (docs/benchmarks.md, section "Displacement sub-problem", has the results):

``--part assembly`` (the default)
    On one quarter-cell mesh of the built-in ``single-fiber`` scene (by default the
    paper's: h_fine 0.00045, h_coarse 0.005) and for each energy split: one Jacobian
    assembly (zeroEntries, bulk, cohesive, MatAssembly, and the whole
    ``DisplacementProblem.jacobian`` call), one residual assembly (bulk, cohesive, whole
    ``residual`` call) and one u-solve at an average strain of 0.5 % from a zero initial
    guess with the code's default solver; the median of ``--reps`` repetitions, and the
    throughput in cells/s per core (global cells / time / ranks).

``--part solvers``
    On quarter meshes of growing size (``--sizes``, h_fine:h_coarse pairs) and for each
    linear solver (``--solvers``): the time of one u-solve (SNES, zero initial guess,
    strain 0.5 %) with its Newton and Krylov iteration counts, the PCSetUp / KSPSolve time
    inside it, and a check that it converged (SNES reason > 0) to the MUMPS solution
    (relative 2-norm difference < 1e-6). Measured on the intact interface and on a
    broken one (points at polar angle < 40 degrees broken: those are held only by
    frictionless contact, or not at all where they open).

Every timing is time.perf_counter on rank 0 between two barriers; the PETSc event times
(PCSetUp, KSPSolve) are the maximum over ranks. Run under ``mpirun -n 2`` for 2 ranks.
Extra arguments starting with ``-`` that this script does not know are passed to PETSc
(e.g. ``-log_view``); ``--petsc "-u_ksp_monitor ..."`` also works.

Examples::

    python scripts/bench/u_problem.py --csv /tmp/bench/assembly_np1.csv
    mpirun -n 2 python scripts/bench/u_problem.py --csv /tmp/bench/assembly_np2.csv
    python scripts/bench/u_problem.py --part solvers --csv /tmp/bench/solvers_np1.csv
    mpirun -n 2 python scripts/bench/u_problem.py --part solvers --sizes 0.0001:0.001 \\
        --solvers mumps,cg-gamg --reps 2
"""
from __future__ import annotations

import argparse
import csv
import os
import shlex
import statistics
import sys
import time

SPLITS = ("none", "spectral", "voldev", "hybrid")
STRAIN = 0.005  # average strain eps_x of the timed u-solves
WARM_STEP = 2e-4  # --start warm: strain increment from the previous solution
CRACK_ANGLE = 65.0  # state "cracked": debond up to this polar angle (degrees), then a crack

# Linear solvers of the study: PETSc options under the u_ prefix. The Newton options
# (snes_*) are the code's defaults (pfpetsc/solvers/newton.py), set by NewtonSolver.
_GAMG = {"pc_type": "gamg", "pc_gamg_threshold": 0.01, "mg_levels_ksp_max_it": 2}
SOLVERS = {
    "mumps": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"},
    "cg-gamg": {"ksp_type": "cg", "ksp_rtol": 1e-10, **_GAMG},
    "cg-hypre": {"ksp_type": "cg", "ksp_rtol": 1e-10, "pc_type": "hypre",
                 "pc_hypre_type": "boomeramg"},
    "gmres-gamg": {"ksp_type": "gmres", "ksp_rtol": 1e-10, **_GAMG},
    # extras (not in the default list)
    "mumps-cholesky": {"ksp_type": "preonly", "pc_type": "cholesky",
                       "pc_factor_mat_solver_type": "mumps"},
    "cg-gamg-reuse": {"ksp_type": "cg", "ksp_rtol": 1e-10, **_GAMG,
                      "pc_gamg_reuse_interpolation": True},
    # CG + GAMG with a looser linear tolerance (Newton converges in 2 steps anyway; with
    # -snes_ksp_ew it takes 6 steps, each with a PC set-up, and is slower)
    "cg-gamg-rtol6": {"ksp_type": "cg", "ksp_rtol": 1e-6, **_GAMG},
    # CG + GAMG without dropping weak graph edges (cheaper set-up and V-cycle here)
    "cg-gamg-t0": {"ksp_type": "cg", "ksp_rtol": 1e-10, **_GAMG, "pc_gamg_threshold": 0.0},
    # ... with a safer Chebyshev upper eigenvalue bound (1.5 x the estimate instead of
    # 1.1): without it CG stops with DIVERGED_INDEFINITE_PC on the cracked state
    "cg-gamg-cheb": {"ksp_type": "cg", "ksp_rtol": 1e-10, **_GAMG,
                     "mg_levels_ksp_chebyshev_esteig": "0,0.1,0,1.5"},
    "cg-gamg-t0-cheb": {"ksp_type": "cg", "ksp_rtol": 1e-10, **_GAMG, "pc_gamg_threshold": 0.0,
                        "mg_levels_ksp_chebyshev_esteig": "0,0.1,0,1.5"},
    # BoomerAMG with the usual settings for 2D elasticity (HMIS, ext+i, truncated P)
    "cg-hypre-tuned": {"ksp_type": "cg", "ksp_rtol": 1e-10, "pc_type": "hypre",
                       "pc_hypre_type": "boomeramg", "pc_hypre_boomeramg_coarsen_type": "HMIS",
                       "pc_hypre_boomeramg_interp_type": "ext+i",
                       "pc_hypre_boomeramg_P_max": 4,
                       "pc_hypre_boomeramg_strong_threshold": 0.5},
    # (BoomerAMG's nodal coarsening needs a matrix block size 2; the u-matrix has block
    # size 1, constrained dofs being removed, and hypre 2.26 segfaults: not listed.)
    "cg-jacobi": {"ksp_type": "cg", "ksp_rtol": 1e-10, "pc_type": "jacobi", "ksp_max_it": 100000},
    "superlu_dist": {"ksp_type": "preonly", "pc_type": "lu",
                     "pc_factor_mat_solver_type": "superlu_dist"},
}
DEFAULT_SOLVERS = "mumps,cg-gamg,cg-hypre,gmres-gamg"
DEFAULT_SIZES = "0.0009:0.005,0.00045:0.005,0.0002:0.002,0.0001:0.001"


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--part", choices=("assembly", "solvers", "all"), default="assembly")
    p.add_argument("--h-fine", type=float, default=0.00045, help="assembly mesh h_fine (0.00045)")
    p.add_argument("--h-coarse", type=float, default=0.005, help="assembly mesh h_coarse (0.005)")
    p.add_argument("--splits", nargs="+", default=list(SPLITS), choices=SPLITS,
                   help="energy splits of the assembly part (all four)")
    p.add_argument("--reps", type=int, default=None,
                   help="repetitions per measurement (assembly: 7 (+1 warm-up), solvers: 3)")
    p.add_argument("--sizes", default=DEFAULT_SIZES,
                   help=f"solver part: comma-separated h_fine:h_coarse pairs ({DEFAULT_SIZES})")
    p.add_argument("--solvers", default=DEFAULT_SOLVERS,
                   help=f"solver part: comma-separated names among {', '.join(SOLVERS)} "
                        f"(default {DEFAULT_SOLVERS}); mumps first is the reference")
    p.add_argument("--states", default="intact,broken",
                   help="solver part: states among intact, broken (interface points at "
                        "polar angle < --broken-angle broken), debonded (every point broken), "
                        "cracked (debond up to 65 degrees kinked into a matrix crack "
                        "along y up to the top edge, d = 1 on it)")
    p.add_argument("--start", choices=("zero", "warm"), default="zero",
                   help="solver part: initial guess of the timed solve: zero, or the solution "
                        "at the previous load step (strain 0.5 %% - 2e-4, the scene's "
                        "initial_step), as in a run")
    p.add_argument("--broken-angle", type=float, default=40.0,
                   help="broken state: points at polar angle below this (degrees) are broken")
    p.add_argument("--split", default="spectral", choices=SPLITS, help="solver part split")
    p.add_argument("--time-limit", type=float, default=60.0,
                   help="solver part: a solver whose first solve takes longer than this (s) "
                        "is not repeated, and skipped on the next sizes (60)")
    p.add_argument("--csv", default=None, help="write the results to this CSV file")
    p.add_argument("--petsc", default="", help="extra PETSc options, one quoted string")
    args, rest = p.parse_known_args(argv)
    bad = [a for a in rest if a.startswith("--")]
    if bad:
        p.error(f"unknown arguments: {' '.join(bad)}")
    args.petsc_args = rest + shlex.split(args.petsc)  # single-dash options go to PETSc
    return args


ARGS = parse_args(sys.argv[1:])

import petsc4py  # noqa: E402

petsc4py.init([sys.argv[0]] + ARGS.petsc_args)
import numpy as np  # noqa: E402
from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

from pfpetsc.mesh.build import build_mesh, mesh_summary  # noqa: E402
from pfpetsc.problem.displacement import DisplacementProblem  # noqa: E402
from pfpetsc.problem.simulation import cell_setup  # noqa: E402
from pfpetsc.scene import load_scene  # noqa: E402
from pfpetsc.scene.params import Params  # noqa: E402
from pfpetsc.solvers import newton  # noqa: E402
from pfpetsc.solvers.newton import NewtonSolver  # noqa: E402
from pfpetsc.solvers.petsc_opts import SolverError  # noqa: E402

COMM = PETSc.COMM_WORLD
MCOMM = COMM.tompi4py()
RANK = COMM.getRank()
NRANKS = COMM.getSize()
PETSc.Log.begin()


def say(*a):
    if RANK == 0:
        print(*a, flush=True)


def timed(fn):
    """Run fn between two barriers; wall time on rank 0 (the slowest rank sets it)."""
    MCOMM.Barrier()
    t0 = time.perf_counter()
    out = fn()
    MCOMM.Barrier()
    return time.perf_counter() - t0, out


def event_time(name: str) -> float:
    """Cumulated time of a PETSc event on this rank (all stages)."""
    return PETSc.Log.Event(name).getPerfInfo()["time"]


def max_over_ranks(x: float) -> float:
    return MCOMM.allreduce(x, op=MPI.MAX)


def scene_for(h_fine, h_coarse, split):
    return Params.from_scene(load_scene("single-fiber", [f"mesh.h_fine={h_fine}",
                                                         f"mesh.h_coarse={h_coarse}",
                                                         f"model.split={split}"]))


def mesh_for(p):
    return build_mesh(p.geometry, p.mesh, COMM)


def problem_for(lm, p):
    """The scene's displacement problem (its cell constraints and loading)."""
    _, loading, sets = cell_setup(lm, p)
    P = DisplacementProblem(lm, p, sets, loading)
    P.params = p
    return P


def load_delta(P) -> float:
    """The load giving the average strain STRAIN (the load is the strain eps_xx)."""
    return STRAIN


def mesh_counts(lm, P) -> dict:
    s = mesh_summary(lm)
    return {"triangles": sum(s["cells"].values()), "cohesive": s["cohesive_cells"],
            "vertices": s["vertices"], "dofs": P.V.global_size}


# u_ options given on the command line: re-applied after every clear, so they win.
CMDLINE_U = {k: v for k, v in PETSc.Options().getAll().items() if k.startswith("u_")}


def clear_u_options():
    """Drop every u_ option (NewtonSolver leaves its defaults in the database), then put
    back those of the command line."""
    opts = PETSc.Options()
    for k in list(opts.getAll().keys()):
        if k.startswith("u_"):
            opts.delValue("-" + k)
    for k, v in CMDLINE_U.items():
        opts[k] = v


def fresh_solver(P, solver_opts: dict | None):
    """Replace P's NewtonSolver by one built with `solver_opts` (None: the code's defaults)."""
    old = getattr(P, "solver", None)
    if old is not None:
        old.snes.destroy()
    clear_u_options()
    opts = PETSc.Options()
    for k, v in (solver_opts or {}).items():
        if "u_" + k not in CMDLINE_U:  # the command line wins (e.g. -u_ksp_rtol)
            opts["u_" + k] = v
    # the code's scale-aware tolerances (P has force_scale), as DisplacementProblem builds it
    P.solver = NewtonSolver(P.comm, P, P.A, prefix="u_", near_null=P._rigid_modes())
    P.solver.snes.setConvergenceHistory(reset=True)  # Krylov iterations per Newton step
    return P.solver


def write_csv(path, rows):
    if RANK != 0 or not path or not rows:
        return
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    say(f"wrote {path}")


def default_solver(n: int) -> str:
    o = newton.default_options(n, 0.0, NRANKS)
    return " ".join(f"{k}={o[k]}" for k in ("ksp_type", "pc_type", "pc_factor_mat_solver_type",
                                             "pc_gamg_threshold") if k in o)


def header_info():
    import pfpetsc
    root = os.path.dirname(pfpetsc.__file__)
    stamps = ", ".join(
        f"{f} {time.strftime('%H:%M:%S', time.localtime(os.path.getmtime(os.path.join(root, f))))}"
        for f in ("problem/displacement.py", "fem/assembly.py", "physics/interface.py",
                  "solvers/newton.py") if os.path.exists(os.path.join(root, f)))
    say(f"# pfpetsc u-problem benchmark: {NRANKS} rank(s), PETSc "
        f"{'.'.join(map(str, PETSc.Sys.getVersion()))}, numpy {np.__version__}, "
        f"direct limit {newton.direct_limit(NRANKS)} dofs, load average {os.getloadavg()[0]:.2f}, "
        f"{time.strftime('%Y-%m-%d %H:%M')}")
    say(f"# pfpetsc sources (mtime): {stamps}")


# --------------------------------------------------------------------------------------
# part 1: assembly, residual, solve per split
# --------------------------------------------------------------------------------------
def bench_assembly(args) -> list:
    reps = args.reps or 7
    t, lm = timed(lambda: mesh_for(scene_for(args.h_fine, args.h_coarse, args.splits[0])))
    say(f"mesh h_fine {args.h_fine} h_coarse {args.h_coarse}: built in {t:.1f} s")
    rows = []
    table = []
    counts = None
    for split in args.splits:
        sc = scene_for(args.h_fine, args.h_coarse, split)
        clear_u_options()
        P = problem_for(lm, sc)
        if counts is None:
            counts = mesh_counts(lm, P)
            say(f"  triangles {counts['triangles']}, cohesive cells {counts['cohesive']}, "
                f"vertices {counts['vertices']}, free displacement dofs {counts['dofs']} "
                f"(default solver: {default_solver(counts['dofs'])})")
        ntri, ncoh = counts["triangles"], counts["cohesive"]
        delta = load_delta(P)
        x, A = P.x, P.A
        f = x.duplicate()
        times: dict = {}

        def rec(name, dt):
            times.setdefault(name, []).append(dt)

        # u-solve from zero (first call = cold: symbolic factorisation, allocation)
        solve_info = {}
        for r in range(reps + 1):
            x.zeroEntries()
            reset_contact(P)
            P.set_load(delta)
            dt, _ = timed(P.solve)
            if r == 0:
                times["solve_cold"] = [dt]
            else:
                rec("solve", dt)
            solve_info = dict(P.solver.last)
        # assembly at the solved state
        P.set_load(delta)
        P._to_local(x)
        u, d, br = P.u, P.d, P.broken
        cl = getattr(P, "closed", None)  # contact branch (pfpetsc >= the active-set version)
        cargs = (br,) if cl is None else (br, cl)
        B, C = P.bulk, P.coh
        for r in range(reps + 1):
            ops = [
                ("jac_zero", lambda: A.zeroEntries()),
                # as in a Newton step: the residual at this point has just run, so the
                # Jacobian reuses its stress and tangent
                ("jac_bulk", lambda: B.add_jacobian(A, u, d)),
                ("jac_coh", lambda: C.add_jacobian(A, u, d, *cargs)),
                ("jac_matassembly", lambda: A.assemble()),
                ("jac_total", lambda: P.jacobian(x, A)),
                ("bulk_kernel", lambda: B.response(u, d, energies=False)),
                # a residual comes at a new point: without the kept stress and tangent
                ("res_bulk", lambda: (forget(B), B.residual(u, d))),
                ("res_coh", lambda: C.residual(u, d, *cargs)),
                ("res_total", lambda: (forget(B), P.residual(x, f))),
            ]
            for name, fn in ops:
                dt, out = timed(fn)
                if r > 0:  # first pass: warm-up
                    rec(name, dt)
            # bulk Jacobian pieces: element matrices and their CSR scatter
            _, (_, Cm, _, _) = B.response(u, d, energies=False)
            dt, K = timed(lambda: B.element_matrices(Cm))
            if r > 0:
                rec("bulk_Ke", dt)
            A.zeroEntries()
            dt, _ = timed(lambda: B.scatter.add(A, K))
            if r > 0:
                rec("bulk_setvalues", dt)
            A.assemble()
        med = {k: statistics.median(v) for k, v in times.items()}
        cells = {"jac_bulk": ntri, "bulk_kernel": ntri, "bulk_Ke": ntri, "bulk_setvalues": ntri,
                 "res_bulk": ntri, "jac_coh": ncoh, "res_coh": ncoh}
        for k, v in times.items():
            n = cells.get(k, ntri + ncoh)
            rows.append({"split": split, "op": k, "median_s": med[k], "min_s": min(v),
                         "max_s": max(v), "reps": len(v), "cells": n,
                         "cells_per_s_per_core": n / med[k] / NRANKS if med[k] > 0 else "",
                         "ranks": NRANKS, "h_fine": args.h_fine, "h_coarse": args.h_coarse,
                         "triangles": ntri, "cohesive": ncoh, "dofs": counts["dofs"],
                         "newton": solve_info.get("newton", "") if k.startswith("solve") else "",
                         "linear": solve_info.get("linear", "") if k.startswith("solve") else "",
                         "reason": solve_info.get("reason", "") if k.startswith("solve") else ""})
        table.append((split, med, solve_info))
        P.solver.snes.destroy()
        P = None
    ntot = counts["triangles"] + counts["cohesive"]
    say("")
    say(f"median of {reps} (ms; throughput in 1e6 cells/s per core, {NRANKS} rank(s)); "
        f"solve: strain {STRAIN:.1%} from zero")
    cols = ["jac_bulk", "jac_coh", "jac_matassembly", "jac_total", "res_bulk", "res_coh",
            "res_total", "solve", "solve_cold"]
    say(f"{'split':9s}" + "".join(f"{c:>16s}" for c in cols) + f"{'Mcell/s jac':>12s}"
        + f"{'Mcell/s res':>12s}" + f"{'newton':>7s}")
    for split, med, info in table:
        say(f"{split:9s}" + "".join(f"{1e3 * med[c]:16.2f}" for c in cols)
            + f"{ntot / med['jac_total'] / NRANKS / 1e6:12.2f}"
            + f"{ntot / med['res_total'] / NRANKS / 1e6:12.2f}" + f"{info.get('newton', 0):7d}")
    say("bulk Jacobian pieces (ms): " + "; ".join(
        f"{s}: kernel {1e3 * m['bulk_kernel']:.2f}, B^T C B {1e3 * m['bulk_Ke']:.2f}, "
        f"CSR scatter {1e3 * m['bulk_setvalues']:.2f}, zeroEntries {1e3 * m['jac_zero']:.2f}"
        for s, m, _ in table))
    return rows


def forget(bulk) -> None:
    """Drop the stress and tangent the bulk operator keeps from its last evaluation."""
    bulk._last = None


# --------------------------------------------------------------------------------------
# part 2: linear solvers on growing meshes
# --------------------------------------------------------------------------------------
def reset_contact(P) -> None:
    """Zero start: every interface point back on the open branch of the contact active set
    (DisplacementProblem.solve iterates that set over SNES solves; the set is kept between
    solves, so without this a repetition would start from the previous converged set)."""
    if getattr(P, "closed", None) is not None:
        P.closed[:] = False


def per_step(its) -> str:
    """Krylov iterations per Newton step, '+' within a SNES solve, ' | ' between the
    contact passes (each SNES solve logs a 0 for its initial residual)."""
    passes = []
    for i in np.asarray(its, dtype=int):
        if i == 0:
            passes.append([])
        elif passes:
            passes[-1].append(str(i))
    return " | ".join("+".join(p) if p else "0" for p in passes)


def set_state(P, state: str, angle_deg: float) -> int:
    P.broken[:] = False
    if P.d is not None:
        P.d[:] = 0.0
    c = np.array(P.lm.fibers[0][:2]) if len(P.lm.fibers) else np.zeros(2)
    R = float(P.lm.fibers[0][2]) if len(P.lm.fibers) else 0.0
    rel = P.coh.points - c  # (nc, 2 points, 2)
    ang = np.degrees(np.arctan2(rel[..., 1], rel[..., 0]))
    if state == "cracked":
        # the end of the paper's scenario: debond up to CRACK_ANGLE, kinked into a matrix
        # crack running along y (perpendicular to the load) from there to the top edge;
        # AT2 profile d = exp(-distance / l). The loaded part of the cell is then held by
        # contact with the fiber and by the residual stiffness k only.
        P.broken[:] = ang < CRACK_ANGLE
        a = np.radians(CRACK_ANGLE)
        xc, y0 = c[0] + R * np.cos(a), c[1] + R * np.sin(a)
        ell = P.params.materials["matrix"].l
        m = P.D.vertex_mask
        x = P.lm.coords[m]
        dist = np.hypot(x[:, 0] - xc, np.minimum(x[:, 1] - y0, 0.0))
        P.d[P.D.vdof[m, 0]] = np.exp(-dist / ell)
    elif state == "debonded":  # every point broken: the fiber is held by the symmetry edges
        P.broken[:] = True   # and by contact only
    elif state == "broken":
        P.broken[:] = ang < angle_deg
    return MCOMM.allreduce(int(P.broken.sum()))


def bench_solvers(args) -> list:
    reps = args.reps or 3
    sizes = [tuple(float(v) for v in s.split(":")) for s in args.sizes.split(",") if s]
    names = [s for s in args.solvers.split(",") if s]
    for n in names:
        if n not in SOLVERS:
            raise SystemExit(f"unknown solver {n!r}; known: {', '.join(SOLVERS)}")
    states = [s for s in args.states.split(",") if s]
    for s in states:
        if s not in ("intact", "broken", "debonded", "cracked"):
            raise SystemExit(f"unknown state {s!r}; known: intact, broken, debonded, cracked")
    rows = []
    too_slow: dict = {}  # solver -> (h_fine, seconds) of the solve that exceeded the limit
    for hf, hc in sizes:
        t, lm = timed(lambda: mesh_for(scene_for(hf, hc, args.split)))
        sc = scene_for(hf, hc, args.split)
        clear_u_options()
        t2, P = timed(lambda: problem_for(lm, sc))
        cnt = mesh_counts(lm, P)
        say(f"\n== h_fine {hf} h_coarse {hc}: {cnt['triangles']} triangles, {cnt['cohesive']} "
            f"cohesive cells, {cnt['dofs']} dofs; mesh {t:.1f} s, problem set-up {t2:.1f} s")
        delta = load_delta(P)
        for state in states:
            nb = set_state(P, state, args.broken_angle)
            ref = None
            say(f"-- {state} ({nb} of {2 * cnt['cohesive']} points broken), "
                f"{'zero initial guess' if args.start == 'zero' else 'warm start'}")
            say(f"{'solver':15s}{'median s':>10s}{'first s':>10s}{'PCSetUp':>10s}{'KSPSolve':>10s}"
                f"{'passes':>7s}{'newton':>7s}{'krylov':>8s}{'reason':>7s}{'rel.diff':>10s}  "
                f"{'Krylov per Newton step':22s} note")
            for name in names:
                if name in too_slow and too_slow[name][0] != hf:
                    say(f"{name:15s}  skipped: a solve took {too_slow[name][1]:.0f} s at h_fine "
                        f"{too_slow[name][0]} (> --time-limit {args.time_limit:g} s)")
                    rows.append({"h_fine": hf, "h_coarse": hc, "state": state, "start": args.start, "solver": name,
                                 "ranks": NRANKS, **cnt, "note": "skipped (too slow)"})
                    continue
                S = fresh_solver(P, SOLVERS[name])
                sol = []
                note = ""
                for r in range(reps):
                    P.x.zeroEntries()
                    reset_contact(P)
                    if args.start == "warm":  # start from the solution one load step before
                        P.set_load(delta * (1.0 - WARM_STEP / STRAIN))
                        P.solve()
                    P.set_load(delta)
                    S.snes.setConvergenceHistory(reset=False)  # clears; then spans all passes
                    st0 = dict(S.stats)
                    e0 = {e: event_time(e) for e in ("PCSetUp", "KSPSolve")}
                    err = ""

                    def run():
                        try:
                            P.solve()
                        except SolverError as ex:
                            return str(ex)
                        return ""
                    dt, err = timed(run)
                    ev = {e: max_over_ranks(event_time(e) - e0[e]) for e in e0}
                    snes = S.snes
                    sol.append({"time": dt, "pcsetup": ev["PCSetUp"], "kspsolve": ev["KSPSolve"],
                                "passes": S.stats["solves"] - st0["solves"],
                                "newton": S.stats["newton"] - st0["newton"],
                                "krylov": S.stats["linear"] - st0["linear"],
                                "reason": snes.getConvergedReason(),
                                "ksp_reason": snes.getKSP().getConvergedReason(), "err": err,
                                "per_step": per_step(snes.getConvergenceHistory()[1])})
                    if err or dt > args.time_limit:
                        if dt > args.time_limit:
                            too_slow.setdefault(name, (hf, dt))
                            note = f"first solve {dt:.0f} s > time limit: not repeated"
                        break
                last = sol[-1]
                ok = last["reason"] > 0 and not last["err"]
                rel = ""
                if ok:
                    if name == "mumps":
                        ref = P.x.copy()
                        rel = 0.0
                    elif ref is not None:
                        dx = P.x.copy()
                        dx.axpy(-1.0, ref)
                        rel = dx.norm() / ref.norm()
                        dx.destroy()
                if not ok:
                    note = (note + " " if note else "") + "NOT CONVERGED: " + (last["err"] or f"reason {last['reason']}")
                elif rel != "" and rel >= 1e-6:
                    note = (note + " " if note else "") + "DIFFERS FROM MUMPS"
                tt = [s["time"] for s in sol]
                med = statistics.median(tt[1:]) if len(tt) > 1 else tt[0]
                pcs = statistics.median([s["pcsetup"] for s in sol[1:]] or [sol[0]["pcsetup"]])
                kss = statistics.median([s["kspsolve"] for s in sol[1:]] or [sol[0]["kspsolve"]])
                relstr = f"{rel:10.1e}" if rel != "" else f"{'-':>10s}"
                say(f"{name:15s}{med:10.2f}{tt[0]:10.2f}{pcs:10.2f}{kss:10.2f}{last['passes']:7d}"
                    f"{last['newton']:7d}"
                    f"{last['krylov']:8d}{last['reason']:7d}{relstr}  {last['per_step']:22s} {note}")
                rows.append({"h_fine": hf, "h_coarse": hc, "state": state, "start": args.start, "broken_points": nb,
                             "solver": name, "ranks": NRANKS, **cnt,
                             "median_s": med, "first_s": tt[0], "reps": len(tt),
                             "pcsetup_s": pcs, "kspsolve_s": kss,
                             "contact_passes": last["passes"],
                             "newton": last["newton"], "krylov": last["krylov"],
                             "krylov_per_newton": last["per_step"],
                             "snes_reason": last["reason"], "ksp_reason": last["ksp_reason"],
                             "rel_diff_vs_mumps": rel, "converged": ok and (rel == "" or rel < 1e-6),
                             "options": " ".join(f"-u_{k} {v}" for k, v in SOLVERS[name].items()),
                             "note": note})
            if ref is not None:
                ref.destroy()
        P.solver.snes.destroy()
        P = lm = None  # free before the next size
    return rows


def main():
    header_info()
    rows = []
    if ARGS.part in ("assembly", "all"):
        rows += [{"part": "assembly", **r} for r in bench_assembly(ARGS)]
    if ARGS.part in ("solvers", "all"):
        rows += [{"part": "solvers", **r} for r in bench_solvers(ARGS)]
    write_csv(ARGS.csv, rows)


if __name__ == "__main__":
    main()
