"""Event-by-event path control (loading.control = "dissipation") against an independent
brute-force saw-tooth: with bulk fracture off the problem is piecewise linear, so from each
broken set one linear solve at unit load gives every intact point's criterion f_i(1), the
next event is at load min_i f_i(1)^(-1/4) and breaks that point. The run must reproduce
every event's load and broken set, and its onset the strain-control onset."""
import csv
import json
import os

import numpy as np
import pytest
from petsc4py import PETSc

from pfpetsc.problem.run import run_scene
from pfpetsc.scene import load_scene
from pfpetsc.scene.params import Params
from scenes import cell_problem, mesh_of

BRITTLE = ["mesh.h_fine=0.003", "materials.matrix.fracture=false", "loading.max_strain=0.02",
           "output.every=1", "output.checkpoint_every=1000", "output.fields=false",
           "output.plots=false"]


def scene(*extra):
    return Params.from_scene(load_scene(None, BRITTLE + list(extra)))


def saw_tooth(p, max_load):
    """[(event load, sorted natural ids of the points broken there)] by brute force."""
    lm = mesh_of(p, PETSc.COMM_SELF)
    dp = cell_problem(lm, p, PETSc.COMM_SELF)
    ids = 2 * lm.coh_source[:, None] + np.arange(2)[None, :]
    events = []
    while not dp.broken.all():
        dp.set_load(1.0)
        dp.x.zeroEntries()
        dp.solve()
        f = dp.criterion()
        f = np.where(dp.broken, -np.inf, f)
        lam = f.max() ** -0.25
        if lam > max_load:
            break
        # break every point of the largest criterion (ties: symmetric points)
        pick = (f >= f.max() * (1 - 1e-6)) & ~dp.broken
        events.append((lam, sorted(int(i) for i in ids[pick])))
        dp.broken |= pick
    return events


@pytest.fixture(scope="module")
def brittle_runs(tmp_path_factory):
    out = {k: str(tmp_path_factory.mktemp(k)) for k in ("strain", "dissipation")}
    for k, d in out.items():
        assert run_scene(scene(f"loading.control={k}"), d, verbosity=0,
                         comm=PETSc.COMM_SELF) == 0
    return out


def rows_of(d, name):
    with open(os.path.join(d, name), newline="") as f:
        return list(csv.DictReader(f))


def test_dissipation_control_reproduces_the_exact_saw_tooth(brittle_runs):
    p = scene()
    want = saw_tooth(p, 0.02)
    assert len(want) >= 4
    d = brittle_runs["dissipation"]
    hist = rows_of(d, "history.csv")
    pts = rows_of(d, "interface.csv")
    broken_at = {}
    for r in pts:
        if float(r["broken"]) > 0:
            broken_at.setdefault(int(r["step"]), set()).add(2 * int(r["cell"]) + int(r["point"]))
    got, before = [], set()
    for r in hist:
        if int(r["broken_new"]):
            st = int(r["step"])
            new = sorted(broken_at[st] - before)
            got.append((float(r["strain_x"]), new))
            before = broken_at[st]
    assert [g[1] for g in got] == [w[1] for w in want]
    assert [g[0] for g in got] == pytest.approx([w[0] for w in want], rel=1e-6)


def test_the_traced_path_snaps_back_and_every_step_converged(brittle_runs):
    d = brittle_runs["dissipation"]
    hist = rows_of(d, "history.csv")
    strains = np.array([float(r["strain_x"]) for r in hist])
    assert np.any(np.diff(strains) < 0)                    # the load is an outcome
    assert all(int(r["converged"]) == 1 for r in hist)
    assert max(int(r["broken_new"]) for r in hist) <= 8   # bounded batches
    # an event's row counts its location's solves too (one secant solve, the solve after
    # the break)
    assert all(int(r["staggered"]) >= 2 for r in hist if int(r["broken_new"]))
    s = json.load(open(os.path.join(d, "summary.json")))
    assert s["snapback"] == pytest.approx(float(np.max(-np.diff(strains))), rel=1e-12)
    # every event at a held load: its released energy is the breaking points' dissipation,
    # and the external work of the linear branches is exact: the balance closes
    assert max(abs(float(r["energy_balance_error"])) for r in hist) < 1e-10


