#!/usr/bin/env python
"""Krylov iteration counts of the u- and d-solves per preconditioner, damage state, size and
rank count (issue 17, item 3): is a preconditioner's count independent of the ranks?

One run measures one mesh on the ranks it is started with (``mpirun -n R``); run it once
per rank count and size, then ``--table`` merges the CSVs into a markdown table.

For each damage state (``--states``):

``intact``
    d = 0, every interface point bonded.
``debonded``
    the ``--debond`` fibers (default 10 %, at least one) whose centres are nearest the
    vertical line through the cell centre are debonded within 60 degrees of the load axis
    on both sides (the debond of transverse tension): held by the frictionless contact
    penalty and the two ligaments about the y axis.
``cracked``
    the same fibers debonded, and a matrix crack across the whole cell height along that
    line: AT2 profile d = exp(-max(|x - x_c| - h_fine / 2, 0) / l) in the matrix, with the history field set to
    the homogeneous solution's value for that d (H = (Gc/l) d / (2 (1 - d)), capped at
    d = 1 - 1e-6). The two halves are then held by the residual stiffness k (scene default
    1e-6) and by the debonded fibers' ligaments and contact only: the hardest state.

the u-problem is solved at the average strain ``--strain`` with the code's defaults (its
contact active set and, on a periodic cell, its free macro strains converged). The measured
linear systems are those of the next Newton step after a load increment of 5 %:

* u: the Jacobian there, right-hand side minus the residual at the increased load;
* d: the AT2 damage operator (2 H + Gc/l) M + Gc l K with the state's history field and its
  right-hand side.

Each candidate (``--u-pcs``, ``--d-pcs``; names in U_PCS, D_PCS) solves its system from a
zero initial guess with CG to a relative reduction of the true residual of ``--rtol``
(default 1e-10, the code's u- and d-solve tolerance), with its own options prefix
(``itu_<name>_`` / ``itd_<name>_``) so any option can be changed on the command line, e.g.
``-itu_gamg_pc_gamg_threshold 0.01``. Recorded: the converged reason (a count of a solve
that did not converge is reported as such, never as a count), iterations, set-up and solve
time (rank 0 between barriers: only meaningful without oversubscription and with nothing
else running), and the relative 2-norm difference from the direct solution.

Examples::

    python scripts/bench/iterations.py --csv /tmp/it/rve50_np1.csv
    mpirun -n 4 --oversubscribe python scripts/bench/iterations.py --csv /tmp/it/rve50_np4.csv
    mpirun -n 2 python scripts/bench/iterations.py --set geometry.n_fibers=200 \\
        --csv /tmp/it/rve200_np2.csv
    python scripts/bench/iterations.py --table /tmp/it/*.csv --md docs/bench/iterations.md
"""
from __future__ import annotations

import argparse
import csv
import os
import shlex
import sys
import time

