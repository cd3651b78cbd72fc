#!/usr/bin/env python
"""Cost per staggered iteration and per load step against mesh size, on 1 and 2 ranks.

Each case is a short ``mpirun -n R pfpetsc run`` (fields and plots off) of only a few load
steps before the debond onset (``loading.max_strain`` = ``--max-strain``, default 0.004,
with ``loading.initial_step`` = ``loading.max_step`` = ``--step``, default 0.001: 4 equal
steps in the elastic stage, 2-3 staggered iterations each): what is measured is the cost of
one staggered iteration (u Newton solve + damage solve + interface update) and of one
load step, not the fracture process.

Cases (``CASES`` below; sizes on the 2026-12 mesher):

* ``sf-*``: the single-fiber quarter cell with a smaller ``mesh.h_fine`` and a growing fine
  zone (``mesh.fine_band``, ``mesh.fine_strip``) and a finer ``mesh.h_coarse``, from about
  25k to about 400k triangles;
* ``tf-*``: the two-fibers scene (full cell) at growing ``mesh.h_fine``.

Before running, every case's mesh is built once with ``pfpetsc mesh --json`` (1 rank, into
``<work>/mesh-<case>``) to know its size; cases above ``--max-cells`` triangles are left
out (listed as "skipped"). Every case runs on each rank count of ``--ranks`` (default
"1,2"), into ``<work>/<case>-np<R>``; existing results are reused unless ``--force``.
Runs over ``--timeout`` seconds (default 900) are killed and recorded as failures.

Measured per run (from summary.json, history.csv and GNU time):

* ``t_stag_s``: wall time per staggered iteration over the load steps after the first
  (history.csv wall_time_s differences / staggered iterations of those steps). The first
  step is left out: its history time ``t_step1_s`` counts from the start of the run, so it
  holds the mesh generation (gmsh on rank 0), distribution and set-up too;
* ``t_step_s``: mean wall time of a load step after the first;
* ``usolve_per_call_s``, ``dsolve_per_call_s``: summary time_per_phase (slowest rank);
* ``newton``, ``linear``, ``linear_per_newton``: totals of summary iterations (the linear
  count is the u Krylov iterations: about 3 CG iterations per Newton step on a reused factor);
* ``maxrss_mib_max`` / ``maxrss_mib_sum``: peak resident memory of the largest rank / of
  all ranks, each rank wrapped in ``/usr/bin/time -f %M`` (GNU time, max RSS);
* ``wall_time_s`` (pfpetsc's), ``elapsed_s`` (the whole mpirun incl. Python start-up,
  mesh generation and distribution).

Writes ``--csv`` (default ``<work>/scaling.csv``) and ``--md`` (default
``<work>/scaling.md``, also printed): a markdown table.

Examples::

    python scripts/bench/scaling.py --work /tmp/scal --quick
    python scripts/bench/scaling.py --work /tmp/scal --max-cells 200000 --ranks 1,2
    python scripts/bench/scaling.py --work /tmp/scal --ranks 2 --tag=_redundant \
        "--petsc=-u_pc_type redundant -u_redundant_pc_type cholesky \
        -u_redundant_pc_factor_mat_solver_type cholmod"
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cli_runs  # noqa: E402

# name, scene, overrides; the name gives the size (triangles incl. fiber, pfpetsc mesh,
# 2026-12-14).
CASES = [
    ("sf-25k", "single-fiber", {"mesh.h_fine": 0.0004}),
    ("sf-48k", "single-fiber", {"mesh.h_fine": 0.00028}),
    ("sf-97k", "single-fiber", {"mesh.h_fine": 0.00022, "mesh.fine_band": 1.0,
                                 "mesh.fine_strip": 1.5, "mesh.h_coarse": 0.004}),
    ("sf-182k", "single-fiber", {"mesh.h_fine": 0.00016, "mesh.fine_band": 1.0,
                                 "mesh.fine_strip": 1.5, "mesh.h_coarse": 0.003}),
    ("sf-400k", "single-fiber", {"mesh.h_fine": 0.000107, "mesh.fine_band": 1.0,
                                 "mesh.fine_strip": 1.5, "mesh.h_coarse": 0.0025}),
    ("tf-31k", "two-fibers", {"mesh.h_fine": 0.0009}),
    ("tf-114k", "two-fibers", {"mesh.h_fine": 0.00045}),
    ("tf-219k", "two-fibers", {"mesh.h_fine": 0.00032}),
]

COLUMNS = ["case", "scene", "settings", "ranks", "status", "error", "cells", "vertices",
           "cohesive_cells", "dofs_u", "dofs_d", "dofs", "steps", "staggered", "newton",
           "linear", "step_retries", "linear_per_newton", "staggered_per_step", "t_step1_s",
           "t_step_s", "t_stag_s", "t_stag_per_mcell_s", "usolve_per_call_s",
           "dsolve_per_call_s", "assembly_bulk_per_call_s", "wall_time_s", "elapsed_s",
           "loadavg_end", "maxrss_mib_max", "maxrss_mib_sum", "maxrss_mib_ranks",
           "speedup_t_stag"]


def settings_str(sets):
    return " ".join(f"{k.split('.', 1)[1]}={v:g}" if isinstance(v, float) else f"{k}={v}"
                    for k, v in sets.items() if not k.startswith(("output.", "loading.")))


def measure(res) -> dict:
    s = res["summary"] or {}
    row = {}
    if not s:
        return row
    it = s.get("iterations") or {}
    d = s.get("dofs") or {}
    mesh = s.get("mesh") or {}
    ph = s.get("time_per_phase") or {}
    row.update({"cells": cli_runs.total_cells(s), "vertices": mesh.get("vertices"),
                "cohesive_cells": mesh.get("cohesive_cells"),
                "dofs_u": d.get("displacement") if isinstance(d, dict) else None,
                "dofs_d": d.get("damage") if isinstance(d, dict) else None,
                "dofs": cli_runs.total_dofs(s), "steps": s.get("steps"),
                "staggered": it.get("staggered"), "newton": it.get("newton"),
                "linear": it.get("linear"), "step_retries": it.get("step_retries"),
                "wall_time_s": s.get("wall_time_s")})
    if it.get("newton"):
        row["linear_per_newton"] = round(it["linear"] / it["newton"], 2)
    if s.get("steps"):
        row["staggered_per_step"] = round(it.get("staggered", 0) / s["steps"], 2)
    for key, ph_name in (("usolve_per_call_s", "u-solve"), ("dsolve_per_call_s", "d-solve"),
                         ("assembly_bulk_per_call_s", "assembly-bulk")):
        p = ph.get(ph_name)
        if p and p.get("calls"):
            row[key] = p["time_s"] / p["calls"]
    h = res["history"] or []
    try:
        w = [float(r["wall_time_s"]) for r in h]
        st = [int(float(r["staggered"])) for r in h]
    except (KeyError, ValueError):
        w, st = [], []
    if w:
        row["t_step1_s"] = w[0]
    if len(w) >= 2:
        dt = w[-1] - w[0]
        row["t_step_s"] = dt / (len(w) - 1)
        if sum(st[1:]):
            row["t_stag_s"] = dt / sum(st[1:])
            if row.get("cells"):
                row["t_stag_per_mcell_s"] = row["t_stag_s"] / (row["cells"] / 1e6)
    rss = res.get("maxrss_kb")
    if rss and all(v is not None for v in rss):
        mib = [v / 1024 for v in rss]
        row["maxrss_mib_max"] = round(max(mib), 1)
        row["maxrss_mib_sum"] = round(sum(mib), 1)
        row["maxrss_mib_ranks"] = "/".join(f"{v:.0f}" for v in mib)
    return row


def fmt(v, k=""):
    if v is None or v == "":
        return "-"
    if isinstance(v, float):
        if k.endswith("_s") or k.startswith("t_"):
            return f"{v:.3g}"
        return f"{v:.4g}"
    return str(v)


def markdown(rows, args) -> str:
    cols = [("case", "case"), ("ranks", "ranks"), ("cells", "cells"), ("dofs_u", "u dofs"),
            ("dofs_d", "d dofs"), ("status", "status"), ("steps", "steps"),
            ("staggered", "stag"), ("newton", "Newton"), ("linear", "linear"),
            ("linear_per_newton", "lin/Newton"), ("t_step1_s", "start+step 1 [s]"),
            ("t_step_s", "per step [s]"), ("t_stag_s", "per stag it [s]"),
            ("t_stag_per_mcell_s", "per stag it per Mcell [s]"),
            ("usolve_per_call_s", "u-solve/call [s]"), ("dsolve_per_call_s", "d-solve/call [s]"),
            ("speedup_t_stag", "speed-up 1->2"), ("maxrss_mib_max", "max RSS/rank [MiB]"),
            ("maxrss_mib_sum", "RSS all ranks [MiB]"), ("elapsed_s", "elapsed [s]"),
            ("loadavg_end", "load avg")]
    out = [f"Scaling: {len(rows)} runs, loading.max_strain={args.max_strain:g}, "
           f"step={args.step:g}; {time.strftime('%Y-%m-%d %H:%M')}"
           + (f"; PETSc options: `{args.petsc}`" if args.petsc else ""), "",
           "| " + " | ".join(c[1] for c in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(k), k) for k, _ in cols) + " |")
    errs = [r for r in rows if r.get("error")]
    if errs:
        out += ["", "Failures / notes:"]
        out += [f"- {r['case']} np{r['ranks']}: {r['status']}: {r['error']}" for r in errs]
    out += ["", "Case settings:"]
    seen = set()
    for r in rows:
        if r["case"] not in seen:
            seen.add(r["case"])
            out.append(f"- {r['case']}: {r['scene']} {r['settings']}")
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", required=True)
    ap.add_argument("--max-cells", type=int, default=450000,
                    help="leave out cases with more triangles than this (default 450000)")
    ap.add_argument("--ranks", default="1,2", help="comma list of rank counts")
    ap.add_argument("--cases", default=None, help="comma list of case names (default all)")
    ap.add_argument("--quick", action="store_true", help="the two smallest cases, 2 load steps")
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--max-strain", type=float, default=0.004)
    ap.add_argument("--step", type=float, default=0.001)
    ap.add_argument("--timeout", type=float, default=900.0)
    ap.add_argument("--sizes-only", action="store_true",
                    help="only build the meshes and print their sizes")
    ap.add_argument("--petsc", default="",
                    help="extra PETSc options for every run, one string written "
                         "'--petsc=-opt val ...' (e.g. a different u-solver); the run "
                         "folders get --tag in their names")
    ap.add_argument("--tag", default="",
                    help="suffix of the run folders (<case>-np<R><tag>), e.g. --tag=_redundant")
    ap.add_argument("--csv", default=None)
    ap.add_argument("--md", default=None)
    args = ap.parse_args(argv)
    petsc_args = shlex.split(args.petsc)
    if args.quick:
        args.max_strain = min(args.max_strain, 2 * args.step)
    ranks = [int(x) for x in args.ranks.split(",") if x.strip()]
    csv_path = args.csv or os.path.join(args.work, "scaling.csv")
    md_path = args.md or os.path.join(args.work, "scaling.md")
    os.makedirs(args.work, exist_ok=True)
    cases = [c for c in CASES if args.cases is None or c[0] in args.cases.split(",")]

    # sizes first (1 rank, cheap next to the runs); filter by --max-cells
    sized = []
    for name, scene, sets in cases:
        info = cli_runs.mesh_info(scene, sets, args.work, f"mesh-{name}", args.force)
        cells = sum(info["cells"].values()) if isinstance(info.get("cells"), dict) else None
        print(f"mesh {name}: {cells} cells {info.get('error', '')}", flush=True)
        sized.append((name, scene, sets, cells, info.get("error")))
    sized.sort(key=lambda c: (c[1], c[3] or 0))
    if args.sizes_only:
        return 0
    if args.quick:
        sized = sorted([c for c in sized if c[3]], key=lambda c: c[3])[:2]

    rows = []
    for name, scene, sets, cells, err in sized:
        for r in ranks:
            row = {"case": name, "scene": scene, "settings": settings_str(sets), "ranks": r,
                   "cells": cells}
            if err:
                row.update(status="failed", error=f"mesh: {err}")
                rows.append(row)
                continue
            if cells and cells > args.max_cells:
                row.update(status="skipped", error=f"{cells} cells > --max-cells {args.max_cells}")
                rows.append(row)
                continue
            run_sets = dict(sets)
            run_sets.update({"loading.max_strain": args.max_strain,
                             "loading.initial_step": args.step, "loading.max_step": args.step,
                             "output.fields": False, "output.plots": False})
            print(f"run {name} on {r} rank(s) ({cells} cells)", flush=True)
            res = cli_runs.run_case(f"{name}-np{r}{args.tag}", args.work, scene, run_sets, r,
                                    args.force, args.timeout, memory=True,
                                    petsc_args=petsc_args)
            row.update({"status": res["status"], "error": res["error"],
                        "elapsed_s": res["elapsed_s"], "loadavg_end": res.get("loadavg_end")})
            row.update(measure(res))
            print(f"    {row['status']}: t_stag {fmt(row.get('t_stag_s'), 't_')} s, t_step "
                  f"{fmt(row.get('t_step_s'), 't_')} s, stag {row.get('staggered')}, newton "
                  f"{row.get('newton')}, linear {row.get('linear')}, RSS/rank "
                  f"{row.get('maxrss_mib_ranks')} MiB {row['error']}", flush=True)
            rows.append(row)
            cli_runs.write_csv(csv_path, rows, COLUMNS)
    # speed-up of the time per staggered iteration, relative to the fewest ranks
    for name in {r["case"] for r in rows}:
        mine = [r for r in rows if r["case"] == name and r.get("t_stag_s")]
        if mine:
            base = min(mine, key=lambda r: r["ranks"])
            for r in mine:
                r["speedup_t_stag"] = round(base["t_stag_s"] / r["t_stag_s"], 2)
    cli_runs.write_csv(csv_path, rows, COLUMNS)
    md = markdown(rows, args)
    with open(md_path, "w") as f:
        f.write(md)
    print()
    print(md)
    print(f"{csv_path}, {md_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
