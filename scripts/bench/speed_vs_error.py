#!/usr/bin/env python
"""Speed against error of whole runs of the default scene (single fiber, quarter cell).

Runs ``mpirun -n RANKS pfpetsc run single-fiber`` (fields and plots off) over

* mesh levels: ``mesh.h_fine = l / n`` for n in ``--levels`` (default 1,2,3,4; l is the
  scene's ``materials.matrix.l``, 0.0009 mm), the other keys at the scene's values;
* load-step controls at one level (``--control-level``, default 1): ``loading.max_step``
  in ``--max-steps`` (default 2e-3, 5e-4; the scene's own value 1e-3 is the level run);
* staggered tolerances at the same level (or at the levels ``--tol-levels``):
  ``solver.staggered_tol`` in ``--tols`` (default 1e-3, 1e-4; a value equal to the
  scene's own 1e-3 is the level run itself).

Each run goes into its own folder ``<work>/<name>`` (``h_l1``, ``h_l2``, ...,
``h_l1_maxstep0.002``, ``h_l1_tol0.001``); an existing folder with a summary.json is
reused, not rerun, unless ``--force`` (then everything is rerun with ``pfpetsc run
--force``). A run that fails or exceeds ``--timeout`` (default 900 s; killed) gives a
failure row with the error text; the study goes on. The output of each run is in
``<work>/<name>.log`` (with ``--verbose-runs`` pfpetsc runs with ``-v``, so the log also says
why a step was retried), the command and exit status in ``<work>/<name>.status.json``.
The CSV is rewritten after every run, so an interrupted study keeps its rows.

Outputs (``--csv``, ``--png``; default ``<work>/speed_vs_error.csv`` / ``.png``):

* CSV, one row per run: settings, status/error, dofs, cells, wall time (pfpetsc's own
  ``wall_time_s`` and the elapsed time of the mpirun), steps, staggered / Newton / linear
  totals, step retries, onset stress and strain, peak stress and strain, debond angle
  theta_d, kink angle theta_k; their relative errors against the reference run, and the
  onset stress relative to the
  closed-form estimate below. The reference is the finest successful run (smallest
  h_fine; at equal h_fine the run at the scene's own controls).
* PNG: wall time against the relative error of onset stress, peak stress and theta_d
  (log-log; the reference run itself has zero error and is not drawn).

Closed-form onset estimate (done): a single circular fiber in an infinite matrix under
remote uniaxial stress S (plane strain) with a linear-spring interface of the scene's
stiffnesses k_n = sigma_c^2 / (2 G_Ic), k_t = tau_c^2 / (2 G_IIc) (Hashin's imperfect
interface; the n = 0 and n = 2 Michell modes, solved exactly). The interface tractions are
t_n = S (s0 + s2 cos 2 theta), t_t = S t2 sin 2 theta, and the run's criterion
(G_I/G_Ic)^2 + (G_II/G_IIc)^2 = (t_n/sigma_c)^4 + (t_t/tau_c)^4 reaches 1 first at
S* = min over theta. It neglects the finite cell (fiber fraction pi R^2 / cell^2 = 1.2 %)
and the bulk damage before the onset (AT2 damages the matrix from the first load step),
so it is an estimate, not a reference; the perfect-bond value (Dundurs) is printed too.

Examples::

    python scripts/bench/speed_vs_error.py --work /tmp/sve --quick      # h_fine = 2l and l
    python scripts/bench/speed_vs_error.py --work /tmp/sve --levels 1,2 --ranks 2
    python scripts/bench/speed_vs_error.py --work /tmp/sve --csv docs/bench/speed_vs_error.csv \\
        --png docs/bench/speed_vs_error.png
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cli_runs  # noqa: E402

COLUMNS = [
    "name", "kind", "status", "error", "h_fine", "h_over_l", "h_coarse", "max_step",
    "staggered_tol", "ranks", "dofs", "cells", "cohesive_cells", "wall_time_s", "elapsed_s",
    "steps", "staggered", "newton", "linear", "step_retries", "completed", "stop_reason",
    "onset_stress", "onset_strain", "peak_stress", "peak_strain", "debond_angle_deg",
    "kink_angle_deg", "max_staggered_in_step", "relerr_onset_stress", "relerr_peak_stress",
    "relerr_debond_angle", "relerr_kink_angle", "abserr_debond_deg", "abserr_kink_deg",
    "onset_closed_form", "onset_vs_closed_form", "reference", "loadavg_end"]


# ---------------------------------------------------------------- closed-form onset
def _lame(E, nu):
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


def spring_inclusion_tractions(R, Em, num, Ef, nuf, kn, kt):
    """Interface tractions of a circular fiber (radius R) in an infinite matrix under remote
    uniaxial unit stress along x, plane strain, linear-spring interface (t = k [u], [u] =
    matrix minus fiber). Returns (s0, s2, t2): sigma_rr = s0 + s2 cos 2th,
    sigma_rth = t2 sin 2th at r = R. kn, kt -> inf gives the perfectly bonded solution."""
    lm, mm = _lame(Em, num)
    lf, mf = _lame(Ef, nuf)
    km, kf = 3 - 4 * num, 3 - 4 * nuf
    # n = 0 (remote hydrostatic 1/2): matrix u_r = A r + B / r, fiber u_r = C r
    A = 0.5 / (2 * (lm + mm))
    M = np.array([[-2 * mm / R ** 2, -2 * (lf + mf)],
                  [-2 * mm / R ** 2 - kn / R, kn * R]])
    rhs = np.array([-2 * (lm + mm) * A, -2 * (lm + mm) * A + kn * A * R])
    B, C = np.linalg.solve(M, rhs)
    s0 = 2 * (lf + mf) * C

    # n = 2: Airy phi = (a r^2 + b r^4 + c r^-2 + d) cos 2th (Michell; Barber Table 8.1)
    def stress(a, b, c, d, r):
        return (-(2 * a + 6 * c / r ** 4 + 4 * d / r ** 2),
                2 * a + 6 * b * r ** 2 - 6 * c / r ** 4 - 2 * d / r ** 2)

    def disp(a, b, c, d, r, mu, k):
        return ((-2 * a * r + (k - 3) * b * r ** 3 + 2 * c / r ** 3 + (k + 1) * d / r) / (2 * mu),
                (2 * a * r + (k + 3) * b * r ** 3 + 2 * c / r ** 3 - (k - 1) * d / r) / (2 * mu))

    am = -0.25  # remote phi = y^2 / 2 = r^2 / 4 (1 - cos 2th)

    def resid(x):
        c, d, af, bf = x
        srm, stm = stress(am, 0, c, d, R)
        srf, stf = stress(af, bf, 0, 0, R)
        urm, utm = disp(am, 0, c, d, R, mm, km)
        urf, utf = disp(af, bf, 0, 0, R, mf, kf)
        return np.array([srm - srf, stm - stf, srm - kn * (urm - urf), stm - kt * (utm - utf)])

    r0 = resid(np.zeros(4))
    J = np.column_stack([resid(e) - r0 for e in np.eye(4)])
    c, d, _, _ = np.linalg.solve(J, -r0)
    s2, t2 = stress(am, 0, c, d, R)
    return s0, s2, t2


def onset_estimate(scene: dict) -> dict:
    g, mat, itf = scene["geometry"], scene["materials"], scene["interface"]
    m, f = mat["matrix"], mat["fiber"]
    sc, tc = itf["sigma_c"], itf["tau_c"]
    kn, kt = sc ** 2 / (2 * itf["G_Ic"]), tc ** 2 / (2 * itf["G_IIc"])
    th = np.linspace(0.0, np.pi / 2, 9001)
    out = {}
    for key, (a, b) in {"spring": (kn, kt), "bonded": (1e14, 1e14)}.items():
        s0, s2, t2 = spring_inclusion_tractions(g["radius"], m["E"], m["nu"], f["E"], f["nu"], a, b)
        tn = np.maximum(s0 + s2 * np.cos(2 * th), 0.0)
        tt = t2 * np.sin(2 * th)
        crit = (tn / sc) ** 4 + (tt / tc) ** 4
        i = int(np.argmax(crit))
        out[key] = {"S": float(crit[i] ** -0.25), "theta_deg": float(np.degrees(th[i])),
                    "s0": s0, "s2": s2, "t2": t2}
    return out


# ---------------------------------------------------------------- the study
def parse_list(s: str, typ=float) -> list:
    return [typ(x) for x in s.split(",") if x.strip()] if s else []


def plan(args, l: float, scene: dict) -> list:
    lv = args.levels
    if args.quick:
        lv = sorted(lv)[:2] if args.levels_given else [0.5, 1.0]
    base_ms = scene["loading"]["max_step"]
    base_tol = scene["solver"]["staggered_tol"]
    cases = []

    def lname(n):
        return f"h_l{n:g}"

    for n in lv:
        cases.append({"name": lname(n), "kind": "level", "n": n,
                      "sets": {"mesh.h_fine": l / n}})
    if not args.quick:
        n = args.control_level
        for ms in args.max_steps:
            if math.isclose(ms, base_ms):
                continue
            cases.append({"name": f"{lname(n)}_maxstep{ms:g}", "kind": "max_step", "n": n,
                          "sets": {"mesh.h_fine": l / n, "loading.max_step": ms,
                                   "loading.initial_step": min(ms, scene["loading"]["initial_step"])}})
        for tn in (args.tol_levels or [n]):
            for tol in args.tols:
                if math.isclose(tol, base_tol):
                    continue
                cases.append({"name": f"{lname(tn)}_tol{tol:g}", "kind": "staggered_tol", "n": tn,
                              "sets": {"mesh.h_fine": l / tn, "solver.staggered_tol": tol}})
        if args.control_level not in lv:
            cases.insert(0, {"name": lname(n), "kind": "level", "n": n,
                             "sets": {"mesh.h_fine": l / n}})
    for c in cases:
        c["sets"].update({"output.fields": False, "output.plots": False})
        for kv in args.set:
            k, _, v = kv.partition("=")
            c["sets"][k.strip()] = v.strip()
    return cases


def row_of(case, res, scene, l, ranks) -> dict:
    s = res["summary"] or {}
    sets = case["sets"]
    it = s.get("iterations") or {}
    mesh = s.get("mesh") or {}
    row = {"name": case["name"], "kind": case["kind"], "status": res["status"],
           "error": res["error"], "h_fine": sets["mesh.h_fine"], "h_over_l": 1.0 / case["n"],
           "h_coarse": sets.get("mesh.h_coarse", scene["mesh"]["h_coarse"]),
           "max_step": sets.get("loading.max_step", scene["loading"]["max_step"]),
           "staggered_tol": sets.get("solver.staggered_tol", scene["solver"]["staggered_tol"]),
           "ranks": s.get("ranks", ranks), "elapsed_s": res["elapsed_s"],
           "loadavg_end": res.get("loadavg_end")}
    if s:
        row.update({"dofs": cli_runs.total_dofs(s), "cells": cli_runs.total_cells(s),
                    "cohesive_cells": mesh.get("cohesive_cells"),
                    "wall_time_s": s.get("wall_time_s"), "steps": s.get("steps"),
                    "staggered": it.get("staggered"), "newton": it.get("newton"),
                    "linear": it.get("linear"), "step_retries": it.get("step_retries"),
                    "completed": s.get("completed"), "stop_reason": s.get("stop_reason")})
        for k in ("onset_stress", "onset_strain", "peak_stress", "peak_strain",
                  "debond_angle_deg", "kink_angle_deg"):
            row[k] = s.get(k)
    if res["history"]:
        try:
            row["max_staggered_in_step"] = max(int(float(h["staggered"])) for h in res["history"])
        except (KeyError, ValueError):
            pass
    return row


def relerr(a, b):
    if a is None or b is None or b == 0:
        return None
    return abs(a - b) / abs(b)


def add_errors(rows, est) -> dict | None:
    good = [r for r in rows if r["status"] in ("ok", "reused") and r.get("onset_stress") is not None]
    # the finest successful run; at equal h_fine the scene's own controls win
    ref = min(good, key=lambda r: (r["h_fine"], r["kind"] != "level")) if good else None
    for r in rows:
        r["onset_closed_form"] = est["spring"]["S"]
        if r.get("onset_stress") is not None:
            r["onset_vs_closed_form"] = relerr(r["onset_stress"], est["spring"]["S"])
        if ref is None or r.get("onset_stress") is None:
            continue
        r["reference"] = ref["name"]
        r["relerr_onset_stress"] = relerr(r["onset_stress"], ref["onset_stress"])
        r["relerr_peak_stress"] = relerr(r.get("peak_stress"), ref.get("peak_stress"))
        r["relerr_debond_angle"] = relerr(r.get("debond_angle_deg"), ref.get("debond_angle_deg"))
        r["relerr_kink_angle"] = relerr(r.get("kink_angle_deg"), ref.get("kink_angle_deg"))
        if r.get("debond_angle_deg") is not None and ref.get("debond_angle_deg") is not None:
            r["abserr_debond_deg"] = abs(r["debond_angle_deg"] - ref["debond_angle_deg"])
        if r.get("kink_angle_deg") is not None and ref.get("kink_angle_deg") is not None:
            r["abserr_kink_deg"] = abs(r["kink_angle_deg"] - ref["kink_angle_deg"])
    return ref


def plot(rows, ref, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    series = [("relerr_onset_stress", "onset stress", "o"), ("relerr_peak_stress", "peak stress", "s"),
              ("relerr_debond_angle", r"debond angle $\theta_d$", "^")]
    pos = [r[k] for r in rows for k, _, _ in series if isinstance(r.get(k), float) and r[k] > 0]
    floor = min([1e-5] + [p / 3 for p in pos])
    for key, label, mk in series:
        pts = [(r["wall_time_s"], r[key], r["name"]) for r in rows
               if r.get(key) is not None and r.get("wall_time_s") and r["name"] != (ref or {}).get("name")]
        zero = [(t, n) for t, e, n in pts if e == 0]
        pts = [(t, e, n) for t, e, n in pts if e > 0]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], mk, label=label, ms=7, alpha=0.8)
            for t, e, n in pts:
                ax.annotate(n, (t, e), fontsize=6, xytext=(3, 2), textcoords="offset points")
        if zero:
            ax.plot([t for t, _ in zero], [floor] * len(zero), mk, mfc="none", ms=7,
                    label=f"{label}: error 0 (drawn at {floor:.1g})")
    if ref and ref.get("wall_time_s"):
        ax.axvline(ref["wall_time_s"], color="k", lw=0.8, ls=":")
        ax.annotate(f"reference {ref['name']}", (ref["wall_time_s"], 0.03), fontsize=6,
                    rotation=90, xytext=(2, 0), textcoords="offset points",
                    xycoords=ax.get_xaxis_transform())
    for r in rows:  # failed / killed runs: their elapsed time as a dashed line
        if r["status"] not in ("ok", "reused") and r.get("elapsed_s"):
            ax.axvline(r["elapsed_s"], color="r", lw=0.8, ls="--")
            ax.annotate(f"{r['name']}: {r['status']} after {r['elapsed_s']:.0f} s",
                        (r["elapsed_s"], 0.03), fontsize=6, rotation=90, color="r",
                        xytext=(-8, 0), textcoords="offset points",
                        xycoords=ax.get_xaxis_transform())
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of the run [s] (pfpetsc wall_time_s)")
    ax.set_ylabel(f"relative error vs the reference run ({(ref or {}).get('name', '-')})")
    ax.set_title("single-fiber: speed against error (levels h_fine = l/n, max_step, staggered_tol)",
                 fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", required=True, help="folder of the run folders")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--scene", default="single-fiber")
    ap.add_argument("--levels", default=None,
                    help="comma list of n in h_fine = l/n (default 1,2,3,4)")
    ap.add_argument("--control-level", type=float, default=1.0,
                    help="level n of the max_step / staggered_tol runs (default 1)")
    ap.add_argument("--tol-levels", default=None,
                    help="comma list of levels of the staggered_tol runs (default: --control-level)")
    ap.add_argument("--max-steps", default="2e-3,5e-4")
    ap.add_argument("--tols", default="1e-3,1e-4")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: the two coarsest levels only (default n = 0.5, 1: h_fine = 2l, l; "
                         "about 1 + 2.5 min on 2 cores), no control runs")
    ap.add_argument("--force", action="store_true", help="rerun (overwrite) existing run folders")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per run (killed after)")
    ap.add_argument("--set", action="append", default=[], help="extra key=value for every run")
    ap.add_argument("--verbose-runs", action="store_true",
                    help="run pfpetsc with -v (solver details, e.g. why a step was retried, in the logs)")
    ap.add_argument("--csv", default=None)
    ap.add_argument("--png", default=None)
    args = ap.parse_args(argv)
    args.levels_given = args.levels is not None
    args.levels = parse_list(args.levels or "1,2,3,4")
    args.max_steps = parse_list(args.max_steps)
    args.tols = parse_list(args.tols)
    args.tol_levels = parse_list(args.tol_levels) if args.tol_levels else None
    csv_path = args.csv or os.path.join(args.work, "speed_vs_error.csv")
    png_path = args.png or os.path.join(args.work, "speed_vs_error.png")

    scene = cli_runs.read_scene_toml(args.scene)
    l = float(scene["materials"]["matrix"]["l"])
    est = onset_estimate(scene)
    print(f"scene {args.scene}: l = {l:g} mm; closed-form onset estimate "
          f"{est['spring']['S']:.2f} MPa (spring interface, at {est['spring']['theta_deg']:.0f} deg), "
          f"{est['bonded']['S']:.2f} MPa (perfect bond)", flush=True)
    cases = plan(args, l, scene)
    os.makedirs(args.work, exist_ok=True)
    rows = []
    t_all = time.perf_counter()
    for i, c in enumerate(cases, 1):
        print(f"[{i}/{len(cases)}] {c['name']}: " +
              " ".join(f"{k}={cli_runs.fmt_value(v)}" for k, v in c["sets"].items()
                       if not k.startswith("output.")), flush=True)
        res = cli_runs.run_case(c["name"], args.work, args.scene, c["sets"], args.ranks,
                                args.force, args.timeout,
                                petsc_args=["-v"] if args.verbose_runs else None)
        row = row_of(c, res, scene, l, args.ranks)
        rows.append(row)
        print(f"    {row['status']}: wall {row.get('wall_time_s')} s, steps {row.get('steps')}, "
              f"staggered {row.get('staggered')}, onset {row.get('onset_stress')}, peak "
              f"{row.get('peak_stress')}, theta_d {row.get('debond_angle_deg')}, theta_k "
              f"{row.get('kink_angle_deg')} {row['error']}", flush=True)
        ref = add_errors(rows, est)  # write as we go: a killed study keeps its rows
        cli_runs.write_csv(csv_path, rows, COLUMNS)
    ref = add_errors(rows, est)
    cli_runs.write_csv(csv_path, rows, COLUMNS)
    try:
        plot(rows, ref, png_path)
    except Exception as e:  # the CSV is the result; never lose it over the plot
        print(f"plot not made: {type(e).__name__}: {e}")
    print(f"\n{len(rows)} runs in {time.perf_counter() - t_all:.0f} s; reference "
          f"{(ref or {}).get('name')}; {csv_path}, {png_path}")
    hdr = ["name", "status", "cells", "wall_time_s", "steps", "staggered", "onset_stress",
           "peak_stress", "debond_angle_deg", "kink_angle_deg", "relerr_onset_stress",
           "relerr_peak_stress", "relerr_debond_angle"]
    print("| " + " | ".join(hdr) + " |")
    print("|" + "---|" * len(hdr))
    for r in rows:
        print("| " + " | ".join(_fmt(r.get(k)) for k in hdr) + " |")
    return 0


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


if __name__ == "__main__":
    sys.exit(main())