# u candidates (options under itu_<name>_). The direct factor is the code's default below
# newton.direct_limit and the reference; gamg is its default above (newton.default_options).
_GAMG = {"pc_type": "gamg", "pc_gamg_threshold": 0.0, "mg_levels_ksp_max_it": 2}
U_PCS = {
    "direct": {"pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps"},
    # the code's own factors (newton.factor_options): CHOLMOD on 1 rank, the whole CHOLMOD
    # factor on each rank on 2 (for timings; not in the default list)
    "cholmod": {"pc_type": "cholesky", "pc_factor_mat_solver_type": "cholmod"},
    "redundant": {"pc_type": "redundant", "redundant_pc_type": "cholesky",
                  "redundant_pc_factor_mat_solver_type": "cholmod"},
    "gamg": dict(_GAMG),
    # a safer Chebyshev upper bound on the smoother's eigenvalue (1.5 x the estimate):
    # the default 1.1 gave DIVERGED_INDEFINITE_PC on cracked states (u_problem.py)
    "gamg-cheb": {**_GAMG, "mg_levels_ksp_chebyshev_esteig": "0,0.1,0,1.5"},
    # dropping weak edges (threshold 0.05) and no graph squaring: smaller aggregates that
    # do not reach across the fibers' interfaces (21 against 101 iterations on the intact
    # 50-fiber RVE, 1 rank)
    "gamg-t05": {**_GAMG, "pc_gamg_threshold": 0.05, "pc_gamg_square_graph": 0},
    # the same threshold with the graph squared (cheaper set-up, more iterations)
    "gamg-t05sq": {**_GAMG, "pc_gamg_threshold": 0.05},
    "hypre": {"pc_type": "hypre", "pc_hypre_type": "boomeramg",
              "pc_hypre_boomeramg_coarsen_type": "HMIS",
              "pc_hypre_boomeramg_interp_type": "ext+i", "pc_hypre_boomeramg_P_max": 4,
              "pc_hypre_boomeramg_strong_threshold": 0.5},
    # BDDC on the subassembled operator (MATIS, each rank's cells): without a change of
    # basis the subdomains have no primal vertices where the interface meets the outer
    # boundary, a subdomain off the pinned vertex floats and CG stops with
    # DIVERGED_INDEFINITE_PC; the change of basis makes the edge averages primal unknowns
    "bddc": {"pc_type": "bddc", "pc_bddc_use_change_of_basis": True},
    "bddc-deluxe": {"pc_type": "bddc", "pc_bddc_use_change_of_basis": True,
                    "pc_bddc_use_deluxe_scaling": True},
    # ... with MUMPS's null-pivot detection in the local solves: a fiber debonded within a
    # subdomain floats there, its Neumann (and Dirichlet) matrix is singular, and the
    # default local LU stops with DIVERGED_PC_FAILED
    "bddc-mumps": {"pc_type": "bddc", "pc_bddc_use_change_of_basis": True,
                   "pc_bddc_use_deluxe_scaling": True,
                   **{f"pc_bddc_{k}_{o}": v for k in ("neumann", "dirichlet") for o, v in
                      (("pc_type", "lu"), ("pc_factor_mat_solver_type", "mumps"),
                       ("mat_mumps_icntl_24", 1))}},
    # one-level domain decomposition: a direct solve (MUMPS) per rank's block
    "bjacobi": {"pc_type": "bjacobi", "sub_pc_type": "cholesky",
                "sub_pc_factor_mat_solver_type": "mumps"},
    "asm": {"pc_type": "asm", "pc_asm_overlap": 2, "pc_asm_type": "basic",
            "sub_pc_type": "cholesky", "sub_pc_factor_mat_solver_type": "mumps"},
    # two levels: the overlapping Schwarz blocks plus GAMG as the coarse correction, added
    "asm-gamg": {"pc_type": "composite", "pc_composite_type": "additive",
                 "pc_composite_pcs": "asm,gamg", "sub_0_pc_asm_overlap": 2,
                 "sub_0_pc_asm_type": "basic", "sub_0_sub_pc_type": "cholesky",
                 "sub_0_sub_pc_factor_mat_solver_type": "mumps",
                 "sub_1_pc_gamg_threshold": 0.0, "sub_1_mg_levels_ksp_max_it": 2},
}
D_PCS = {
    "direct": {"pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps"},
    "jacobi": {"pc_type": "jacobi"},       # the code's default from 3 ranks
    "gamg": {"pc_type": "gamg", "pc_gamg_threshold": 0.0},
    "gamg-cheb": {"pc_type": "gamg", "pc_gamg_threshold": 0.0,
                  "mg_levels_ksp_chebyshev_esteig": "0,0.1,0,1.5"},
    "hypre": {"pc_type": "hypre", "pc_hypre_type": "boomeramg",
              "pc_hypre_boomeramg_coarsen_type": "HMIS",
              "pc_hypre_boomeramg_strong_threshold": 0.25},
    "bjacobi": {"pc_type": "bjacobi", "sub_pc_type": "cholesky",
                "sub_pc_factor_mat_solver_type": "mumps"},
}
STATES = ("intact", "debonded", "cracked")
REFERENCES = ("direct", "cholmod", "redundant")   # the first of these that runs
# a converged solve further than this (relative 2-norm) from the reference is reported as a
# failure: CG's 1e-10 residual reduction gave at most 1.5e-6 on the systems measured
AGREE = 1e-5
D_CAP = 1.0 - 1e-6
# debonded fibers: broken within 60 degrees of the load axis on both sides, the debond of
# transverse tension; the ligaments about the y axis hold the fiber (a fiber broken all
# round and open floats: its stiffness is singular, which no solver of the code accepts)
DEBOND_COS = 0.5
COLUMNS = ["scene", "settings", "ranks", "dofs_u", "dofs_d", "cells", "cohesive_cells",
           "fibers", "debonded_fibers", "state", "field", "pc", "reason", "iterations",
           "converged", "setup_s", "solve_s", "rel_diff_direct", "note", "options"]


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="rve-tension", help="scene name or .toml (rve-tension)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scene overrides, as for pfpetsc run")
    p.add_argument("--states", default=",".join(STATES), help=f"among {', '.join(STATES)}")
    p.add_argument("--u-pcs", default="direct,gamg,gamg-cheb,gamg-t05,hypre,bddc,"
                                      "bddc-deluxe,bddc-mumps,bjacobi,asm,asm-gamg",
                   help=f"u candidates among {', '.join(U_PCS)}; the first direct one "
                        f"({', '.join(REFERENCES)}) is the reference of the others")
    p.add_argument("--d-pcs", default="direct,jacobi,gamg,gamg-cheb,hypre,bjacobi",
                   help=f"d candidates among {', '.join(D_PCS)}")
    p.add_argument("--strain", type=float, default=0.005, help="average strain eps_xx (0.005)")
    p.add_argument("--debond", type=float, default=0.1,
                   help="debonded / cracked states: fraction of the fibers debonded (0.1)")
    p.add_argument("--rtol", type=float, default=1e-10, help="CG relative tolerance (1e-10)")
    p.add_argument("--max-it", type=int, default=3000, help="CG iteration limit (3000)")
    p.add_argument("--csv", default=None, help="append the rows to this CSV file")
    p.add_argument("--table", nargs="+", default=None, metavar="CSV",
                   help="merge these CSVs into a markdown table (no solve)")
    p.add_argument("--md", default=None, help="--table: write the table here (and print it)")
    args, rest = p.parse_known_args(argv)
    bad = [a for a in rest if a.startswith("--")]
    if bad:
        p.error(f"unknown arguments: {' '.join(bad)}")
    args.petsc_args = rest
    for name, known, value in (("--u-pcs", U_PCS, args.u_pcs), ("--d-pcs", D_PCS, args.d_pcs),
                               ("--states", STATES, args.states)):
        wrong = [v for v in value.split(",") if v and v not in known]
        if wrong:
            p.error(f"{name}: unknown {', '.join(wrong)}; allowed: {', '.join(known)}")
    if not 0.0 < args.debond <= 1.0:
        p.error(f"--debond {args.debond}: a fraction in (0, 1]")
    if args.max_it < 1:
        p.error(f"--max-it {args.max_it}: a positive integer")
    if not 0.0 < args.rtol < 1.0:
        p.error(f"--rtol {args.rtol}: a number in (0, 1)")
    if not 0.0 < args.strain < 1.0:
        p.error(f"--strain {args.strain}: a number in (0, 1)")
    for path in args.table or []:
        if not os.path.isfile(path):
            p.error(f"--table {path}: no such file")
    # the reference solves first, so every other candidate is compared with it
    pcs = [n for n in args.u_pcs.split(",") if n]
    args.u_pcs = ",".join([n for n in pcs if n in REFERENCES] + [n for n in pcs
                                                                 if n not in REFERENCES])
    return args


