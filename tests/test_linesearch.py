"""The energy line search of the u Newton solve: convex C¹ potentials with kinks, where
backtracking on the residual norm stalls, against closed forms and exact minimizers."""
import numpy as np
import pytest
from petsc4py import PETSc

from pfpetsc.solvers.linesearch import CURVATURE, EnergyLineSearch, ResidualProbe
from pfpetsc.solvers.petsc_opts import set_defaults

KC, KT = 1.0, 1e-6  # compression / tension stiffness: a nearly broken bar in tension


class Chain:
    """Bars 0-x1-...-xn-delta with stiffness KC in compression and KT in tension, springs g
    to the ground at rest positions z: E(x) = Σ ½k(ε)ε² + ½g|x - z|², convex and C¹, with the
    tangent jumping by 1e6 where a bar changes sign, as next to a broken element."""

    def __init__(self, n=40, delta=5.0, g=1e-3, seed=0, kt=KT):
        self.n, self.delta, self.g, self.kt = n, delta, g, kt
        self.z = np.random.default_rng(seed).normal(size=n)

    def strains(self, x):
        return np.diff(np.concatenate([[0.0], x, [self.delta]]))

    def stiff(self, e):
        return np.where(e < 0, KC, self.kt)

    def grad(self, x):
        e = self.strains(x)
        s = self.stiff(e) * e
        return s[:-1] - s[1:] + self.g * (x - self.z)

    def hess_for(self, k):
        return (np.diag(k[:-1] + k[1:] + self.g) - np.diag(k[1:-1], 1) - np.diag(k[1:-1], -1))

    def hess(self, x):
        return self.hess_for(self.stiff(self.strains(x)))

    def energy(self, x):
        e = self.strains(x)
        return 0.5 * np.sum(self.stiff(e) * e * e) + 0.5 * self.g * np.sum((x - self.z) ** 2)

    def minimizer_for_signs(self, k):
        """The minimizer of the quadratic with the bar stiffnesses k held fixed."""
        rhs = self.g * self.z
        rhs[-1] += k[-1] * self.delta
        return np.linalg.solve(self.hess_for(k), rhs)


def _solve(chain, prefix, energy_ls, x0=None, affine=False):
    n = chain.n
    x = PETSc.Vec().createSeq(n)
    f = x.duplicate()
    A = PETSc.Mat().createDense([n, n], comm=PETSc.COMM_SELF)
    A.setUp()
    count = {"residuals": 0}

    def evaluate(xv, fv):
        count["residuals"] += 1
        fv.setArray(chain.grad(xv.getArray(readonly=True)))

    probe = ResidualProbe(evaluate, f)

    def residual(snes, xv, fv):
        if not probe.take(xv, fv):
            evaluate(xv, fv)

    def jacobian(snes, xv, J, P):
        J.setValues(range(n), range(n), chain.hess(xv.getArray(readonly=True)))
        J.assemble()

    snes = PETSc.SNES().create(PETSc.COMM_SELF)
    snes.setOptionsPrefix(prefix)
    snes.setFunction(residual, f)
    snes.setJacobian(jacobian, A)
    opts = PETSc.Options(prefix)
    for k, v in {"snes_linesearch_type": "basic" if energy_ls else "bt", "ksp_type": "preonly",
                 "pc_type": "lu", "snes_max_it": 200, "snes_atol": 1e-10, "snes_rtol": 1e-12,
                 "snes_stol": 1e-14}.items():
        opts[k] = v
    ls = None
    if energy_ls:
        ls = EnergyLineSearch(f, probe, jacobian=A if affine else None)
        snes.setLineSearchPreCheck(ls)
    snes.setFromOptions()
    energies = []
    snes.setMonitor(lambda s, it, fn: energies.append(chain.energy(x.getArray(readonly=True))))
    x.setArray(np.zeros(n) if x0 is None else x0)
    snes.solve(None, x)
    out = {"reason": snes.getConvergedReason(), "its": snes.getIterationNumber(),
           "x": x.getArray().copy(), "energies": np.array(energies), "ls": ls, **count}
    for k in list(opts.getAll()):
        if k.startswith(prefix):
            opts.delValue(k[len(prefix):])
    return out


