"""Dissipation-controlled steps of bulk fracture (solvers/dissipation_step.py,
loading.control = "dissipation").

1. Against a closed form: a damaging bar (local AT2, history) in series with an elastic
   spring, loaded by the total displacement t. Long springs make it snap back. For a
   prescribed dissipation the damage, the load and the force follow in closed form, so
   the step's load and state are checked exactly, on the rising and on the falling
   branch.
2. On the single-fiber cell (coarse): the matrix crack after the kink is traced (the load
   falls while the stress drops), every step converged, the energy balance closes to
   1e-3 at every step (with the history field's work for the history AT2), and a restart
   in the middle of the dissipation-controlled stretch continues the same path.
"""
import csv
import json
import math
import os

import numpy as np
import pytest
from petsc4py import PETSc

from pfpetsc.problem.run import run_scene
from pfpetsc.scene import load_scene
from pfpetsc.scene.params import Params
from pfpetsc.solvers.dissipation_step import DissipationStep
from test_event_control import _StopAt, rows_of

GC, ELL, KE = 1.0, 0.5, 10.0       # fracture toughness, length, bar stiffness (unit area)


class Bar:
    """The bar and its spring: the primitives DissipationStep drives."""

    comm = PETSc.COMM_SELF

    def __init__(self, ks):
        self.ks = ks
        self.t = 0.0
        self.d = 0.0
        self.e = 0.0                # the bar's strain
        self.h_acc = 0.0            # accepted history of psi
        self.d_acc = 0.0
        self.updates = 0
        self.changes = []           # the `change` of every u-solve (intermediate: > 0)

    def g(self):
        return (1.0 - self.d) ** 2

    def solve_u_frozen(self, t, change=0.0):
        # series springs: force F = t / (1/ks + 1/(g ke)); the bar's strain F / (g ke)
        self.changes.append(change)
        self.t = t
        f = t / (1.0 / self.ks + 1.0 / (self.g() * KE))
        self.e = f / (self.g() * KE)
        return 1, 1

    def damage_update(self, scale=1.0):
        psi = 0.5 * KE * self.e ** 2 * scale
        h = max(self.h_acc, psi)
        old, self.d = self.d, 2.0 * h / (GC / ELL + 2.0 * h)   # the local AT2 minimiser
        self.updates += 1
        return abs(self.d - old)

    def bulk_dissipation(self):
        return GC / (2.0 * ELL) * self.d ** 2

    def damage_values(self):
        return np.array([self.d])

    def set_damage_values(self, values, mapped):
        # within [accepted d, 1], widened to hold the plain update (Simulation's rule)
        self.d = float(np.clip(values[0], min(mapped[0], self.d_acc), max(mapped[0], 1.0)))

    def accept(self):
        self.h_acc = max(self.h_acc, 0.5 * KE * self.e ** 2)
        self.d_acc = self.d


def exact(dissipation, ks):
    """(d, load, force) of the equilibrium whose dissipation is `dissipation` (loading)."""
    d = math.sqrt(2.0 * ELL * dissipation / GC)
    h = GC * d / (2.0 * ELL * (1.0 - d))     # the history that gives d
    e = math.sqrt(2.0 * h / KE)
    g = (1.0 - d) ** 2
    force = g * KE * e
    return d, force * (1.0 / ks + 1.0 / (g * KE)), force


@pytest.mark.parametrize("depth", [0, 5])
@pytest.mark.parametrize("ks", [100.0, 0.5])
def test_a_dissipation_step_meets_the_closed_form_of_a_softening_bar(ks, depth):
    """ks = 100: a stiff spring, the load rises with the damage at every step; ks = 0.5: a
    compliant one, the load rises, then falls past d = 0.3 (snap-back: the displacement
    that holds the bar decreases). Plain and Anderson-mixed iterations."""
    bar = Bar(ks)
    d, t, _ = exact(0.05 ** 2, ks)              # the accepted state at d = 0.05
    bar.d, bar.t = d, t
    bar.solve_u_frozen(t)
    bar.accept()
    step = DissipationStep(bar, tol=1e-10, max_it=300, depth=depth)
    loads, tau = [t], 0.04
    loose = 0
    for _ in range(12):
        d_before = bar.bulk_dissipation()
        bar.changes.clear()
        t, st = step.solve(t, tau, d_before)
        bar.accept()
        assert st.converged and st.staggered >= 2
        # the u-solves inside the step are intermediate (the last damage change, the
        # first one the tolerance), the one whose state is accepted exact
        assert bar.changes[-1] == 0.0 and len(bar.changes) == st.staggered + 1
        assert bar.changes[0] == step.tol and all(c >= 0.0 for c in bar.changes[:-1])
        loose += sum(c > step.tol for c in bar.changes)
        assert abs(bar.bulk_dissipation() - d_before - tau) <= step.rtol * tau
        d, load, force = exact(bar.bulk_dissipation(), ks)
        assert bar.d == pytest.approx(d, rel=1e-8)
        assert t == pytest.approx(load, rel=1e-8)
        assert bar.g() * KE * bar.e == pytest.approx(force, rel=1e-8)
        loads.append(t)
    assert loose > 0
    falls = np.diff(loads) < 0
    assert bar.d > 0.6
    if ks > 1:
        assert not falls.any()
    else:
        assert not falls[0] and falls[-4:].all()


