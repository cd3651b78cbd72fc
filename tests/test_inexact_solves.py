"""Inexact intermediate u-solves of the staggered loop (newton.FORCING, issue 15): a solve
that only feeds the next damage update stops once its residual fell by the forcing term;
the solve whose u is accepted is exact, and the run's results are those of exact solves."""
import json
import os

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from pfpetsc.problem.run import run_scene
from pfpetsc.scene import load_scene
from pfpetsc.scene.params import Params
from pfpetsc.solvers.bounded import DAMAGE_FORCING
from pfpetsc.solvers.newton import FORCING, KSP_RTOL_FRACTION, NewtonSolver
from pfpetsc.solvers.staggered import AlternateMinimisation

from test_tolerances import _history, plate_msh, plate_params  # noqa: F401 (fixture)


def _residual_norm(sim) -> float:
    f = sim.disp.x.duplicate()
    sim.disp.residual(sim.disp.x, f)
    return f.norm()


def test_an_intermediate_solve_stops_at_the_forcing_term(plate_msh):
    """The factor of an undamaged solve reused after the damage changed (as in the
    staggered loop), the same initial guess: with a damage change `change` the solve stops
    once the residual fell by FORCING * change, with fewer CG iterations than the exact
    solve, which reaches the scale-aware tolerance; the tolerances are restored after it."""
    from pfpetsc.problem.simulation import Simulation
    sim = Simulation(plate_params(plate_msh))
    disp, solver = sim.disp, sim.disp.solver
    disp.set_load(2e-3)
    disp.solve()                                    # builds the factor, undamaged
    x0 = disp.x.copy()
    disp.d[:] = np.random.default_rng(1).uniform(0.0, 0.3, size=len(disp.d))
    rtols = (solver.snes.getTolerances()[0], solver.snes.getKSP().getTolerances()[0])
    change = 0.5
    results = {}
    for c in (change, 0.0):                         # the loose one first: it keeps the factor
        x0.copy(disp.x)
        r0 = _residual_norm(sim)
        l0, b0 = solver.stats["linear"], solver.pc.builds
        disp.solve(change=c)
        assert solver.pc.builds == b0               # on the old factor
        results[c] = (r0, _residual_norm(sim), solver.stats["linear"] - l0,
                      solver.snes.getTolerances()[1])
        assert (solver.snes.getTolerances()[0], solver.snes.getKSP().getTolerances()[0]) \
            == rtols
    (r0, exact, its_exact, atol), (r0b, loose, its_loose, _) = results[0.0], results[change]
    assert r0 == r0b and exact <= atol
    eta = FORCING * change
    assert loose <= eta * r0                        # the forcing term is met ...
    assert loose > 10 * atol                        # ... and no more than needed
    assert its_loose < its_exact
    # the linear u-problem of the hybrid split: one Newton step, CG to a tenth of eta
    assert loose <= 2 * KSP_RTOL_FRACTION * eta * r0


def test_an_intermediate_damage_update_stops_at_the_forcing_term(plate_msh):
    """The linear AT2-history d-solve from the same nonzero initial guess (the damage of a
    slightly lower load, so the initial residual is far below |b|): with a damage change
    `change` it stops once the residual fell by DAMAGE_FORCING * change of its initial
    residual, not of |b|, with fewer CG iterations than the exact solve; its tolerance
    restored."""
    from pfpetsc.problem.simulation import Simulation
    sim = Simulation(plate_params(plate_msh))
    dmg = sim.dmg
    solver = dmg.solver
    sim.disp.set_load(4e-3)
    sim.disp.solve()
    dmg.solve()                                    # d at 4e-3, exact
    dmg.commit()
    sim.disp.set_load(4.02e-3)
    sim.disp.solve()
    d0 = dmg.x.copy()
    assert d0.norm() > 0.0
    atol = solver.ksp.getTolerances()[1]
    change = 0.5
    out = {}
    for c in (change, 0.0):
        d0.copy(dmg.x)
        l0 = solver.stats["linear"]
        dmg.solve(change=c)
        out[c] = (solver._initial_norm(dmg.b, dmg.x), solver.stats["linear"] - l0)
        assert solver.ksp.getTolerances()[1] == atol
    assert solver.ksp.getNormType() == PETSc.KSP.NormType.PRECONDITIONED   # Jacobi's
    r0 = solver._initial_norm(dmg.b, d0)
    zero = d0.duplicate()
    zero.zeroEntries()
    eta = DAMAGE_FORCING * change
    assert r0 < 0.1 * solver._initial_norm(dmg.b, zero)   # |r0| << |b|: the test can tell
    assert out[change][0] <= eta * r0
    assert out[change][0] > 100 * out[0.0][0]
    assert out[change][1] < out[0.0][1]


