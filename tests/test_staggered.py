"""Acceleration of the staggered loop: Anderson mixing against its linear-algebra
property, and every acceleration against the plain loop on the AT2 bar."""
import numpy as np
import pytest
from mpi4py import MPI

from pfpetsc.solvers.staggered import AlternateMinimisation, Anderson
from pfpetsc.solvers.stepping import StepController, Stepper
from pfpetsc.solvers.strain_control import StrainControl
from test_damage import EPS_PEAK_AT2, bar_problem, damage_stats


def test_anderson_solves_a_linear_fixed_point_in_n_plus_one_steps():
    """For g(x) = M x + b in R^n, Anderson with depth >= n is a Krylov method: the
    residual vanishes after at most n + 1 applications of g; the plain iteration of this
    contraction (spectral radius 0.9) is still at 1e-1 after as many."""
    rng = np.random.default_rng(3)
    n = 4
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    M = Q @ np.diag([0.9, -0.7, 0.5, 0.2]) @ Q.T
    b = rng.normal(size=n)
    xs = np.linalg.solve(np.eye(n) - M, b)
    acc = Anderson(depth=n, comm=MPI.COMM_SELF)
    x = np.zeros(n)
    for _ in range(n + 2):
        x = acc.update(x, M @ x + b)
    assert np.linalg.norm(x - xs) < 1e-10 * np.linalg.norm(xs)
    y = np.zeros(n)
    for _ in range(n + 2):
        y = M @ y + b
    assert np.linalg.norm(y - xs) > 1e-2 * np.linalg.norm(xs)


def test_anderson_depth_one_is_the_secant_step_and_reset_forgets():
    acc = Anderson(depth=1, comm=MPI.COMM_SELF)
    g = lambda x: 0.5 * x + 1.0  # noqa: E731  fixed point 2
    x0 = np.array([0.0])
    x1 = acc.update(x0, g(x0))           # first call: the plain step
    assert x1 == pytest.approx(g(x0))
    x2 = acc.update(x1, g(x1))           # secant on a linear map: exact
    assert x2 == pytest.approx([2.0], rel=1e-14)
    acc.reset()
    assert acc.update(x0, g(x0)) == pytest.approx(g(x0))


@pytest.mark.mpi
@pytest.mark.parametrize("acceleration", ["overrelax", "anderson"])
def test_accelerations_reach_the_plain_loops_damage_on_the_bar(acceleration):
    """Same steps past the AT2 peak (where the loop needs iterations): the accelerated
    loops end within the staggered tolerance of the plain one, and never below the
    previous step's damage."""
    path = np.array([0.5, 0.9, 1.1, 1.3]) * EPS_PEAK_AT2
    out = {}
    for acc in ("none", acceleration):
        P, D, _ = bar_problem("AT2", "history", "spectral")
        S = AlternateMinimisation(P, D, tol=1e-7, max_it=200, acceleration=acc, omega=1.4,
                                  depth=5)
        means, its = [], 0
        for e in path:
            P.set_load(float(e))
            lo_prev = damage_stats(D)[0]
            st = S.solve()
            D.commit()
            lo, hi, mean = damage_stats(D)
            assert lo >= lo_prev - 1e-12
            means.append(mean)
            its += st.staggered
        out[acc] = (np.array(means), its)
    assert np.allclose(out[acceleration][0], out["none"][0], rtol=0, atol=1e-6)


class EasyStep:
    """StepStats of an easy step that broke nothing."""
    staggered, broken_new = 1, 0


class FakeProblem:
    """What strain control drives, with the step's outcome given by `step(load)`."""

    def __init__(self, step, predict=None, restored=None):
        self.step, self.predict = step, predict
        self.restored = [] if restored is None else restored

    def solve_at(self, load):
        return self.step(load)

    def restore(self, state):
        self.restored.append(state)

    def predict_onset(self):
        return self.predict

    def intact_criterion(self, load):
        raise AssertionError("not used: the tests give the location")

    def can_debond(self):
        return True


def stepper(step, initial, predict=None, locate=None, save=lambda: None, restored=None):
    """(Stepper, StrainControl, StepController) over a FakeProblem; the onset is located
    by `locate(lo, hi, state)` when given."""
    problem = FakeProblem(step, predict, restored)
    path = StrainControl(problem, onset_refine=locate is not None or predict is not None,
                         onset_tol=1e-3)
    if locate is not None:
        path.locate = locate
    ctl = StepController(initial, 1e-7, 1e-2)
    return Stepper(ctl, path, save, problem.restore), path, ctl


def test_the_end_of_the_run_caps_a_step_without_shrinking_the_increment():
    calls = []
    st, _, ctl = stepper(lambda t: calls.append(t) or EasyStep(), 1e-3)
    t, _ = st.advance(0.0, cap=4e-4)
    assert t == pytest.approx(4e-4)
    assert ctl.inc == pytest.approx(1.5e-3)    # grown after an easy step, not capped
    t, _ = st.advance(t)
    assert t == pytest.approx(4e-4 + 1.5e-3)


