"""PNG plots of a finished run, from its files only (history.csv, summary.json, fields.h5).

- stress_strain.png: average stress_x (and stress_y when the top edge is loaded) against
  strain_x, the stages shaded (elastic up to the onset, debond growth up to the kink,
  kinking and matrix cracking after it) and the onset, peak and kink marked.
- damage_<event>.png: the damage field at each key event written in fields.h5, with the
  fiber outlines and the broken interface drawn in blue; a step that holds several events
  names them all in its title.

Every text is placed where it overlaps no other text and stays inside the figure
(`place_labels` tries a few offsets and keeps the first that fits); the legend sits below
the axes, so it covers no part of the curve.
"""
from __future__ import annotations

import os

import numpy as np

STAGE_COLORS = {"elastic": "#dceefb", "debonding": "#fde9d9",
                "kinking / matrix cracking": "#e4f5e1"}
# label offsets (points) tried in turn, the first that fits is kept
OFFSETS = [(8, 6), (8, -22), (-62, 6), (-62, -22), (8, 22), (-62, 22), (8, -38), (-62, -38)]


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _bbox(fig, artist):
    return artist.get_window_extent(renderer=fig.canvas.get_renderer())


def place_labels(fig, labels) -> None:
    """Move each annotation in `labels` to the first of OFFSETS at which it overlaps no
    label placed before it and lies inside the figure."""
    fig.canvas.draw()
    fbox = fig.bbox
    placed = []
    for ann in labels:
        for off in OFFSETS:
            ann.set_position(off)
            b = _bbox(fig, ann)
            inside = b.x0 >= fbox.x0 and b.y0 >= fbox.y0 and b.x1 <= fbox.x1 and \
                b.y1 <= fbox.y1
            if inside and not any(b.overlaps(p) for p in placed):
                break
        placed.append(_bbox(fig, ann))


def _path(summary) -> str:
    return ((summary.get("scene") or {}).get("loading") or {}).get("path", "tension")


def _columns(summary):
    """The load parameter's and its stress's history columns (problem/loading.py)."""
    from ..problem.loading import LOAD_COLUMNS
    return LOAD_COLUMNS.get(_path(summary), LOAD_COLUMNS["tension"])


def _curve(rows, summary):
    ce, cs = _columns(summary)
    ex = np.concatenate([[0.0], [r[ce] for r in rows]])
    sx = np.concatenate([[0.0], [r[cs] for r in rows]])
    # the second stress drawn: sigma_y of a biaxial load (none under shear)
    sy = np.concatenate([[0.0], [0.0 if _path(summary) == "shear" else r["stress_y"]
                                 for r in rows]])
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
    return ex, sx, sy, exs, sxs, ev


def _stages(ax, ex, ev, summary):
    if len(ex) > 1 and np.any(np.diff(ex) < 0):
        # a traced path (loading.control = "dissipation"): the strain goes back and forth,
        # stages are not strain intervals; the marks show the events
        return float(np.max(ex))
    emax = ex[-1] if len(ex) else 1.0
    on_e = summary.get("onset_strain")
    bounds, names = [0.0], ["elastic"]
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
    return emax


def _marks(rows, summary, ev):
    """[(text, strain, stress, marker)]: onset, peak, kink; one mark where two coincide."""
    marks = []
    on = (summary.get("onset_strain"), summary.get("onset_stress"))
    if on[0] is not None and on[1] is not None:
        marks.append(["onset", on[0], on[1], "o"])
    if summary.get("peak_stress"):
        pk = (summary["peak_strain"], summary["peak_stress"])
        if marks and np.allclose(pk, on, rtol=1e-9, atol=0):
            marks[0][0] = "onset = peak"
        else:
            marks.append(["peak", pk[0], pk[1], "^"])
    if "kink" in ev and ev["kink"] <= len(rows):
        r = rows[ev["kink"] - 1]
        ce, cs = _columns(summary)
        marks.append(["kink", r[ce], r[cs], "s"])
    return marks


