"""The plots as a reader opens them: for each built-in scene's coarse run, every text lies
inside the figure, no two annotations (nor tick labels of one axis) overlap, and the
damage map's colorbar is as tall as the map."""
import json
import os

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

from pfpetsc.output.history import read_history
from pfpetsc.post import plots
from pfpetsc.post.report import PlotsObserver
from pfpetsc.problem.run import run_scene
from pfpetsc.scene import builtin_names, load_scene
from pfpetsc.scene.params import Params

COARSE = ["mesh.h_fine=0.004", "mesh.h_coarse=0.02", "output.checkpoint_every=1000"]
# the RVEs: 4 fibers, a mesh that resolves them (R = 3.5 um)
RVE = ["geometry.n_fibers=4", "geometry.vf=0.4", "mesh.h_fine=0.001", "mesh.h_coarse=0.002",
       "loading.initial_step=2e-3", "loading.max_step=2e-3", "output.checkpoint_every=1000"]


@pytest.fixture(scope="module", params=builtin_names())
def run_dir(request, tmp_path_factory):
    out = str(tmp_path_factory.mktemp(request.param) / "run")
    p = Params.from_scene(load_scene(request.param,
                                     RVE if request.param.startswith("rve") else COARSE))
    assert run_scene(p, out, verbosity=0, comm=PETSc.COMM_SELF,
                     extra_observers=[PlotsObserver()]) == 0
    return out


def drawn_ticklabels(axis):
    """The tick labels matplotlib draws: those of ticks inside the view."""
    lo, hi = sorted(axis.get_view_interval())
    eps = 1e-9 * (hi - lo)
    return [t.label1 for t in axis.get_major_ticks()
            if lo - eps <= t.get_loc() <= hi + eps and t.label1.get_text().strip()]


def texts(fig):
    import matplotlib.text as mtext
    r = fig.canvas.get_renderer()
    ticks = {id(t) for ax in fig.axes for axis in (ax.xaxis, ax.yaxis)
             for t in axis.get_ticklabels()}
    drawn = {id(t) for ax in fig.axes for axis in (ax.xaxis, ax.yaxis)
             for t in drawn_ticklabels(axis)}
    return [(t, t.get_window_extent(renderer=r)) for t in fig.findobj(mtext.Text)
            if t.get_visible() and t.get_text().strip()
            and (id(t) not in ticks or id(t) in drawn)]


def assert_inside(fig):
    f = fig.bbox
    for t, b in texts(fig):
        assert b.x0 >= f.x0 - 0.5 and b.y0 >= f.y0 - 0.5 and b.x1 <= f.x1 + 0.5 and \
            b.y1 <= f.y1 + 0.5, f"text {t.get_text()!r} leaves the figure: {b} vs {f}"


def assert_apart(fig, group):
    r = fig.canvas.get_renderer()
    boxes = [(t.get_text(), t.get_window_extent(renderer=r)) for t in group
             if t.get_visible() and t.get_text().strip()]
    for i, (a, ba) in enumerate(boxes):
        for b, bb in boxes[i + 1:]:
            assert not ba.overlaps(bb), f"{a!r} overlaps {b!r}"


def test_stress_strain_labels_apart_and_inside(run_dir):
    rows = read_history(os.path.join(run_dir, "history.csv"))
    with open(os.path.join(run_dir, "summary.json")) as f:
        summary = json.load(f)
    fig, labels = plots.stress_strain_figure(rows, summary)
    fig.canvas.draw()
    assert_inside(fig)
    ax = fig.axes[0]
    legend = ax.get_legend()
    assert_apart(fig, labels + [ax.title, ax.xaxis.label, ax.yaxis.label] + legend.get_texts())
    # the legend sits below the axes: it covers no part of the curve
    r = fig.canvas.get_renderer()
    assert legend.get_window_extent(r).y1 <= ax.get_window_extent(r).y0 + 1
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_damage_maps_readable(run_dir):
    import matplotlib.pyplot as plt
    with open(os.path.join(run_dir, "summary.json")) as f:
        summary = json.load(f)
    with h5py.File(os.path.join(run_dir, "fields.h5"), "r") as h5:
        xy, tri = np.asarray(h5["mesh/geometry"]), np.asarray(h5["mesh/topology"])
        seg = np.asarray(h5["interface/topology"])
        chosen = plots._chosen_steps(h5["steps"])
        assert chosen
        for event, k in chosen.items():
            names = [e for e, kk in chosen.items() if kk == k]
            fig = plots.damage_figure(xy, tri, seg, h5["steps"][k], [], names)
            fig.canvas.draw()
            assert_inside(fig)
            ax, cax = fig.axes
            assert ax.get_xlabel() == "x [mm]" and ax.get_ylabel() == "y [mm]"
            assert_apart(fig, drawn_ticklabels(ax.xaxis))
            assert_apart(fig, drawn_ticklabels(ax.yaxis))
            r = fig.canvas.get_renderer()
            a, c = ax.get_window_extent(r), cax.get_window_extent(r)
            assert abs(c.height - a.height) <= 0.02 * a.height, (c.height, a.height)
            assert all(n in ax.get_title() for n in names)     # every event of the step
            plt.close(fig)
    for e in summary["events"]:
        assert os.path.getsize(os.path.join(run_dir, f"damage_{e}.png")) > 10_000