# ----------------------------------------------------------------------------------------
# the table (no PETSc needed)
# ----------------------------------------------------------------------------------------
def read_rows(paths):
    rows = []
    for path in paths:
        with open(path, newline="") as fh:
            rows += list(csv.DictReader(fh))
    return rows


def cell_text(r) -> str:
    if r["converged"] != "True":
        if "differs from the reference" in (r.get("note") or ""):
            return "fail (wrong)"
        return f"fail ({r['reason'] or 'state'})"
    return r["iterations"]


def table(rows) -> str:
    """One table per field: rows (size, state, pc), columns the rank counts, a cell the
    iteration count; the last column the largest count over the smallest (the goal: at
    most 1.3)."""
    ranks = sorted({int(r["ranks"]) for r in rows})
    out = []
    for field in ("u", "d"):
        sel = [r for r in rows if r["field"] == field]
        if not sel:
            continue
        out.append(f"\n**{field}-solve**, CG iterations to a relative residual of the "
                   f"true residual of 1e-10, from a zero initial guess\n")
        out.append("| dofs (u + d) | state | preconditioner | "
                   + " | ".join(f"{n} rank{'s' if n > 1 else ''}" for n in ranks)
                   + " | max / 1 rank |")
        out.append("|---|---|---|" + "---|" * len(ranks) + "---|")
        keys = []
        for r in sel:
            k = (int(r["dofs_u"]) + int(r["dofs_d"] or 0), r["state"], r["pc"])
            if k not in keys:
                keys.append(k)
        keys.sort(key=lambda k: (k[0], STATES.index(k[1]) if k[1] in STATES else 9))
        for k in keys:
            by_rank = {int(r["ranks"]): r for r in sel
                       if (int(r["dofs_u"]) + int(r["dofs_d"] or 0), r["state"], r["pc"]) == k}
            cells = [cell_text(by_rank[n]) if n in by_rank else "" for n in ranks]
            its = {n: int(by_rank[n]["iterations"]) for n in by_rank
                   if by_rank[n]["converged"] == "True"}
            ratio = "–"     # one rank count, or exact on one rank (0 iterations: BDDC)
            if len(its) < len(by_rank):
                ratio = "fails"
            elif 1 in its and len(its) > 1 and its[1] > 0:
                ratio = f"{max(its.values()) / its[1]:.2f}"
            out.append(f"| {k[0]} | {k[1]} | {k[2]} | " + " | ".join(cells) + f" | {ratio} |")
    return "\n".join(out) + "\n"