def stress_strain_figure(rows: list[dict], summary: dict):
    """The stress-strain figure (matplotlib Figure) and its mark labels."""
    plt = _mpl()
    ex, sx, sy, exs, sxs, ev = _curve(rows, summary)
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=120)
    emax = _stages(ax, ex, ev, summary)
    shear = _path(summary) == "shear"
    ax.plot(exs, sxs, "-", color="k", lw=1.4,
            label=r"$\bar\sigma_{xy}$" if shear else r"$\bar\sigma_x$")
    if np.any(np.abs(sy) > 1e-9 * max(1.0, np.abs(sx).max())):
        ax.plot(ex, sy, "--", color="0.4", lw=1.0, label=r"$\bar\sigma_y$")
    labels = []
    for name, e, s, m in _marks(rows, summary, ev):
        ax.plot([e], [s], m, ms=7, mfc="w", mec="C3", mew=1.5)
        labels.append(ax.annotate(f"{name}\n{s:.1f} MPa", (e, s), textcoords="offset points",
                                  xytext=OFFSETS[0], fontsize=8, annotation_clip=False))
    ax.set_xlabel(r"average shear strain $\bar\gamma_{xy}$" if shear
                  else r"average strain $\bar\varepsilon_x$")
    ax.set_ylabel("average stress [MPa]")
    td, tk = summary.get("debond_angle_deg"), summary.get("kink_angle_deg")
    title = "transverse shear" if shear else "transverse tension"
    if ((summary.get("scene") or {}).get("geometry") or {}).get("symmetry") == "periodic":
        # an RVE: fiber 0 is one of many, its angles say nothing of the cell
        td = tk = None
        title = "periodic RVE, " + title
    if td is not None:
        title += rf", $\theta_d$ = {td:.0f}°"
    if tk is not None:
        title += rf", $\theta_k$ = {tk:.0f}°"
    ax.set_title(title, fontsize=10)
    ax.set_xlim(0, emax * 1.02 if emax > 0 else 1)
    top = max(float(np.max(sxs)), float(np.max(sy)), 1e-12)
    ax.set_ylim(min(0.0, float(np.min(sx)), float(np.min(sy))), 1.15 * top)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=5,
              frameon=False)
    fig.tight_layout()
    place_labels(fig, labels)
    return fig, labels


def stress_strain(rows: list[dict], summary: dict, path: str) -> str:
    fig, _ = stress_strain_figure(rows, summary)
    fig.savefig(path)
    _mpl().close(fig)
    return path


def _chosen_steps(steps) -> dict:
    """{event: step key}: the last write of each event (a peak may move on)."""
    chosen = {}
    for k in sorted(steps.keys(), key=int):
        ev = steps[k].attrs.get("events", "")
        ev = ev.decode() if isinstance(ev, bytes) else str(ev)
        for e in filter(None, ev.split(",")):
            chosen[e] = k
    return chosen