def test_an_unreachable_dissipation_stops_with_a_solver_error():
    """With the bar fully broken no load dissipates more: the step says so, it does not
    return a state."""
    from pfpetsc.solvers.petsc_opts import SolverError

    class Saturated(Bar):
        def bulk_dissipation(self):
            return 0.0

    bar = Saturated(100.0)
    with pytest.raises(SolverError, match="not satisfiable"):
        DissipationStep(bar, tol=1e-10, max_it=50).solve(0.2, 0.01, 0.0)


# a checkpoint at every step: a checkpoint renews the solvers' reused factors (so that a
# restart continues bit for bit), which changes the round-off of what follows, and the
# traced crack amplifies round-off (below): the restart test compares against a run that
# renewed them at the same steps
CELL = ["mesh.h_fine=0.003", "loading.control=dissipation", "output.every=1",
        "output.checkpoint_every=1", "output.fields=false", "output.plots=false"]


def cell(*extra):
    return Params.from_scene(load_scene(None, CELL + list(extra)))


@pytest.fixture(scope="module")
def traced(tmp_path_factory):
    out = {}
    for k in ("history", "bounds"):
        out[k] = str(tmp_path_factory.mktemp(k))
        assert run_scene(cell(f"model.irreversibility={k}"), out[k], verbosity=0,
                         comm=PETSc.COMM_SELF) == 0
    return out


@pytest.mark.parametrize("kind", ["history", "bounds"])
def test_the_matrix_crack_is_traced_and_every_step_converged(traced, kind):
    hist = rows_of(traced[kind], "history.csv")
    s = json.load(open(os.path.join(traced[kind], "summary.json")))
    assert all(int(r["converged"]) == 1 for r in hist)
    assert s["dissipation_steps"] > 5
    strain = np.array([float(r["strain_x"]) for r in hist])
    stress = np.array([float(r["stress_x"]) for r in hist])
    ipk = int(np.argmax(stress))
    # after the peak the crack runs at falling load: the stress falls below a third of
    # the peak on rows whose strain is below the peak strain (held load would not)
    fell = (strain[ipk:] < strain[ipk]) & (stress[ipk:] < stress[ipk] / 3)
    assert fell.any()
    # the run ends at the first step after the peak with the stress below 0.3 of it and
    # either beyond the peak strain or reloading (strain and stress rise) with a secant
    # below 0.3 of the peak's: not once the broken cell has been reloaded past the peak
    # strain
    assert s["stop_reason"] == "stress_drop"
    secant = stress / strain < 0.3 * stress[ipk] / strain[ipk]
    reload = np.r_[False, (np.diff(strain) > 0) & (np.diff(stress) > 0)] & \
        np.array([int(r["broken_new"]) == 0 for r in hist], dtype=bool)
    end = (stress < 0.3 * stress[ipk]) & ((strain > strain[ipk]) | (reload & secant))
    end[:ipk + 1] = False
    assert end[-1] and not end[:-1].any()


@pytest.mark.parametrize("kind", ["history", "bounds"])
def test_the_energy_balance_closes_along_the_traced_path(traced, kind):
    """W_ext + W_drive = stored + dissipated to 1e-3 of W at every step, through the
    debond snap-back and the matrix crack (strain control: 0.5), and no step is unstable.
    W_drive, the work of the history field beyond the energy's derivative, is zero for
    the variational AT2 (bounds) and about 1.3 % of W with the history: without it the
    balance would be off by that much (measured: -0.99 %; it converges with tau to the
    same 1.29-1.32 %)."""
    hist = rows_of(traced[kind], "history.csv")
    err = [abs(float(r["energy_balance_error"])) for r in hist]
    assert max(err) < 1e-3
    assert not any(int(r["unstable"]) for r in hist)
    drive = float(hist[-1]["nonvariational_work"]) / float(hist[-1]["external_work"])
    if kind == "bounds":
        assert drive == 0.0
    else:
        assert 0.01 < drive < 0.02