def main_table(args):
    text = table(read_rows(args.table))
    print(text)
    if args.md:
        with open(args.md, "w") as fh:
            fh.write(text)


ARGS = parse_args(sys.argv[1:])
if ARGS.table:
    main_table(ARGS)
    sys.exit(0)

import petsc4py  # noqa: E402

petsc4py.init([sys.argv[0]] + ARGS.petsc_args)
import numpy as np  # noqa: E402
from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

from pfpetsc.problem.simulation import Simulation  # noqa: E402
from pfpetsc.scene import load_scene  # noqa: E402
from pfpetsc.scene.params import Params  # noqa: E402
from pfpetsc.solvers.petsc_opts import SolverError  # noqa: E402

COMM = PETSc.COMM_WORLD
MCOMM = COMM.tompi4py()
RANK, NRANKS = COMM.getRank(), COMM.getSize()


def say(*a):
    if RANK == 0:
        print(*a, flush=True)


def debond_fibers(lm, fraction: float) -> np.ndarray:
    """The fibers (indices into lm.fibers, the same on every rank) nearest the vertical
    line through the cell centre."""
    xmin, xmax, _, _ = lm.bounds
    xc = 0.5 * (xmin + xmax)
    cx = np.array([f[0] for f in lm.fibers])
    dist = np.abs(cx - xc) if lm.period is None else \
        np.abs(lm.min_image(np.c_[cx - xc, np.zeros_like(cx)])[:, 0])
    n = max(1, int(round(fraction * len(cx))))
    return np.argsort(dist, kind="stable")[:n]


