#!/usr/bin/env python
"""pfpetsc against a plain FEniCS script on the same problem and mesh (issue 15).

Problems (``--problem``):
  plate   the issue's: a square plate [-0.5, 0.5]^2 mm with a central hole R = 0.1 mm,
          matrix only, uniform P1 triangles; E = 210 GPa, nu = 0.3, Gc = 2.7 N/mm,
          l = 0.024 mm, AT2 + history, hybrid split, k = 1e-6; u_x = -+delta on the left /
          right edge, u_y = 0 at (0.5, 0); 40 strain increments of 2e-4; tol 1e-3.
  fiber   ours, without a cohesive interface: the paper's single-fiber material (epoxy
          matrix around a carbon fiber that does not crack, perfectly bonded) in the full
          square cell of side 0.2 mm, uniform triangles, the same split, 40 increments of
          1e-3; the fiber is a stiff inclusion that concentrates the stress where the
          matrix cracks. pfpetsc only so far (--pfpetsc-only): the peer models one
          material.

One gmsh mesh serves both codes: ``.msh`` for pfpetsc (kind = "msh"), meshio XDMF for
dolfin. The runs alternate (pfpetsc, peer, pfpetsc, peer, ...), each on one core. The
driver prints wall time (the load history; process time too), staggered iterations,
peak stress and the differences, and writes the markdown table (``--md``, default
docs/bench/same_problem.md) with machine and date.

The peer runs under /usr/bin/python3 with Debian's python3-dolfin, which this script
installs with apt if it is missing (a benchmark tool, not a test dependency).

    .venv/bin/python scripts/bench/same_problem.py --sizes 25k,100k,400k --repeat 2
    .venv/bin/python scripts/bench/same_problem.py --sizes 100k --pfpetsc-only \\
        --set solver.acceleration=none -- -log_view
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SYS_PY = "/usr/bin/python3"
PEER = os.path.join(HERE, "peer_fenics.py")
sys.path.insert(0, os.path.join(ROOT, "meshes"))
import plate_with_hole  # noqa: E402  (meshes/ is not a package)

# mesh sizes giving about 25k / 100k / 400k / 1M unknowns (3 per vertex: u_x, u_y, d)
SIZES = {"plate": {"25k": 0.0117, "100k": 0.00585, "400k": 0.00292, "1M": 0.00185},
         "fiber": {"25k": 0.00235, "100k": 0.00117, "400k": 0.000585, "1M": 0.00037}}

PROBLEMS = {
    "plate": dict(half=0.5, hole=0.1, E=210e3, nu=0.3, Gc=2.7, ell=0.024, inclusion=None),
    # the paper's epoxy and carbon fiber (DESIGN 3.3); 25k..400k resolve l = 0.9 um at
    # h = 2.6 l .. 0.65 l
    "fiber": dict(half=0.1, hole=0.0125, E=2800.0, nu=0.33, Gc=0.016, ell=0.0009,
                  inclusion=dict(E=201000.0, nu=0.22), inc=1e-3),
}
STEPS, INC, TOL, K = 40, 2e-4, 1e-3, 1e-6


def make_mesh(problem: str, h: float, out: str) -> dict:
    """The gmsh mesh (.msh with the groups pfpetsc reads) and its XDMF copy for dolfin."""
    p = PROBLEMS[problem]
    nv, ntri = plate_with_hole.make(out + ".msh", h, p["half"], p["hole"],
                                    inclusion=p["inclusion"] is not None, xdmf=True)
    return {"vertices": nv, "cells": ntri}


def write_scene(problem: str, msh: str, path: str) -> None:
    p = PROBLEMS[problem]
    mats = f"""[materials.matrix]
E = {p['E']}
nu = {p['nu']}
Gc = {p['Gc']}
l = {p['ell']}
fracture = true
"""
    if p["inclusion"] is not None:
        mats += f"""
[materials.fiber]
E = {p['inclusion']['E']}
nu = {p['inclusion']['nu']}
fracture = false
"""
    with open(path, "w") as f:
        f.write(f"""description = "same-problem benchmark ({problem}, issue 15)"

[geometry]
kind = "msh"
msh = "{msh}"
symmetry = "full"

{mats}
[model]
split = "hybrid"
damage = "AT2"
irreversibility = "history"
residual_stiffness = {K}

[loading]
max_strain = {STEPS * p.get('inc', INC):.10g}
initial_step = {p.get('inc', INC)}
max_step = {p.get('inc', INC)}
stop_drop = 1.0
onset_refine = false

[solver]
staggered_tol = {TOL}