def test_forcing_zero_makes_every_solve_exact(plate_msh):
    """-u_forcing 0: the setting of the forcing test above (an old factor, the damage
    changed), where the default forcing stops early, gives an exact solve."""
    from pfpetsc.problem.simulation import Simulation
    db = PETSc.Options()
    db["u_forcing"] = "0"
    try:
        sim = Simulation(plate_params(plate_msh))
    finally:
        db.delValue("u_forcing")
    disp = sim.disp
    disp.set_load(2e-3)
    disp.solve()
    disp.d[:] = np.random.default_rng(1).uniform(0.0, 0.3, size=len(disp.d))
    b0 = disp.solver.pc.builds
    disp.solve(change=0.5)
    assert disp.solver.pc.builds == b0                     # on the old factor
    assert _residual_norm(sim) <= disp.solver.snes.getTolerances()[1]


def test_tolerances_are_restored_when_a_loose_solve_fails(plate_msh, monkeypatch):
    from pfpetsc.problem.simulation import Simulation
    from pfpetsc.solvers.petsc_opts import SolverError
    sim = Simulation(plate_params(plate_msh))
    solver = sim.disp.solver
    rtols = (solver.snes.getTolerances()[0], solver.snes.getKSP().getTolerances()[0])
    seen = []

    def fail(x):
        solver._set_tolerances(x)
        seen.append(solver.snes.getTolerances()[0])
        raise SolverError("displacement (SNES u_)", "DIVERGED_TEST", "")

    monkeypatch.setattr(solver, "_solve_checked", fail)
    sim.disp.set_load(2e-3)
    with pytest.raises(SolverError):
        solver.solve(sim.disp.x, change=0.5)
    assert seen == [FORCING * 0.5]                         # it was loose ...
    assert (solver.snes.getTolerances()[0], solver.snes.getKSP().getTolerances()[0]) \
        == rtols                                           # ... and is exact again


def test_the_accepted_u_solve_of_every_step_is_exact(plate_msh, tmp_path, monkeypatch):
    """Every converged staggered solve ended with an exact u-solve (change 0) and
    its intermediate solves had the damage change of their step (>= the staggered
    tolerance; the first of a step exactly that)."""
    calls = []
    solve = NewtonSolver.solve

    def spy(self, x, change=0.0):
        calls.append(change)
        return solve(self, x, change)

    ends = []
    stag = AlternateMinimisation.solve

    def spy_loop(self, stop=None):
        st = stag(self, stop)
        ends.append((st.converged, len(calls), self.tol))
        return st

    monkeypatch.setattr(NewtonSolver, "solve", spy)
    monkeypatch.setattr(AlternateMinimisation, "solve", spy_loop)
    assert run_scene(plate_params(plate_msh, steps=4), tmp_path / "o", verbosity=0) == 0
    assert len(ends) >= 4 and all(c for c, _, _ in ends)
    start = 0
    for _, n, tol in ends:
        step = calls[start:n]
        assert step[-1] == 0.0
        assert step[0] == tol or len(step) == 1
        assert all(c >= tol for c in step[:-1])
        start = n
    assert any(c > 0.0 for c in calls)



# ------------------------------------------------ periodic cells: macro strains and contact
def _mixed_cell():
    """A 6-fiber periodic cell under eps_xx with eps_yy, gamma_xy free, solved exactly at
    eps_xx = 1e-2; then the damage changed (the spectral split: the macro loop is
    nonlinear; the damage is random per rank, so this runs serially). Returns the problem
    and its state before the damage change."""
    from test_periodic import local_mesh, problem, small_mesh
    from scenes import params
    from pfpetsc.problem.loading import Loading
    dp = problem(local_mesh(small_mesh()), params({"materials.matrix.fracture": True}),
                 Loading((1e-2, 0.0, 0.0), (True, False, False)))
    dp.set_load(1.0)
    dp.solve()
    state = (dp.x.copy(), dp.free_strain.copy())
    dp.d[:] = np.random.default_rng(0).uniform(0.0, 0.6, size=len(dp.d))
    return dp, state


