"""PNG plots of a finished run, from its files only (history.csv, summary.json, fields.h5).

- stress_strain.png: average stress_x (and stress_y when the top edge is loaded) against
  strain_x, the stages shaded (elastic up to the onset, debond growth up to the kink,
  kinking and matrix cracking after it) and the onset, peak and kink marked.
- damage_<event>.png: the damage field at each key event written in fields.h5, with the
  fiber outlines and the broken interface drawn in red.
"""
from __future__ import annotations

import os

import numpy as np

STAGE_COLORS = {"elastic": "#dceefb", "debonding": "#fde9d9", "kinking / matrix cracking": "#e4f5e1"}


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def stress_strain(rows: list[dict], summary: dict, path: str) -> str:
    plt = _mpl()
    ex = np.array([r["strain_x"] for r in rows])
    sx = np.array([r["stress_x"] for r in rows])
    sy = np.array([r["stress_y"] for r in rows])
    ex = np.concatenate([[0.0], ex])
    sx = np.concatenate([[0.0], sx])
    sy = np.concatenate([[0.0], sy])
    ev = summary.get("events", {}) or {}
    # The located onset is a computed equilibrium (the intact interface at the onset load,
    # just before it breaks): put it on the curve, so the drop of the onset step shows.
    exs, sxs = ex, sx
    on_e, on_s = summary.get("onset_strain"), summary.get("onset_stress")
    k = ev.get("onset")
    if on_e is not None and on_s is not None and k is not None and 1 <= k < len(ex) \
            and ex[k - 1] < on_e <= ex[k] * (1 + 1e-12):
        exs = np.insert(ex, k, on_e)
        sxs = np.insert(sx, k, on_s)
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    # stages: step numbers -> strain ranges (row i is step i)
    emax = ex[-1] if len(ex) else 1.0
    bounds = [0.0]
    names = ["elastic"]
    if "onset" in ev:
        bounds.append(on_e if on_e is not None else
                      ex[ev["onset"] - 1] if ev["onset"] - 1 < len(ex) else emax)
        names.append("debonding")
        if "kink" in ev:
            bounds.append(ex[ev["kink"] - 1] if ev["kink"] - 1 < len(ex) else emax)
            names.append("kinking / matrix cracking")
    bounds.append(emax)
    for a, b, n in zip(bounds[:-1], bounds[1:], names):
        ax.axvspan(a, b, color=STAGE_COLORS[n], label=n, lw=0)
    ax.plot(exs, sxs, "-", color="k", lw=1.4, label=r"$\bar\sigma_x$")
    if np.any(np.abs(sy) > 1e-9 * max(1.0, np.abs(sx).max())):
        ax.plot(ex, sy, "--", color="0.4", lw=1.0, label=r"$\bar\sigma_y$")
    marks = []
    if summary.get("onset_stress") is not None and summary.get("onset_strain") is not None:
        marks.append(("onset", summary["onset_strain"], summary["onset_stress"], "o"))
    if summary.get("peak_stress"):
        marks.append(("peak", summary["peak_strain"], summary["peak_stress"], "^"))
    if "kink" in ev and ev["kink"] <= len(rows):
        r = rows[ev["kink"] - 1]
        marks.append(("kink", r["strain_x"], r["stress_x"], "s"))
    for name, e, s, m in marks:
        ax.plot([e], [s], m, ms=7, mfc="w", mec="C3", mew=1.5)
        ax.annotate(f"{name}\n{s:.1f} MPa", (e, s), textcoords="offset points", xytext=(6, 4),
                    fontsize=8)
    ax.set_xlabel(r"average strain $\bar\varepsilon_x$")
    ax.set_ylabel("average stress [MPa]")
    td, tk = summary.get("debond_angle_deg"), summary.get("kink_angle_deg")
    title = "transverse tension"
    if td is not None:
        title += rf", $\theta_d$ = {td:.0f}°"
    if tk is not None:
        title += rf", $\theta_k$ = {tk:.0f}°"
    ax.set_title(title, fontsize=10)
    ax.set_xlim(0, emax * 1.02 if emax > 0 else 1)
    ax.set_ylim(bottom=min(0.0, float(np.min(sx)), float(np.min(sy))))
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def damage_maps(run_dir: str, summary: dict) -> list[str]:
    """One PNG per key event found in fields.h5 (steps carrying an `events` attribute)."""
    import h5py
    h5p = os.path.join(run_dir, "fields.h5")
    if not os.path.isfile(h5p):
        return []
    plt = _mpl()
    import matplotlib.tri as mtri
    written = []
    with h5py.File(h5p, "r") as h5:
        xy = np.asarray(h5["mesh/geometry"])
        tri = np.asarray(h5["mesh/topology"])
        seg = np.asarray(h5["interface/topology"]) if "interface/topology" in h5 else None
        steps = h5["steps"]
        chosen = {}
        for k in sorted(steps.keys(), key=int):
            ev = steps[k].attrs.get("events", "")
            ev = ev.decode() if isinstance(ev, bytes) else str(ev)
            for e in filter(None, ev.split(",")):
                chosen[e] = k          # the last write of an event (peak may move)
        fibers = summary.get("mesh", {}).get("fibers") or []
        T = mtri.Triangulation(xy[:, 0], xy[:, 1], tri)
        for event, k in chosen.items():
            grp = steps[k]
            if "damage" not in grp["vertex"]:
                continue
            d = np.asarray(grp["vertex/damage"])
            disp = np.asarray(grp["vertex/displacement"])[:, :2]
            fig, ax = plt.subplots(figsize=(5.2, 4.6), dpi=120)
            # deformed shape, displacement magnified so the debond opening is visible
            span = max(np.ptp(xy[:, 0]), np.ptp(xy[:, 1]))
            umax = np.abs(disp).max()
            mag = 0.05 * span / umax if umax > 0 else 0.0
            Td = mtri.Triangulation(xy[:, 0] + mag * disp[:, 0], xy[:, 1] + mag * disp[:, 1], tri)
            tp = ax.tripcolor(Td, d, shading="gouraud", cmap="inferno_r", vmin=0, vmax=1)
            fig.colorbar(tp, ax=ax, label="damage d", shrink=0.85)
            if seg is not None and "broken" in grp.get("interface", {}):
                br = np.asarray(grp["interface/broken"]).astype(bool)
                if br.ndim == 2:          # per integration point: a segment with one broken
                    br = br.any(axis=1)
                p = xy + mag * disp
                for s in seg[br]:
                    ax.plot(p[s, 0], p[s, 1], "-", color="#1f77b4", lw=2.0)
            for f in fibers:
                th = np.linspace(0, 2 * np.pi, 200)
                ax.plot(f[0] + f[2] * np.cos(th), f[1] + f[2] * np.sin(th), ":", color="0.5",
                        lw=0.8)
            ax.set_xlim(xy[:, 0].min(), xy[:, 0].max())
            ax.set_ylim(xy[:, 1].min(), xy[:, 1].max())
            ax.set_aspect("equal")
            t = float(grp.attrs["time"])
            st = int(grp.attrs.get("step", -1))
            ax.set_title(f"{event}: step {st}, strain {t:.4g} (displacement x{mag:.0f}); "
                         "broken interface in blue", fontsize=8)
            fig.tight_layout()
            path = os.path.join(run_dir, f"damage_{event}.png")
            fig.savefig(path)
            plt.close(fig)
            written.append(path)
    del T
    return written