def test_onset_and_pre_onset_curve_equal_strain_control(brittle_runs):
    a = json.load(open(os.path.join(brittle_runs["strain"], "summary.json")))
    b = json.load(open(os.path.join(brittle_runs["dissipation"], "summary.json")))
    assert b["onset_stress"] == pytest.approx(a["onset_stress"], rel=2e-3)
    ha = rows_of(brittle_runs["strain"], "history.csv")
    hb = rows_of(brittle_runs["dissipation"], "history.csv")
    for ra, rb in zip(ha, hb):
        if int(ra["broken_new"]) or int(rb["broken_new"]):
            break
        assert float(rb["strain_x"]) == pytest.approx(float(ra["strain_x"]), rel=1e-12)
        assert float(rb["stress_x"]) == pytest.approx(float(ra["stress_x"]), rel=1e-9)


def test_the_debond_angle_of_a_traced_path_is_at_its_lowest_load():
    """The unstable growth of a traced snap-back ends where the path reaches its lowest
    load before the kink; under strain control (the load never falls) it is the onset
    step's debond, as before."""
    from pfpetsc.problem.events import EventDetector, InterfacePoints
    ang = np.arange(-175.0, 180.0, 10.0)

    def pts(semi):
        return InterfacePoints(angle=ang, broken=np.abs(ang) < semi,
                               fiber=np.zeros(len(ang), int), damage=np.zeros(len(ang)))

    path = [(1.0, 0), (1.1, 10), (0.9, 20), (0.8, 30), (0.85, 40), (0.7, 50), (1.0, 60)]
    det = EventDetector(1)
    for k, (load, semi) in enumerate(path, start=1):
        det.update({"step": k, "strain_x": load, "stress_x": 10.0 * load,
                    "broken_new": int(semi > 0), "max_damage": 0.0}, pts(semi))
    assert det.r.theta_d == pytest.approx(45.0)      # the arc |angle| < 50 at load 0.7
    det = EventDetector(1)
    for k, (load, semi) in enumerate([(1.0, 0), (1.1, 10), (1.2, 20), (1.3, 30)], start=1):
        det.update({"step": k, "strain_x": load, "stress_x": 10.0 * load,
                    "broken_new": int(semi > 0), "max_damage": 0.0}, pts(semi))
    assert det.r.theta_d == pytest.approx(5.0)       # the onset step's arc


class _StopAt:
    """An observer that stops the run after step `k` (its checkpoint is written first)."""

    def __init__(self, k):
        self.k = k

    def on_start(self, run):
        pass

    def on_step(self, run, rec, events):
        if rec.step == self.k:
            raise KeyboardInterrupt

    def on_event(self, run, rec, events):
        pass

    def on_end(self, run):
        pass


def test_a_restart_inside_the_traced_snap_back_continues_the_same_path(brittle_runs,
                                                                       tmp_path):
    """Stopped in the middle of the event stretch (two steps after the onset, the load
    falling), then restarted from that checkpoint: the same events and loads as the
    uninterrupted run."""
    ref = rows_of(brittle_runs["dissipation"], "history.csv")
    onset = next(int(r["step"]) for r in ref if int(r["broken_new"]))
    assert float(ref[onset + 1]["strain_x"]) < float(ref[onset - 1]["strain_x"])
    p = scene("loading.control=dissipation", "output.checkpoint_every=1")
    out = str(tmp_path / "cut")
    with pytest.raises(KeyboardInterrupt):
        run_scene(p, out, verbosity=0, comm=PETSc.COMM_SELF,
                  extra_observers=[_StopAt(onset + 2)])
    assert run_scene(p, out, restart=True, verbosity=0, comm=PETSc.COMM_SELF) == 0
    got = rows_of(out, "history.csv")
    assert [int(r["step"]) for r in got] == [int(r["step"]) for r in ref]
    for a, b in zip(ref, got):
        assert int(b["broken_new"]) == int(a["broken_new"])
        assert float(b["strain_x"]) == pytest.approx(float(a["strain_x"]), rel=1e-9)
        assert float(b["stress_x"]) == pytest.approx(float(a["stress_x"]), rel=1e-9)
    sa = json.load(open(os.path.join(brittle_runs["dissipation"], "summary.json")))
    sb = json.load(open(os.path.join(out, "summary.json")))
    assert sb["snapback"] == pytest.approx(sa["snapback"], rel=1e-9)
