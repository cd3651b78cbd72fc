"""`pfpetsc report DIR`: plots and a readable summary of a run, from its files only.

summary.json is the run's own record and is never rewritten; when it is missing (a run
killed before its end) the report rebuilds the history-derived numbers from history.csv
and writes them to summary.json. report.md (the numbers, with the paper's values where
the scene is one of its benchmarks) and the PNGs are derived files and are remade.
"""
from __future__ import annotations

import csv
import json
import os
import sys

from ..output.history import read_history
from ..problem.observers import Observer
from . import plots

# Paper (Table 2): debond and kink angles of the single-fiber cell under transverse tension.
PAPER_ANGLES = {2: (56.0, 60.0), 1: (58.0, 74.0)}


def _mirrors(run_dir):
    """The fibers' mirror lines (events.InterfacePoints.mirror) from the run's scene.toml
    and mesh.h5, or None when those are missing."""
    import tomllib
    import h5py
    import numpy as np
    from ..mesh.cell import geometry_of
    try:
        with open(os.path.join(run_dir, "scene.toml"), "rb") as f:
            symmetry = tomllib.load(f)["geometry"]["symmetry"]
        with h5py.File(os.path.join(run_dir, "mesh.h5"), "r") as h5:
            xy = np.asarray(h5["mesh/geometry"])
            fibers = json.loads(h5["mesh"].attrs["fibers"])
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError):
        return None
    bounds = (xy[:, 0].min(), xy[:, 0].max(), xy[:, 1].min(), xy[:, 1].max())
    g = geometry_of(bounds, [(*f[:3], "") for f in fibers], symmetry)
    return np.array(g.mirrors(), bool).reshape(-1, 2)


def interface_points(path, mirror=None) -> dict:
    """{step: InterfacePoints} of the steps an interface.csv holds."""
    import numpy as np
    from ..problem.events import InterfacePoints
    if not os.path.isfile(path):
        return {}
    cols = ("step", "cell", "point", "angle_deg", "broken", "fiber", "dbar")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    a = np.array([[float(r[c]) for c in cols] for r in rows])
    out = {}
    for step in np.unique(a[:, 0]):
        b = a[a[:, 0] == step]
        b = b[np.argsort(2 * b[:, 1] + b[:, 2], kind="stable")]
        # the fiber side has no damage: twice the mean of the two sides is the matrix's
        out[int(step)] = InterfacePoints(angle=b[:, 3], broken=b[:, 4] > 0,
                                         fiber=b[:, 5].astype(int), damage=2.0 * b[:, 6],
                                         mirror=mirror)
    return out


def summary_from_history(rows: list[dict], points: dict | None = None,
                         n_fibers: int = 1, columns=("strain_x", "stress_x")) -> dict:
    """The history-derived part of summary.json (for runs that did not finish), found by
    the run's own event detector; the angles come from `points` (interface.csv) at the
    steps it holds (the onset and kink steps are always written)."""
    from ..problem.events import EventDetector
    from ..problem.summary import results_summary
    points = points or {}
    det = EventDetector(n_fibers, columns=columns)
    for r in rows:
        det.update(dict(r, broken_new=r.get("broken_new") or 0,
                        max_damage=r.get("max_damage") or 0.0),
                   points.get(int(r["step"])))
    if rows:
        det.finish(int(rows[-1]["step"]))
    out = results_summary(det.r, len(rows))
    out.update({"completed": False, "stop_reason": "unknown (rebuilt from history.csv)",
                "wall_time_s": rows[-1]["wall_time_s"] if rows else None})
    return out


def _load(run_dir):
    hp = os.path.join(run_dir, "history.csv")
    rows = read_history(hp) if os.path.isfile(hp) else []
    sp = os.path.join(run_dir, "summary.json")
    if os.path.isfile(sp):
        with open(sp) as f:
            return rows, json.load(f), False
    pts = interface_points(os.path.join(run_dir, "interface.csv"), _mirrors(run_dir))
    nfib = max((int(p.fiber.max()) + 1 for p in pts.values() if len(p.fiber)), default=1)
    from ..problem.loading import LOAD_COLUMNS
    summary = summary_from_history(rows, pts, nfib, LOAD_COLUMNS[_load_path(run_dir)])
    summary["scene"] = {"loading": {"path": _load_path(run_dir)}}
    return rows, summary, True


def _load_path(run_dir) -> str:
    """loading.path of the run's scene.toml ("tension" when it cannot be read)."""
    import tomllib
    try:
        with open(os.path.join(run_dir, "scene.toml"), "rb") as f:
            path = tomllib.load(f)["loading"].get("path", "tension")
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "tension"
    return path if path in ("tension", "shear") else "tension"