def _restore(dp, state):
    state[0].copy(dp.x)
    dp.free_strain[:] = state[1]
    dp._apply_macro()


def _free_stress(dp):
    s = dp.homogenized_stress()
    return float(np.linalg.norm(s[1:])), float(np.linalg.norm(s))


def test_an_intermediate_mixed_solve_stops_the_macro_loop_at_the_forcing_term():
    """The free macro strains of an intermediate solve: the loop stops once the free
    stresses fell by FORCING * change from their value after the first u-solve, with fewer
    corrections than the exact solve, which reaches MACRO_RTOL."""
    from pfpetsc.problem.displacement import MACRO_RTOL
    dp, state = _mixed_cell()
    change = 0.5
    _restore(dp, state)
    dp._solve_contact(change)              # the loop's first u-solve, at the old strains
    sf0, _ = _free_stress(dp)
    out = {}
    for c in (change, 0.0):
        _restore(dp, state)
        m0 = dp.macro_passes
        dp.solve(change=c)
        out[c] = (dp.macro_passes - m0, *_free_stress(dp))
    (p_loose, sf_loose, s_loose), (p_exact, sf_exact, s_exact) = out[change], out[0.0]
    assert sf_exact <= MACRO_RTOL * s_exact
    assert sf_loose <= FORCING * change * sf0                # the forcing term is met ...
    assert sf_loose > 100 * MACRO_RTOL * s_loose             # ... and no more than needed
    assert 1 <= p_loose < p_exact


def test_forcing_zero_makes_the_mixed_solve_exact():
    from pfpetsc.problem.displacement import MACRO_RTOL
    db = PETSc.Options()
    db["u_forcing"] = "0"
    try:
        dp, state = _mixed_cell()
    finally:
        db.delValue("u_forcing")
    _restore(dp, state)
    dp.solve(change=0.5)
    sf, s = _free_stress(dp)
    assert sf <= MACRO_RTOL * s


def test_a_slow_intermediate_macro_loop_iterates_the_contact_set_again(monkeypatch):
    """A condensed tangent 10 times too stiff (each correction a tenth of Newton's): after
    MACRO_LOOSE_CONTACT_PASSES corrections on a once-updated contact set, the remaining
    ones iterate it to a fixed point; the loop still meets its forcing term."""
    from pfpetsc.problem.displacement import MACRO_LOOSE_CONTACT_PASSES, DisplacementProblem
    dp, state = _mixed_cell()
    tangent = DisplacementProblem._condensed_tangent
    monkeypatch.setattr(DisplacementProblem, "_condensed_tangent",
                        lambda self: 10.0 * tangent(self))
    calls = []
    contact = DisplacementProblem._solve_contact

    def spy(self, change=0.0, fixed_point=False):
        calls.append(fixed_point)
        return contact(self, change, fixed_point)

    monkeypatch.setattr(DisplacementProblem, "_solve_contact", spy)
    _restore(dp, state)
    m0 = dp.macro_passes
    dp.solve(change=0.5)
    passes = dp.macro_passes - m0
    assert passes > MACRO_LOOSE_CONTACT_PASSES
    assert calls == [False] * (1 + MACRO_LOOSE_CONTACT_PASSES) + \
        [True] * (passes - MACRO_LOOSE_CONTACT_PASSES)


def _contact_solves(forcing=None) -> dict:
    """A compressed cell whose interface points all start on the open branch, solved as an
    intermediate (change 0.5) and as an exact solve from the same state: per change, the
    SNES solves it took and the closed points it left (the set of its own gaps)."""
    from test_periodic import local_mesh, problem, small_mesh
    from scenes import params
    from pfpetsc.problem.loading import Loading
    db = PETSc.Options()
    if forcing is not None:
        db["u_forcing"] = forcing
    try:
        dp = problem(local_mesh(small_mesh()), params({"materials.matrix.fracture": False}),
                     Loading((-1e-2, 0.0, 0.0), (True, True, True)))
    finally:
        if forcing is not None:
            db.delValue("u_forcing")
    dp.set_load(1.0)
    x0 = dp.x.copy()
    out = {}
    for c in (0.5, 0.0):
        x0.copy(dp.x)
        dp.closed[:] = False
        s0 = dp.solver.stats["solves"]
        dp.solve(change=c)
        gn, _ = dp.coh.gaps(dp.u)
        assert np.array_equal(dp.closed, gn < 0.0)
        out[c] = (dp.solver.stats["solves"] - s0,
                  MPI.COMM_WORLD.allreduce(int(dp.closed.sum())))
    assert out[0.0][1] > 0                              # the test closes points
    return out