def test_chain_that_stalls_backtracking_is_solved_to_the_exact_minimizer():
    chain = Chain()
    bt = _solve(chain, "lsbt_", energy_ls=False)
    # the failure this line search exists for: bt on ||F|| gives up far from the solution
    assert bt["reason"] <= 0
    assert np.linalg.norm(chain.grad(bt["x"])) > 1e-4

    en = _solve(chain, "lsen_", energy_ls=True)
    assert en["reason"] > 0 and en["its"] <= 15
    x = en["x"]
    assert np.linalg.norm(chain.grad(x)) < 1e-10
    # independent: the quadratic with the solution's sign pattern has the same minimizer,
    # so the gradient vanishes exactly there (the global minimizer of a convex potential)
    k = chain.stiff(chain.strains(x))
    assert np.unique(k).size == 2  # both regimes are active: a real kink problem
    np.testing.assert_allclose(x, chain.minimizer_for_signs(k), rtol=1e-9, atol=1e-9)
    # a descent method on E: the energy never rises
    E = en["energies"]
    assert np.all(np.diff(E) <= 1e-12 * abs(E[0]))
    assert en["ls"].stats["shortened"] > 0 and en["ls"].stats["not_descent"] == 0


def test_full_newton_step_on_a_quadratic_costs_no_extra_residual():
    chain = Chain(kt=KC)  # one stiffness: E is quadratic, Newton converges in one step
    bt = _solve(chain, "lsq0_", energy_ls=False)
    en = _solve(chain, "lsq1_", energy_ls=True)
    assert bt["reason"] > 0 and en["reason"] > 0 and en["its"] == bt["its"] == 1
    # the probe at lambda = 1 is the residual the SNES needs next: handed over, not redone
    assert en["residuals"] == bt["residuals"]
    assert en["ls"].stats["shortened"] == 0 and en["ls"].stats["extra_residuals"] == 0
    np.testing.assert_allclose(en["x"], bt["x"], rtol=1e-12, atol=1e-12)