def make_plots(run_dir, tile: int = 1) -> list[str]:
    rows, summary, _ = _load(run_dir)
    out = []
    if rows:
        out.append(plots.stress_strain(rows, summary, os.path.join(run_dir, "stress_strain.png")))
    out += plots.damage_maps(run_dir, summary)
    if tile > 1:
        out += plots.damage_maps(run_dir, summary, tile=tile, rows=rows)
    return out


def _debonds(summary) -> int | None:
    sc = summary.get("scene") or {}
    geo = sc.get("geometry", {})
    if geo.get("kind", "single_fiber") not in ("single_fiber", None):
        return None
    sym = geo.get("symmetry")
    if sym == "quarter":
        return 2
    if sym in ("half", "full"):
        return 1 if _perturbed(sc) else 2
    return None


def _perturbed(sc: dict) -> bool:
    """Whether a single-fiber scene breaks the left-right symmetry (the paper's one-debond
    case): a tough side, a weak spot, or the fiber off centre."""
    itf, geo = sc.get("interface") or {}, sc.get("geometry") or {}
    tough = itf.get("tough_side", "none") != "none" and (
        itf.get("tough_factor", 1.0) > 1.0 or itf.get("tough_strength_factor", 1.0) > 1.0)
    weak = itf.get("weak_spot_deg", 0.0) > 0.0 and itf.get("weak_spot_factor", 1.0) < 1.0
    return tough or weak or geo.get("offset_x", 0.0) != 0.0


def report_text(summary: dict) -> str:
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)
    lines = ["# pfpetsc run report", "",
             "| quantity | this run | paper |", "|---|---|---|"]
    nd = _debonds(summary)
    pd = PAPER_ANGLES.get(nd) if nd else None
    lines += [
        f"| onset stress [MPa] | {f(summary.get('onset_stress'), '.2f')} | |",
        f"| onset strain | {f(summary.get('onset_strain'), '.5f')} | |",
        f"| peak stress [MPa] | {f(summary.get('peak_stress'), '.2f')} | |",
        f"| peak strain | {f(summary.get('peak_strain'), '.5f')} | |",
        f"| debond angle θ_d [°] | {f(summary.get('debond_angle_deg'), '.1f')} | "
        f"{f(pd[0], '.0f') if pd else ''} |",
        f"| kink angle θ_k [°] | {f(summary.get('kink_angle_deg'), '.1f')} | "
        f"{f(pd[1], '.0f') if pd else ''} |",
        "", f"steps {summary.get('steps')}, ranks {summary.get('ranks', '-')}, "
        f"dofs {summary.get('dofs', '-')}, wall time {f(summary.get('wall_time_s'), '.1f')} s, "
        f"stop: {summary.get('stop_reason')}, completed: {summary.get('completed')}"]
    if pd:
        lines.append(f"paper: Table 2, {nd} debond{'s' if nd > 1 else ''}")
    eb = summary.get("energy_balance")
    if eb:
        lines.append(f"energy balance: largest error over a stable step "
                     f"{eb['stable_step_error_max']:.2e} (of the work done); released in "
                     f"unstable steps {eb['released_in_unstable_steps']:.4g} N/mm·mm")
    tp = summary.get("time_per_phase")
    if tp:
        lines += ["", "| phase | time [s] | calls |", "|---|---|---|"]
        lines += [f"| {k} | {v['time_s']:.2f} | {v['calls']} |" for k, v in tp.items()]
    return "\n".join(lines) + "\n"


def make_report(run_dir, tile: int = 1) -> int:
    run_dir = str(run_dir)
    rows, summary, rebuilt = _load(run_dir)
    if rebuilt:
        with open(os.path.join(run_dir, "summary.json"), "w") as fh:
            json.dump(summary, fh, indent=2, default=float)
    made = make_plots(run_dir, tile)
    text = report_text(summary)
    with open(os.path.join(run_dir, "report.md"), "w") as fh:
        fh.write(text)
    print(text, end="")
    for p in made:
        print(f"wrote {p}")
    if rebuilt:
        print("summary.json was missing: rebuilt from history.csv (angles from interface.csv)")
    return 0


class PlotsObserver(Observer):
    """The run's plots (stress_strain.png, damage_<event>.png), made at its end from its
    files; a failure is a warning (plots are a convenience: never lose a run over them)."""

    def on_end(self, run):
        if run.rank != 0 or not run.params.output.plots:
            return
        try:
            make_plots(run.out_dir)
        except Exception as e:  # noqa: BLE001
            print(f"pfpetsc run: warning: plots not made: {type(e).__name__}: {e}",
                  file=sys.stderr, flush=True)