[output]
fields = false
plots = false
checkpoint_every = 1000000
every = 1000000
""")


def ensure_dolfin() -> None:
    ok = subprocess.run([SYS_PY, "-c", "import dolfin"], capture_output=True).returncode == 0
    if ok:
        return
    print("same_problem: installing python3-dolfin (apt) for the FEniCS peer", flush=True)
    sudo = [] if os.geteuid() == 0 else ["sudo"]
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    cmd = sudo + ["apt-get", "install", "-y", "-q", "--no-install-recommends", "python3-dolfin"]
    if subprocess.run(cmd, env=env).returncode != 0:
        subprocess.run(sudo + ["apt-get", "update", "-q"], env=env, check=True)
        subprocess.run(cmd, env=env, check=True)


def one_core_env() -> dict:
    return dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
                OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


def run_pfpetsc(scene: str, out: str, sets, petsc) -> dict:
    exe = os.path.join(os.path.dirname(sys.executable), "pfpetsc")
    cmd = [exe, "run", scene, "--out", out, "--force", "-q"]
    for s in sets:
        cmd += ["--set", s]
    cmd += petsc
    t = time.perf_counter()
    p = subprocess.run(cmd, env=one_core_env(), capture_output=True, text=True)
    proc = time.perf_counter() - t
    if p.returncode != 0:
        raise SystemExit(f"pfpetsc failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    with open(os.path.join(out, "summary.json")) as f:
        summ = json.load(f)
    with open(os.path.join(out, "history.csv")) as f:
        rows = list(csv.DictReader(f))
    steps = [{"strain": float(r["strain_x"]), "stress": float(r["stress_x"]),
              "staggered": int(r["staggered"])} for r in rows if int(r["step"]) > 0]
    # the load history: from the step-1 row to the last (history.csv has no row for the
    # set-up, so step 1, ~0.5 % of the history, is left out of the time but not the count)
    wall = float(rows[-1]["wall_time_s"]) - float(rows[0]["wall_time_s"])
    return {"code": "pfpetsc", "wall_s": wall,
            "process_s": proc, "staggered": sum(s["staggered"] for s in steps),
            "peak_stress": max(s["stress"] for s in steps), "steps": steps,
            "log": p.stdout[-4000:] + p.stderr[-4000:], "summary": summ}


def run_peer(xdmf: str, out_json: str, problem: str, tol: float = TOL) -> dict:
    p = PROBLEMS[problem]
    if p["inclusion"] is not None:
        raise SystemExit("the peer script models the matrix-only plate; the fiber "
                         "problem is pfpetsc-only for now")
    cmd = [SYS_PY, PEER, xdmf, out_json, "--steps", str(STEPS), "--inc", str(p.get("inc", INC)),
           "--tol", str(tol), "--E", str(p["E"]), "--nu", str(p["nu"]), "--Gc", str(p["Gc"]),
           "--ell", str(p["ell"]), "--k", str(K), "--half", str(p["half"])]
    t = time.perf_counter()
    r = subprocess.run(cmd, env=one_core_env(), capture_output=True, text=True)
    proc = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"peer failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    with open(out_json) as f:
        res = json.load(f)
    res["process_s"] = proc
    return res


def compare(a: dict, b: dict) -> dict:
    """Peak difference and the largest relative stress difference before the peak."""
    sa, sb = a["steps"], b["steps"]
    n = min(len(sa), len(sb))
    ipk = max(range(n), key=lambda i: sb[i]["stress"])
    pre = [abs(sa[i]["stress"] - sb[i]["stress"]) / abs(sb[i]["stress"])
           for i in range(ipk + 1) if sb[i]["stress"] != 0]
    return {"peak_rel": abs(a["peak_stress"] - b["peak_stress"]) / abs(b["peak_stress"]),
            "curve_rel_max": max(pre) if pre else float("nan"),
            "same_strains": all(abs(sa[i]["strain"] - sb[i]["strain"]) < 1e-12
                                for i in range(n)) and len(sa) == len(sb)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.splitlines()[1:]))
    ap.add_argument("--problem", choices=sorted(PROBLEMS), default="plate")
    ap.add_argument("--sizes", default="25k,100k,400k")
    ap.add_argument("--repeat", type=int, default=2, help="alternated pairs per size")
    ap.add_argument("--work", default="/tmp/same_problem")
    ap.add_argument("--md", default=os.path.join(ROOT, "docs", "bench", "same_problem.md"))
    ap.add_argument("--json", default=None, help="also write all results as JSON")
    ap.add_argument("--set", action="append", default=[], dest="sets",
                    help="scene override for pfpetsc (repeatable)")
    ap.add_argument("--pfpetsc-only", action="store_true")
    ap.add_argument("--label", default="pfpetsc defaults")
    ap.add_argument("--peer-tol", type=float, default=TOL,
                    help=f"the peer's staggered tolerance (default {TOL:g}, the problem's): "
                         "a smaller one compares at equal accuracy (plain alternate "
                         "minimisation stops further from its fixed point than pfpetsc's "
                         "accelerated one)")
    a, petsc = ap.parse_known_args(argv)
    petsc = [x for x in petsc if x != "--"]
    if not 0 < a.peer_tol < math.inf:
        ap.error(f"--peer-tol {a.peer_tol}: allowed a finite tolerance > 0")
    if not a.pfpetsc_only:
        ensure_dolfin()
    os.makedirs(a.work, exist_ok=True)
    results = []
    for size in a.sizes.split(","):
        h = SIZES[a.problem][size] if size in SIZES[a.problem] else float(size)
        base = os.path.join(a.work, f"{a.problem}_{size}")
        info = make_mesh(a.problem, h, base)
        write_scene(a.problem, base + ".msh", base + ".toml")
        unknowns = 3 * info["vertices"]
        print(f"{a.problem} {size}: h = {h}, {info['cells']} triangles, ~{unknowns} "
              f"unknowns", flush=True)
        for rep in range(a.repeat):
            ours = run_pfpetsc(base + ".toml", base + f"_run{rep}", a.sets, petsc)
            row = {"size": size, "h": h, **info, "rep": rep, "ours": ours, "peer_tol": a.peer_tol}
            print(f"  pfpetsc: {ours['wall_s']:.1f} s (process {ours['process_s']:.1f} s), "
                  f"{ours['staggered']} staggered, peak {ours['peak_stress']:.6f}", flush=True)
            if not a.pfpetsc_only:
                peer = run_peer(base + ".xdmf", base + f"_peer{rep}.json", a.problem,
                                a.peer_tol)
                row["peer"] = peer
                row["cmp"] = compare(ours, peer)
                print(f"  fenics:  {peer['wall_s']:.1f} s (process {peer['process_s']:.1f} s), "
                      f"{peer['staggered']} staggered, peak {peer['peak_stress']:.6f}; "
                      f"ratio {peer['wall_s'] / ours['wall_s']:.2f}x, peak diff "
                      f"{row['cmp']['peak_rel']:.2e}, curve max diff before peak "
                      f"{row['cmp']['curve_rel_max']:.2e}", flush=True)
            results.append(row)
    if a.json:
        with open(a.json, "w") as f:
            json.dump([{k: v for k, v in r.items()} for r in results], f, indent=1,
                      default=lambda o: None)
    if a.md:
        write_md(a, petsc, results)


def write_md(a, petsc, results) -> None:
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    cmd = " ".join(shlex.quote(x) for x in ["scripts/bench/same_problem.py"] + sys.argv[1:])
    lines = [f"### {a.problem}: {a.label} ({now})", "",
             f"Machine: {platform.node()}, {cpu}, {os.cpu_count()} cores; one core per code, "
             f"runs alternated. Command: `{cmd}`.", "",
             "| unknowns | triangles | pfpetsc [s] | staggered | s/iteration | FEniCS [s] | "
             "staggered | s/iteration | ratio | peak [MPa] | peak diff | curve diff before peak |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        o, p = r["ours"], r.get("peer")
        cells = [f"{3 * r['vertices']}", f"{r['cells']}", f"{o['wall_s']:.1f}",
                 f"{o['staggered']}", f"{o['wall_s'] / o['staggered']:.4f}"]
        if p:
            c = r["cmp"]
            cells += [f"{p['wall_s']:.1f}", f"{p['staggered']}",
                      f"{p['wall_s'] / p['staggered']:.4f}", f"{p['wall_s'] / o['wall_s']:.2f}×",
                      f"{o['peak_stress']:.4f}", f"{c['peak_rel']:.1e}", f"{c['curve_rel_max']:.1e}"]
        else:
            cells += ["", "", "", "", f"{o['peak_stress']:.4f}", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", ""]
    new = not os.path.exists(a.md)
    if not new:
        with open(a.md) as f:
            if not f.read().endswith("\n\n"):
                lines.insert(0, "")      # a blank line before the new section
    with open(a.md, "a") as f:
        if new:
            f.write("# Same problem, same mesh: pfpetsc against a plain FEniCS script\n\n"
                    "Written by scripts/bench/same_problem.py (one section per invocation, "
                    "newest last); the analysis is in the sections written by hand.\n\n")
        f.write("\n".join(lines))
    print(f"wrote {a.md}")


if __name__ == "__main__":
    main()