def test_affine_probe_is_the_residual_update_by_the_jacobian():
    """On a quadratic (affine residual) the probe at x - y is F(x) - J y: the same step and
    solution as with the residual evaluated there, one residual fewer per Newton step."""
    chain = Chain(kt=KC)
    en = _solve(chain, "lsa0_", energy_ls=True)
    af = _solve(chain, "lsa1_", energy_ls=True, affine=True)
    assert af["reason"] > 0 and af["its"] == en["its"] == 1
    assert af["residuals"] == en["residuals"] - 1
    np.testing.assert_allclose(af["x"], en["x"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(af["x"], chain.minimizer_for_signs(np.full(chain.n + 1, KC)),
                               rtol=1e-10, atol=1e-10)


def test_overshooting_step_is_cut_to_the_minimizer_along_it():
    # E(x) = ½k(x)x² - b x with k = KT for x > 0, KC for x < 0; from x = 1 on the soft
    # side, Newton aims ~1000 past the minimizer x* = b/KC = -1e-3
    b = -1e-3

    def grad(v):
        return (KC if v < 0 else KT) * v - b

    x = PETSc.Vec().createSeq(1)
    f, y = x.duplicate(), x.duplicate()
    x.set(1.0)
    f.set(grad(1.0))
    y.set(grad(1.0) / KT)  # J y = F with the soft tangent
    probe = ResidualProbe(lambda xv, fv: fv.set(grad(xv.getArray(readonly=True)[0])), f)
    ls = EnergyLineSearch(f, probe)
    slope0 = -f.dot(y)
    assert ls(x, y) is True
    xnew = 1.0 - y.getArray()[0]
    # |φ'(λ)| = |F(x - λy)|·|y0| <= c|φ'(0)|: the new point is within that of x*
    y0 = grad(1.0) / KT
    assert abs(grad(xnew)) * y0 <= CURVATURE * abs(slope0) * (1 + 1e-12)
    assert abs(xnew - b / KC) <= CURVATURE * abs(slope0) / (KC * y0)
    assert ls.stats["shortened"] == 1 and ls.stats["unresolved"] == 0
    assert ls.stats["extra_residuals"] <= 4


def test_probe_hands_over_only_the_point_it_evaluated_and_only_once():
    calls = []
    x = PETSc.Vec().createSeq(3)
    f = x.duplicate()
    probe = ResidualProbe(lambda xv, fv: (calls.append(1), fv.setArray(2 * xv.getArray())), f)
    x.setArray([1.0, 2.0, 3.0])
    probe.probe(x)
    other = x.copy()
    other.setValue(1, 2.0 + 1e-15)
    out = x.duplicate()
    assert not probe.take(other, out)  # a different point, even by one ulp
    probe.probe(x)
    x.setValue(0, 5.0)  # the caller's vector changing after the probe does not matter
    x.setValue(0, 1.0)
    assert probe.take(x, out)
    np.testing.assert_array_equal(out.getArray(), [2.0, 4.0, 6.0])
    assert not probe.take(x, out)  # consumed: any other evaluation may follow
    probe.probe(x)
    probe.forget()  # the frozen state changed
    assert not probe.take(x, out)
    assert len(calls) == 3


def test_later_defaults_replace_earlier_defaults_but_not_user_values():
    opts = PETSc.Options()
    set_defaults("dflt_", {"a": 1, "b": "bt"})
    set_defaults("dflt_", {"a": 2, "b": "basic"})
    assert opts.getInt("dflt_a") == 2 and opts.getString("dflt_b") == "basic"
    opts["dflt_a"] = 7  # given by the user (scene, command line) in between
    set_defaults("dflt_", {"a": 3})
    assert opts.getInt("dflt_a") == 7
    opts["dflt_c"] = "mine"
    set_defaults("dflt_", {"c": "default"})
    assert opts.getString("dflt_c") == "mine"
    for k in ("a", "b", "c"):
        opts.delValue("dflt_" + k)


@pytest.mark.mpi
def test_displacement_solve_same_with_energy_and_backtracking_line_search():
    """Where bt converges, the energy line search gives the same u (1 and 2 ranks), on a
    nearly broken damage field; each choice also sets its own line-search default. The
    u are compared in the mesh's natural numbering: each problem is distributed anew,
    and PT-Scotch need not give the same partition twice in one process (measured on 4
    ranks: 387 against 384 local dofs)."""
    from mpi4py import MPI
    from pfpetsc.output.gather import gather_vertex_field
    from test_solver_reuse import _smooth_damage, problem_with_options

    opts = PETSc.Options()
    results, searches = {}, 0
    for energy in (False, True, False):
        P, lm = problem_with_options({"u_energy_linesearch": "true" if energy else "false"})
        assert opts.getString("u_snes_linesearch_type") == ("basic" if energy else "bt")
        assert (P.solver.linesearch is not None) == energy
        _smooth_damage(P, lm, 0.999)
        P.set_load(0.02)
        assert P.solve() >= 1
        results[energy] = gather_vertex_field(lm, P.V.vertex_values(P.u))
        if energy:
            searches = P.solver.linesearch.stats["searches"]
    assert searches > 0  # the energy line search did run
    comm = MPI.COMM_WORLD
    close = None
    if comm.Get_rank() == 0:
        a, b = np.asarray(results[True]), np.asarray(results[False])
        close = bool(np.linalg.norm(a - b) <= 1e-7 * np.linalg.norm(b))
    assert comm.bcast(close, root=0)


@pytest.mark.mpi
def test_probe_refuses_on_every_rank_when_one_rank_differs():
    comm = PETSc.COMM_WORLD
    x = PETSc.Vec().createMPI(4 * comm.getSize() + 1, comm=comm)
    x.setArray(np.arange(x.getLocalSize(), dtype=float))
    f = x.duplicate()
    probe = ResidualProbe(lambda xv, fv: xv.copy(fv), f)
    probe.probe(x)
    # only the last rank's part differs; every rank makes the same PETSc calls (a Vec
    # touched on one rank only left PETSc 3.18's garbage lists unequal, and PetscFinalize
    # then waited forever in PetscGarbageCleanup)
    vals = np.arange(x.getLocalSize(), dtype=float)
    vals[0] += float(comm.getRank() == comm.getSize() - 1)
    y = x.duplicate()
    y.setArray(vals)
    out = x.duplicate()
    assert not probe.take(y, out)  # on every rank: the residual is assembled collectively
    probe.probe(x)
    assert probe.take(x.copy(), out)
    np.testing.assert_array_equal(out.getArray(), x.getArray())


def test_own_options_are_read_with_petsc_spellings_and_refused_otherwise():
    from pfpetsc.solvers.petsc_opts import OptionError, get_bool, get_int
    opts = PETSc.Options()
    assert get_bool("own_", "energy_linesearch", True) is True  # absent: the default
    for raw, want in (("no", False), ("0", False), ("off", False), ("TRUE", True), ("", True)):
        opts["own_energy_linesearch"] = raw
        assert get_bool("own_", "energy_linesearch", not want) is want, raw
    opts["own_energy_linesearch"] = "maybe"
    with pytest.raises(OptionError, match="-own_energy_linesearch 'maybe'"):
        get_bool("own_", "energy_linesearch", True)
    opts["own_pc_rebuild_its"] = "4"
    assert get_int("own_", "pc_rebuild_its", 8) == 4
    opts["own_pc_rebuild_its"] = "4.5"
    with pytest.raises(OptionError, match="integer"):
        get_int("own_", "pc_rebuild_its", 8)
    opts.delValue("own_energy_linesearch")
    opts.delValue("own_pc_rebuild_its")