def damage_figure(xy, tri, seg, grp, fibers, names, tile=None):
    """The damage map of one written step (an h5py group) whose events are `names`;
    `tile` = (k, H): of the k x k tiling of a periodic cell at macro gradient H."""
    plt = _mpl()
    import matplotlib.tri as mtri
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.axes_grid1 import make_axes_locatable
    d = np.asarray(grp["vertex/damage"])
    disp = np.asarray(grp["vertex/displacement"])[:, :2]
    br = None
    if seg is not None and "broken" in grp.get("interface", {}):
        br = np.asarray(grp["interface/broken"])
        br = br.any(axis=1) if br.ndim == 2 else br > 0
    if tile is not None:
        xy, tri, seg, d, disp, br, fibers = _tiled(tile[0], tile[1], xy, tri, seg, d, disp,
                                                    br, fibers)
    w, h = np.ptp(xy[:, 0]), np.ptp(xy[:, 1])
    fig, ax = plt.subplots(figsize=(5.6, 1.6 + 4.0 * min(1.0, h / w)), dpi=120)
    # deformed shape, displacement magnified so the debond opening is visible
    umax = np.abs(disp).max()
    mag = 0.05 * max(w, h) / umax if umax > 0 else 0.0
    p = xy + mag * disp
    tp = ax.tripcolor(mtri.Triangulation(p[:, 0], p[:, 1], tri), d, shading="gouraud",
                      cmap="inferno_r", vmin=0, vmax=1)
    # a colorbar as tall as the map, whatever the cell's aspect
    cax = make_axes_locatable(ax).append_axes("right", size="4%", pad=0.08)
    fig.colorbar(tp, cax=cax, label="damage d")
    if br is not None:
        for s in seg[br]:
            ax.plot(p[s, 0], p[s, 1], "-", color="#1f77b4", lw=2.0)
    for f in fibers:
        th = np.linspace(0, 2 * np.pi, 200)
        ax.plot(f[0] + f[2] * np.cos(th), f[1] + f[2] * np.sin(th), ":", color="0.5", lw=0.8)
    ax.set_xlim(xy[:, 0].min(), xy[:, 0].max())
    ax.set_ylim(xy[:, 1].min(), xy[:, 1].max())
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.xaxis.set_major_locator(MaxNLocator(4))
    ax.yaxis.set_major_locator(MaxNLocator(4))
    ax.tick_params(labelsize=8)
    t = float(grp.attrs["time"])
    st = int(grp.attrs.get("step", -1))
    ax.set_title(f"{', '.join(names)}: step {st}, strain {t:.4g}\n(displacement x{mag:.0f}; "
                 "broken interface in blue)", fontsize=8)
    fig.tight_layout()
    return fig


def _tiled(k: int, H, xy, tri, seg, d, disp, broken, fibers):
    """The k x k tiling of a periodic cell's mesh and fields: copy (a, b) is moved by the
    lattice vector s = (a Lx, b Ly), its displacement by H s."""
    L = np.ptp(xy, axis=0)
    shifts = [np.array([a * L[0], b * L[1]]) for a in range(k) for b in range(k)]
    n, m = len(xy), len(shifts)
    return (np.concatenate([xy + s for s in shifts]),
            np.concatenate([tri + i * n for i in range(m)]),
            None if seg is None else np.concatenate([seg + i * n for i in range(m)]),
            np.tile(d, m), np.concatenate([disp + H @ s for s in shifts]),
            None if broken is None else np.tile(broken, m),
            [(f[0] + s[0], f[1] + s[1], f[2]) for s in shifts for f in fibers])


def damage_maps(run_dir: str, summary: dict, tile: int = 1, rows=None) -> list[str]:
    """damage_<event>.png for every key event found in fields.h5; with tile = k > 1 (a
    periodic cell) damage_<event>_kxk.png of its k x k tiling (`rows`: the history)."""
    import h5py
    h5p = os.path.join(run_dir, "fields.h5")
    if not os.path.isfile(h5p):
        return []
    plt = _mpl()
    written = []
    with h5py.File(h5p, "r") as h5:
        xy = np.asarray(h5["mesh/geometry"])
        tri = np.asarray(h5["mesh/topology"])
        seg = np.asarray(h5["interface/topology"]) if "interface/topology" in h5 else None
        steps = h5["steps"]
        chosen = _chosen_steps(steps)
        fibers = summary.get("mesh", {}).get("fibers") or []
        for event, k in chosen.items():
            grp = steps[k]
            if "damage" not in grp["vertex"]:
                continue
            same = [e for e, kk in chosen.items() if kk == k]
            if tile > 1:
                r = {int(x["step"]): x for x in rows or []}.get(int(grp.attrs.get("step", -1)))
                if r is None:
                    continue
                H = np.array([[r["strain_x"], 0.0], [r.get("strain_xy") or 0.0, r["strain_y"]]])
                fig = damage_figure(xy, tri, seg, grp, fibers, same, tile=(tile, H))
                path = os.path.join(run_dir, f"damage_{event}_{tile}x{tile}.png")
            else:
                fig = damage_figure(xy, tri, seg, grp, fibers, same)
                path = os.path.join(run_dir, f"damage_{event}.png")
            fig.savefig(path)
            plt.close(fig)
            written.append(path)
    return written