def test_a_restart_inside_the_dissipation_controlled_stretch_gives_the_same_path(
        traced, tmp_path):
    ref = rows_of(traced["history"], "history.csv")
    stress = [float(r["stress_x"]) for r in ref]
    ipk = int(np.argmax(stress))
    strain = [float(r["strain_x"]) for r in ref]
    # the second step after the peak whose load fell (dissipation controlled: the next one
    # starts from the predictor, whose state is in the checkpoint)
    cut = [i for i in range(ipk + 1, len(ref)) if strain[i] < strain[i - 1]][1]
    assert cut < len(ref) - 5
    p = cell("model.irreversibility=history")
    out = str(tmp_path / "cut")
    with pytest.raises(KeyboardInterrupt):
        run_scene(p, out, verbosity=0, comm=PETSc.COMM_SELF, extra_observers=[_StopAt(cut)])
    assert run_scene(p, out, restart=True, verbosity=0, comm=PETSc.COMM_SELF) == 0
    got = rows_of(out, "history.csv")
    assert len(got) == len(ref)
    for a, b in zip(ref, got):
        assert float(b["strain_x"]) == pytest.approx(float(a["strain_x"]), rel=1e-6)
        assert float(b["stress_x"]) == pytest.approx(float(a["stress_x"]), rel=1e-6)
        # the balance goes on too: the history field's work is restored with the state
        assert float(b["nonvariational_work"]) == pytest.approx(
            float(a["nonvariational_work"]), rel=1e-6, abs=1e-12)
        assert float(b["energy_balance_error"]) == pytest.approx(
            float(a["energy_balance_error"]), abs=1e-7)


def test_a_traced_step_is_unstable_only_when_its_jump_was_not_traced():
    """A step that broke points and halved the stress: unstable under strain control, a
    point of the path on a traced one, unstable there too when it jumped (the retry of a
    jump whose tracing failed), and its released energy is booked as such."""
    from pfpetsc.problem.state import EnergyAccount
    en = {"external_work": 2.0, "nonvariational_work": 0.5, "accounted": 2.4}
    for traced, jumped, unstable in ((False, False, True), (True, False, False),
                                     (True, True, True)):
        acc = EnergyAccount(work=1.0, nonvariational=0.25, accounted=1.0, stress=10.0)
        err, got = acc.book(en, 5.0, 1, traced, jumped)
        # released: (2 - 1) + (0.5 - 0.25) - (2.4 - 1) = -0.15, of W = 2
        assert err == pytest.approx(-0.075) and got == unstable
        assert acc.unstable_loss == pytest.approx(-0.15 if unstable else 0.0)


def test_a_run_whose_steps_cannot_close_their_balance_stops_in_one_line(tmp_path, capsys):
    """A balance target no step can meet: tau is cut to its minimum, and the run stops
    with exit status 1, one line saying why, and the results up to there."""
    out = str(tmp_path / "stop")
    assert run_scene(cell("loading.dissipation_balance=1e-9"), out, verbosity=1,
                     comm=PETSc.COMM_SELF) == 1
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "stopped" in ln]
    assert len(lines) == 1
    assert lines[0].startswith("pfpetsc run: stopped: the dissipation-controlled step fell "
                               "below its minimum") and "energy balance" in lines[0]
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["stop_reason"] == "min_step" and not s["completed"]
    hist = rows_of(out, "history.csv")
    assert len(hist) == s["steps"] > 5 and all(int(r["converged"]) == 1 for r in hist)


@pytest.mark.mpi
def test_one_and_all_ranks_trace_the_same_path(tmp_path_factory):
    """The traced debond and crack (events, dissipation-controlled steps, Anderson on
    (d, log t) across ranks) on all ranks against each rank alone, to 1e-5 until the
    traced crack has brought the stress down to half the peak. Further on the two paths
    part: the traced crack amplifies round-off (measured, 1 against 2 ranks: 1e-13 at the
    onset, 1e-6 at half the peak stress, 2e-4 at 8 % of it, 140 steps later)."""
    from mpi4py import MPI
    from scenes import shared_dir
    world = shared_dir(tmp_path_factory, "traced_world")
    alone = os.path.join(world + "_self", str(MPI.COMM_WORLD.Get_rank()))
    p = cell("model.irreversibility=history")
    assert run_scene(p, world, verbosity=0) == 0
    assert run_scene(p, alone, verbosity=0, comm=PETSc.COMM_SELF) == 0
    a, b = rows_of(world, "history.csv"), rows_of(alone, "history.csv")
    stress = np.array([float(r["stress_x"]) for r in a])
    ipk = int(np.argmax(stress))
    half = ipk + int(np.argmax(stress[ipk:] < 0.5 * stress[ipk]))
    assert half > ipk + 5
    assert [r["broken_new"] for r in a[:half]] == [r["broken_new"] for r in b[:half]]
    for ra, rb in zip(a[:half], b[:half]):
        for k in ("strain_x", "stress_x", "energy_bulk_fracture"):
            assert float(ra[k]) == pytest.approx(float(rb[k]), rel=1e-5, abs=1e-9)
    sa = json.load(open(os.path.join(world, "summary.json")))
    sb = json.load(open(os.path.join(alone, "summary.json")))
    assert sa["dissipation_steps"] > 5 and sa["ranks"] == MPI.COMM_WORLD.Get_size()
    assert sa["stop_reason"] == sb["stop_reason"] == "stress_drop"