def set_state(sim, state: str, fraction: float):
    """Interface and damage of `state`; the history field the d-system uses, or None (the
    one of the converged u)."""
    P, dmg, lm = sim.disp, sim.dmg, sim.lm
    P.broken[:] = False
    P.closed[:] = False
    dmg.x.zeroEntries()
    dmg.dloc.getArray()[:] = 0.0
    if state == "intact" or not len(lm.fibers):
        return [], None
    fibers = debond_fibers(lm, fraction)
    centre = np.array([f[:2] for f in lm.fibers])[lm.coh_fiber]       # (nc, 2)
    rel = lm.min_image((P.coh.points - centre[:, None, :]).reshape(-1, 2)).reshape(-1, 2, 2)
    cos = rel[..., 0] / np.maximum(np.hypot(rel[..., 0], rel[..., 1]), 1e-300)
    P.broken[:] = np.isin(lm.coh_fiber, fibers)[:, None] & (np.abs(cos) > DEBOND_COS)
    if state == "debonded":
        return fibers, None
    xmin, xmax, _, _ = lm.bounds
    xc = 0.5 * (xmin + xmax)
    D = P.D
    m = D.vertex_mask
    x = lm.coords[m]
    dx = x[:, 0] - xc
    if lm.period is not None:
        dx = lm.min_image(np.c_[dx, np.zeros_like(dx)])[:, 0]
    ell = sim.params.materials["matrix"].l
    # the crack's centre line a column of vertices wide: d at its cap within h_fine / 2
    half = 0.5 * sim.params.mesh.h_fine
    dvals = np.minimum(np.exp(-np.maximum(np.abs(dx) - half, 0.0) / ell), D_CAP)
    loc = dmg.dloc.getArray()
    loc[D.vdof[m, 0]] = dvals
    D.dm.localToGlobal(dmg.dloc, dmg.x, addv=PETSc.InsertMode.INSERT_VALUES)
    dmg._local(dmg.x)
    # the history giving that d as the homogeneous AT2 solution, per cracking cell from
    # its vertex mean
    tri = lm.tri[dmg.cells]
    dcell = loc[D.vdof[tri, 0]].mean(axis=1)
    Gc = np.array([sim.params.materials[lm.materials[i]].Gc for i in lm.tri_material[dmg.cells]])
    return fibers, (Gc / ell) * dcell / (2.0 * (1.0 - dcell))


def subassembled(P):
    """The u-Jacobian at P.x as a MATIS: each rank's own cells assembled into its subdomain
    matrix through the DM's local numbering (constrained dofs dropped by the map)."""
    dm = P.V.dm
    dm.setMatType("is")        # the field DMs never read -dm_mat_type: they make AIJ
    try:
        Jis = P.V.matrix()
    finally:
        dm.setMatType("aij")
    P.jacobian(P.x, Jis)
    return Jis


def solve_with(prefix: str, opts: dict, A, b, near_null=None):
    o = PETSc.Options()
    base = {"ksp_type": "cg", "ksp_rtol": ARGS.rtol, "ksp_atol": 0.0,
            "ksp_max_it": ARGS.max_it, "ksp_norm_type": "unpreconditioned"}
    for k, v in {**base, **opts}.items():
        if not o.hasName(prefix + k):   # the command line wins
            o[prefix + k] = v
    if near_null is not None:
        A.setNearNullSpace(near_null)
    ksp = PETSc.KSP().create(comm=COMM)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setFromOptions()
    x = b.duplicate()
    x.zeroEntries()
    note = ""
    MCOMM.Barrier()
    t0 = time.perf_counter()
    try:
        ksp.setUp()
        MCOMM.Barrier()
        t1 = time.perf_counter()
        ksp.solve(b, x)
    except PETSc.Error as e:
        t1 = time.perf_counter()
        note = f"PETSc error {e.ierr} in set-up or solve"
    if MCOMM.allreduce(1 if note else 0) and not note:   # an error on another rank
        note = "PETSc error on another rank"
    MCOMM.Barrier()
    t2 = time.perf_counter()
    reason, its = ksp.getConvergedReason(), ksp.getIterationNumber()
    ksp.destroy()
    return x, {"reason": reason, "iterations": its, "converged": reason > 0 and not note,
               "setup_s": round(t1 - t0, 4), "solve_s": round(t2 - t1, 4), "note": note,
               "options": " ".join(f"-{prefix}{k} {v}" for k, v in opts.items())}


def rel_diff(x, ref) -> float:
    d = x.copy()
    d.axpy(-1.0, ref)
    out = d.norm() / max(ref.norm(), 1e-300)
    d.destroy()
    return out


def write_rows(path, rows):
    if RANK != 0 or not path:
        return
    os.makedirs(os.path.dirname(os.path.abspath(path)) or ".", exist_ok=True)
    new = not os.path.exists(path)
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerows(rows)
    say(f"appended {len(rows)} rows to {path}")