@pytest.mark.mpi
def test_an_intermediate_solve_updates_the_contact_set_once():
    """The exact solve iterates the contact active set to a fixed point (several
    u-solves); an intermediate one solves once and hands the set its gaps give to the next
    solve."""
    out = _contact_solves()
    assert out[0.5][0] == 1 and out[0.5][1] > 0
    assert out[0.0][0] >= 2


@pytest.mark.mpi
def test_forcing_zero_iterates_the_contact_set_in_every_solve():
    out = _contact_solves("0")
    assert out[0.5] == out[0.0] and out[0.0][0] >= 2


# the paper benchmark's cell, coarse: debond onset and growth over four steps, then kink
# and matrix crack in one step of ~100 staggered iterations, where the loose intermediate
# solves matter most
CELL = ["mesh.h_fine=0.003", "output.fields=false", "output.plots=false"]


@pytest.mark.mpi
def test_inexact_solves_give_the_results_of_exact_ones(tmp_path_factory):
    """The coarse benchmark with exact solves (-u_forcing 0 -d_forcing 0) and with the
    default forcing: the same onset, angles and curve, the crack runs in both (an absolute
    tolerance of the force scale instead of a relative reduction had let such solves
    return their initial guess and the loop converge before the matrix crack ran), with
    fewer Newton iterations."""
    from scenes import shared_dir
    p = Params.from_scene(load_scene(None, CELL))
    out = {}
    db = PETSc.Options()
    for f in ("0", "default"):
        out[f] = shared_dir(tmp_path_factory, f"forcing{f}")
        if f != "default":
            db["u_forcing"] = db["d_forcing"] = f
        try:
            assert run_scene(p, out[f], verbosity=0) == 0
        finally:
            for k in ("u_forcing", "d_forcing"):
                if db.hasName(k):
                    db.delValue(k)
    MPI.COMM_WORLD.Barrier()                # rank 0 writes summary.json last
    s = {f: json.load(open(os.path.join(out[f], "summary.json"))) for f in out}
    h = {f: _history(out[f]) for f in out}
    assert s["default"]["onset_stress"] == pytest.approx(s["0"]["onset_stress"], rel=1e-6)
    for key in ("debond_angle_deg", "kink_angle_deg", "steps"):
        assert s["default"][key] == s["0"][key], key
    # the curve within 1e-4: measured 1.7e-5 at most (the steps of the debond growth), a
    # third of what the staggered tolerance itself moves it (1e-3 against 1e-4: 5e-5)
    for a, b in zip(h["0"], h["default"]):
        assert float(b["stress_x"]) == pytest.approx(float(a["stress_x"]), rel=1e-4)
    for f in out:      # the matrix crack ran: the stress dropped to a few % of the peak
        assert float(h[f][-1]["stress_x"]) < 0.1 * s[f]["peak_stress"]
    newton = {f: sum(int(r["newton"]) for r in h[f]) for f in out}
    assert newton["default"] < 0.8 * newton["0"]


def test_a_tangent_solve_that_fails_on_a_reused_factor_is_repeated_on_a_fresh_one():
    """The condensed tangent after the damage changed, on the factor of the undamaged
    state, with CG capped at 3 iterations: the first solve fails on the old factor, is
    repeated once on one built from the current Jacobian and converges; the second
    component's solve runs on that factor at once; the tangent is that of an exact solve."""
    dp, state = _mixed_cell()
    solver = dp.solver
    ksp = solver.snes.getKSP()
    _restore(dp, state)
    r0, b0 = solver.stats["retries"], solver.pc.builds
    max_it = ksp.getTolerances()[3]
    ksp.setTolerances(max_it=3)
    try:
        S = dp._condensed_tangent()
    finally:
        ksp.setTolerances(max_it=max_it)
    assert solver.stats["retries"] == r0 + 1
    assert solver.pc.builds == b0 + 1
    ref = dp._condensed_tangent()                    # on the fresh factor, uncapped
    assert np.allclose(S, ref, rtol=1e-5, atol=1e-9 * np.abs(ref).max())
