"""A study's figures: the overlaid stress-strain curves of its runs, and its headline plot
(the study file's `plot`): the size effect (onset, kink and peak stress against R, with the
finite-fracture-mechanics onset; the debond angle against R), the biaxial envelope (the
critical remote stresses in the sigma_x-sigma_y plane, with the FFM onset envelope), or the
curves alone (debonds, two fibers: their angles are in study.md's tables)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _scene(out: Path, rid: str) -> dict:
    p = out / "runs" / rid / "summary.json"
    return json.loads(p.read_text()).get("scene", {}) if p.is_file() else {}


def curves(out: Path, plan, rows) -> Path:
    from pfpetsc.output.history import read_history
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=120)
    for r in rows:
        h = out / "runs" / r["id"] / "history.csv"
        if not h.is_file():
            continue
        hist = read_history(h)
        ax.plot([0.0] + [x["strain_x"] for x in hist], [0.0] + [x["stress_x"] for x in hist],
                lw=1.2, label=r["id"])
    ax.set_xlabel(r"average strain $\bar\varepsilon_x$")
    ax.set_ylabel(r"average stress $\bar\sigma_x$ [MPa]")
    ax.set_title(f"study {plan['name']}: stress-strain curves", fontsize=10)
    return _save(plt, fig, out / "curves.png", legend=(ax, -0.15, 3))


def _ffm_closed_form(scene: dict, radius, biaxial_ratio=0.0):
    """The closed-form FFM onset (physics/ffm.py: a perfect bond, an infinite matrix) for
    the scene's materials and interface."""
    from pfpetsc.physics.ffm import ffm_onset
    from pfpetsc.physics.toya import FiberMatrix
    m, f, itf = scene["materials"]["matrix"], scene["materials"]["fiber"], scene["interface"]
    mat = FiberMatrix(E_f=f["E"], nu_f=f["nu"], E_m=m["E"], nu_m=m["nu"])
    return ffm_onset(mat, radius, itf["sigma_c"], itf["G_Ic"], G_IIc=itf["G_IIc"],
                     biaxial_ratio=biaxial_ratio)


def _ffm_fe(out: Path, rid: str):
    """The FE FFM onset (`pfpetsc ffm --json`) of a run, when the study computed it."""
    p = out / "runs" / rid / "ffm.json"
    return json.loads(p.read_text()) if p.is_file() else None


def size_effect(out: Path, plan, rows) -> list:
    plt = _plt()
    key = "geometry.radius"
    pts = [r for r in rows if r.get(key) is not None]
    R = np.array([r[key] for r in pts]) * 1e3           # um
    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=120)
    for name, col, mark in (("onset_stress", "C0", "o"), ("kink_stress", "C2", "s"),
                            ("peak_stress", "C3", "^")):
        y = np.array([r.get(name) if r.get(name) is not None else np.nan for r in pts],
                     dtype=float)
        ax.plot(R, y, mark + "-", color=col, label=name.replace("_", " ") + " (PF-CZM)")
    fe = [(r[key] * 1e3, (_ffm_fe(out, r["id"]) or {}).get("onset_stress")) for r in pts]
    fe = [(a, b) for a, b in fe if b is not None]
    if fe:
        ax.plot(*zip(*fe), "kD--", label="FFM, our FE (pfpetsc ffm)")
    scene = _scene(out, pts[0]["id"]) if pts else {}
    if scene:
        Rs = np.geomspace(R.min() * 0.8, R.max() * 1.25, 24)
        s = [_ffm_closed_form(scene, r * 1e-3).sigma for r in Rs]
        ax.plot(Rs, s, "k:", label="FFM closed form (perfect bond, infinite matrix)")
    ax.set_xscale("log")
    ax.set_xlabel("fiber radius R [um]")
    ax.set_ylabel("average stress [MPa]")
    ax.set_title("size effect", fontsize=10)
    paths = [_save(plt, fig, out / "size_effect.png", legend=(ax, -0.15, 2))]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    td = np.array([r.get("debond_angle_deg") if r.get("debond_angle_deg") is not None
                   else np.nan for r in pts], dtype=float)
    ax.plot(R, td, "o-")
    ax.set_xscale("log")
    ax.set_xlabel("fiber radius R [um]")
    ax.set_ylabel(r"debond angle $\theta_d$ [°]")
    ax.set_title("debond angle against the fiber radius", fontsize=10)
    paths.append(_save(plt, fig, out / "size_effect_angle.png"))
    return paths


def biaxial(out: Path, plan, rows) -> list:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 5.4), dpi=120)
    # the onset larger than the kink: where both happen in one step both stay visible
    for (sx, sy, mark, ms, lab) in (("onset_stress", "onset_stress_y", "o", 10, "debond onset"),
                                    ("kink_stress", "kink_stress_y", "s", 5, "kink")):
        p = [(r[sx], r[sy]) for r in rows if r.get(sx) is not None and r.get(sy) is not None]
        if p:
            ax.plot(*zip(*p), mark, ms=ms, mfc="none", label=f"{lab} (PF-CZM)")
    scene = _scene(out, rows[0]["id"]) if rows else {}
    ratios = [r["onset_stress_y"] / r["onset_stress"] for r in rows
              if r.get("onset_stress") and r.get("onset_stress_y") is not None]
    if scene and ratios:
        R = scene["geometry"]["radius"]
        ks = np.linspace(min(ratios + [-1.0]), min(max(ratios + [0.9]), 0.95), 25)
        env = [(s, k * s) for k in ks for s in [_ffm_closed_form(scene, R, k).sigma]]
        ax.plot(*zip(*env), "k:", label="FFM onset, closed form")
    fe = [(f.get("onset_stress"), f.get("onset_stress_y")) for f in
          (_ffm_fe(out, r["id"]) or {} for r in rows)]
    # along the envelope: by the direction of the remote stress
    fe = sorted(((a, b) for a, b in fe if a is not None and b is not None),
                key=lambda p: np.arctan2(p[1], p[0]))
    if fe:
        ax.plot(*zip(*fe), "kD--", ms=5, label="FFM onset, our FE (pfpetsc ffm)")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.set_xlabel(r"$\bar\sigma_x$ [MPa]")
    ax.set_ylabel(r"$\bar\sigma_y$ [MPa]")
    ax.set_title("critical remote stresses", fontsize=10)
    return [_save(plt, fig, out / "biaxial.png", legend=(ax, -0.14, 3))]


def _save(plt, fig, path: Path, legend=None) -> Path:
    """Write and close `fig`; `legend` = (ax, y, ncol): a frameless legend under the axes,
    where it covers no curve."""
    if legend:
        ax, y, ncol = legend
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, y), ncol=ncol,
                  frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


HEADLINE = {"curves": None, "size_effect": size_effect, "biaxial": biaxial,
            "debonds": None, "two_fibers": None}


def draw(out: Path, plan, rows) -> list:
    paths = [curves(out, plan, rows)]
    fn = HEADLINE[plan["plot"]]
    if fn is not None:
        paths += fn(out, plan, rows)
    return paths