def test_a_failed_onset_location_falls_back_to_the_plain_step():
    """The intact trial solves of the onset location may fail like any solve: the step is
    then taken as usual (and retried if it fails), never an uncaught error."""
    from pfpetsc.solvers.petsc_opts import SolverError

    def locate(lo, hi, state):
        raise SolverError("staggered loop", "max iterations", "trial")
    restored = []
    st, _, _ = stepper(lambda t: EasyStep(), 1e-3, locate=locate, save=lambda: "state",
                       restored=restored)
    t, _ = st.advance(0.0)
    assert t == pytest.approx(1e-3) and restored == ["state"]


def test_a_failed_step_to_the_located_onset_is_not_retried_at_the_same_load():
    from pfpetsc.solvers.petsc_opts import SolverError
    tried = []

    def step(t):
        tried.append(t)
        if abs(t - 1.0e-3 * 1.0005) < 1e-12:
            raise SolverError("displacement (SNES u_)", "DIVERGED_MAX_IT", "")
        return EasyStep()
    st, _, _ = stepper(step, 2e-3, locate=lambda lo, hi, s: 1.0e-3)
    t, _ = st.advance(0.0)
    assert tried[0] == pytest.approx(1.0005e-3)      # to just above the located onset
    assert t == pytest.approx(1e-3) and len(tried) == 2   # then the plain halved step
    t, _ = st.advance(t)
    assert tried[-1] != pytest.approx(1.0005e-3)      # never the failing load again


def test_a_failed_crossing_keeps_the_located_onset():
    """The step to the located onset fails (in the failure cascade); a later plain step
    crosses. The onset is still the located load (a property of the intact solves), and
    the crossing step's own load is reported apart."""
    from pfpetsc.solvers.petsc_opts import SolverError

    class Breaks:
        staggered, broken_new = 5, 3

    def step(t):
        if abs(t - 1.0e-3 * 1.0005) < 1e-12:
            raise SolverError("displacement (SNES u_)", "DIVERGED_LINE_SEARCH", "")
        return Breaks() if t > 1.0e-3 else EasyStep()
    st, path, _ = stepper(step, 2e-3, locate=lambda lo, hi, s: 1.0e-3)
    t, _ = st.advance(0.0)                     # failed at 1.0005e-3, then 1e-3: intact
    assert t == pytest.approx(1e-3) and not path.onset_found
    assert path.located_failed == pytest.approx(1e-3)
    t, stats = st.advance(t)                   # a plain step crosses
    assert stats.broken_new and path.onset_found and t > 1.0005e-3
    assert path.onset_located == pytest.approx(1e-3)
    assert path.onset_load(t) == pytest.approx(1.0005e-3)


def test_without_location_the_onset_is_the_crossing_load():
    _, path, _ = stepper(lambda t: EasyStep(), 1e-3)
    assert path.onset_located is None and path.onset_load(2.5e-3) == 2.5e-3


def test_a_failed_step_at_the_predicted_onset_is_not_retried_at_the_same_load():
    from pfpetsc.solvers.petsc_opts import SolverError
    tried = []

    def step(t):
        tried.append(t)
        if len(tried) == 1:
            raise SolverError("displacement (SNES u_)", "DIVERGED_MAX_IT", "")
        return EasyStep()
    # the predictor pins the target; the location finds no onset below it
    st, _, _ = stepper(step, 1e-3, predict=8e-4, locate=lambda lo, hi, s: None)
    t, _ = st.advance(0.0)
    assert tried[0] == pytest.approx(8e-4 * 1.0005)      # pinned by the predictor
    assert t == pytest.approx(5e-4)                      # then the plain halved step


def test_heartbeat_prints_a_long_solve_at_most_once_an_interval():
    from pfpetsc.solvers.staggered import Heartbeat
    now = [0.0]
    lines = []
    hb = Heartbeat(lines.append, interval=60.0, clock=lambda: now[0], load=lambda: 0.0164)
    for it, t in [(0, 0.0), (1, 20.0), (2, 30.0), (3, 61.0), (4, 100.0), (5, 122.0)]:
        now[0] = t
        hb(it, 0.05)
    assert lines == [
        "still iterating at load 0.0164: 3 staggered iterations, last damage change 0.05, "
        "1.0 min in this solve",
        "still iterating at load 0.0164: 5 staggered iterations, last damage change 0.05, "
        "2.0 min in this solve"]
    now[0] = 500.0
    hb(0, float("inf"))              # a new solve: its clock starts again
    now[0] = 530.0
    hb(1, 0.1)
    assert len(lines) == 2
    now[0] = 561.0
    hb(2, 0.1)
    assert lines[-1].endswith("2 staggered iterations, last damage change 0.1, "
                              "1.0 min in this solve")


@pytest.mark.mpi
def test_the_staggered_loop_reports_every_damage_update_to_its_progress_callback():
    P, D, _ = bar_problem("AT2", "history", "spectral")
    S = AlternateMinimisation(P, D, tol=1e-7, max_it=200, acceleration="none", omega=1.0,
                              depth=5)
    seen = []
    S.progress = lambda it, dd: seen.append((it, dd))
    P.set_load(float(1.1 * EPS_PEAK_AT2))
    st = S.solve()
    assert [it for it, _ in seen] == list(range(0, st.damage_its + 1))
    assert seen[0][1] == float("inf") and [dd for _, dd in seen[1:]] == st.dd