def main():
    params = Params.from_scene(load_scene(ARGS.scene, ARGS.set))
    t0 = time.perf_counter()
    sim = Simulation(params, COMM)
    P, dmg, lm = sim.disp, sim.dmg, sim.lm
    if dmg is None:
        raise SystemExit(f"scene {ARGS.scene}: no damage field, nothing to measure for d")
    cells = MCOMM.allreduce(len(lm.tri))    # overlap 0: each cell on one rank
    coh = MCOMM.allreduce(len(lm.coh))
    base = {"scene": ARGS.scene, "settings": " ".join(ARGS.set), "ranks": NRANKS,
            "dofs_u": P.V.global_size, "dofs_d": dmg.D.global_size, "cells": cells,
            "cohesive_cells": coh, "fibers": len(lm.fibers)}
    say(f"{ARGS.scene} {' '.join(ARGS.set)}: {base['dofs_u']} + {base['dofs_d']} dofs, "
        f"{NRANKS} rank(s), set-up {time.perf_counter() - t0:.1f} s")
    near_null = P._rigid_modes()
    for state in [s for s in ARGS.states.split(",") if s]:
        rows = []
        fibers, history = set_state(sim, state, ARGS.debond)
        P.set_load(ARGS.strain)
        P.x.zeroEntries()
        try:
            P.solve()                  # the code's own solver: contact set, macro strains
        except SolverError as e:       # no systems to measure: one failed row per field
            say(f"-- {state}: the u-solve of the state failed: {e}")
            for field in ("u", "d"):
                rows.append({**base, "state": state, "field": field, "pc": "(state)",
                             "debonded_fibers": len(fibers), "reason": "", "iterations": "",
                             "converged": False, "note": f"state not reached: {e}"})
            write_rows(ARGS.csv, rows)
            continue
        # d-system: the state's history (or the converged u's driving energy)
        psi = dmg.driving() if history is None else np.maximum(dmg.driving(), history)
        Ad = dmg.D.matrix()
        dmg._psi = psi
        dmg.hessian(dmg.x, Ad)         # the code's own assembly of the AT2 operator
        dmg._work.setArray(dmg.op.rhs_history(psi))
        bd = dmg.D.global_vec()
        bd.zeroEntries()
        dmg.D.dm.localToGlobal(dmg._work, bd, addv=PETSc.InsertMode.ADD_VALUES)
        # u-system: the Newton step after a 5 % load increment from the converged u
        P.set_load(1.05 * ARGS.strain)
        J = P.V.matrix()
        P.jacobian(P.x, J)
        Jis = None
        if any(n.startswith("bddc") for n in ARGS.u_pcs.split(",")):
            Jis = subassembled(P)
        bu = P.V.global_vec()
        P.residual(P.x, bu)
        bu.scale(-1.0)
        P.set_load(ARGS.strain)
        nf = len(fibers)
        say(f"-- {state}: {nf} fiber(s) debonded, broken points "
            f"{MCOMM.allreduce(int(P.broken.sum()))}, max d {dmg.max_damage():.3f}")
        for field, names, table_, A, b, nn in (
                ("u", ARGS.u_pcs, U_PCS, J, bu, near_null),
                ("d", ARGS.d_pcs, D_PCS, Ad, bd, None)):
            ref = None
            for name in [n for n in names.split(",") if n]:
                prefix = f"it{field}_{name.replace('-', '_')}_"
                M = Jis if field == "u" and name.startswith("bddc") else A
                x, rec = solve_with(prefix, table_[name], M, b, nn)
                if name in REFERENCES and ref is None and rec["converged"]:
                    ref = x
                    rec["rel_diff_direct"] = 0.0
                elif ref is not None and rec["converged"]:
                    diff = rel_diff(x, ref)
                    rec["rel_diff_direct"] = f"{diff:.1e}"
                    if diff > AGREE:   # converged to something else: not a count
                        rec["converged"] = False
                        rec["note"] = (rec["note"] + " " if rec["note"] else "") + \
                            f"differs from the reference by {diff:.1e}"
                rows.append({**base, "state": state, "field": field, "pc": name,
                             "debonded_fibers": nf, **rec})
                say(f"   {field} {name:10s} reason {rec['reason']:3d} its {rec['iterations']:5d}"
                    f"  set-up {rec['setup_s']:8.3f} s  solve {rec['solve_s']:8.3f} s  "
                    f"diff {rec.get('rel_diff_direct', '-')}  {rec['note']}")
        for m in (J, Ad, bu, bd) + ((Jis,) if Jis is not None else ()):
            m.destroy()
        write_rows(ARGS.csv, rows)     # per state: a later failure keeps these


if __name__ == "__main__":
    main()
