"""Scale-aware stopping tests of the u-solve and the precomputed element matrices of the
isotropic splits (issue 15), on a scene without fibers: a plate with a hole."""
import csv
import os
import sys

import numpy as np
import pytest

from pfpetsc.scene import scene_from_dict
from pfpetsc.scene.params import Params
from pfpetsc.solvers.newton import ATOL_REL, ROUNDOFF, scaled_atol
from scenes import damage_hessian_paths

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "meshes"))
import plate_with_hole  # noqa: E402

# the plate (E = 210 GPa, Gc = 2.7 N/mm, l = 0.024 mm), coarse
PLATE = {"E": 210e3, "nu": 0.3, "Gc": 2.7, "l": 0.024}


@pytest.fixture(scope="module")
def plate_msh(tmp_path_factory):
    path = tmp_path_factory.mktemp("plate") / "plate.msh"
    plate_with_hole.make(path, 0.05)
    return str(path)


def plate_params(msh, scale=1.0, split="hybrid", steps=3, inc=2e-3, **extra):
    """The plate scene with every force scaled by `scale` (E and Gc: stresses, reactions
    and energies scale with it, the damage does not)."""
    sets = {"geometry.kind": "msh", "geometry.msh": msh, "geometry.symmetry": "full",
            "materials.matrix.E": PLATE["E"] * scale, "materials.matrix.nu": PLATE["nu"],
            "materials.matrix.Gc": PLATE["Gc"] * scale, "materials.matrix.l": PLATE["l"],
            "model.split": split, "loading.max_strain": steps * inc,
            "loading.initial_step": inc, "loading.max_step": inc, "loading.stop_drop": 1.0,
            "loading.onset_refine": False, "solver.acceleration": "none",
            "output.fields": False, "output.plots": False}
    sets.update(extra)
    return Params.from_scene(scene_from_dict({}, overrides=sets))


def test_scaled_atol_is_relative_with_a_round_off_floor():
    assert scaled_atol(2.0) == pytest.approx(2.0 * ATOL_REL)
    assert scaled_atol(3.0, rel=1e-20) == pytest.approx(3.0 * ROUNDOFF)
    assert 0.0 < scaled_atol(0.0) < 1e-200


@pytest.mark.parametrize("split", ["none", "hybrid"])
def test_isotropic_split_element_matrices_equal_the_kernel_tangent(plate_msh, split):
    from pfpetsc.problem.simulation import Simulation
    sim = Simulation(plate_params(plate_msh, split=split))
    b = sim.disp.bulk
    rng = np.random.default_rng(0)
    u = rng.normal(scale=1e-3, size=b.nloc)
    d = rng.uniform(0.0, 0.9, size=len(sim.disp.d))
    _, C = b._stress_tangent(u, d)
    ref = b.element_matrices(C)
    fast = b._k0() * b.degradation(d)
    assert np.max(np.abs(fast - ref)) <= 1e-13 * np.max(np.abs(ref))


def test_plate_jacobians_add_in_place_and_equal_per_element_insertion(plate_msh):
    """The plate (no cohesive cells) on one rank: the u- and d-operators' scatters write
    into the matrices' value arrays, and the matrices equal those of per-element
    insertion."""
    from petsc4py import PETSc
    from pfpetsc.fem.scatter import add_element_matrices
    from pfpetsc.problem.simulation import Simulation
    if PETSc.COMM_WORLD.getSize() != 1:
        pytest.skip("in place on one rank only")
    sim = Simulation(plate_params(plate_msh))
    P, b = sim.disp, sim.disp.bulk
    rng = np.random.default_rng(2)
    P.d[:] = rng.uniform(0.0, 0.9, size=len(P.d))
    x = P.A.createVecRight()
    for _ in range(2):                   # the first assembly decides, the second writes
        P.jacobian(x, P.A)
    assert b.scatter._mat_order(P.A) is not None
    ref = P.A.duplicate()
    ref.zeroEntries()
    I, J = np.triu_indices(6)
    Ku = b._k0() * b.degradation(P.d)
    K = np.zeros((len(b.area), 6, 6))
    K[:, I, J] = Ku.T
    K[:, J, I] = Ku.T
    add_element_matrices(ref, b.dofs, K)
    ref.assemble()
    ref.axpy(-1.0, P.A)
    assert ref.norm() <= 1e-13 * P.A.norm()
    D = sim.dmg
    _, general = damage_hessian_paths(D, rng)
    assert D.op.scatter._mat_order(D.A) is not None
    general.axpy(-1.0, D.A)
    assert general.norm() <= 1e-13 * D.A.norm()


def _history(out):
    with open(os.path.join(out, "history.csv")) as f:
        return [r for r in csv.DictReader(f) if int(r["step"]) > 0]


@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_the_run_does_not_depend_on_the_force_units(plate_msh, tmp_path, scale):
    """E and Gc times `scale`: the same iterations (staggered, Newton, CG) at every step,
    the damage the same and the stresses scaled. A fixed absolute tolerance fails this:
    at 1e6 it sits below the residual's round-off, at 1e-6 it accepts the initial guess."""
    from pfpetsc.problem.run import run_scene
    rows = {}
    for s in (1.0, scale):
        out = tmp_path / f"s{s:g}"
        assert run_scene(plate_params(plate_msh, scale=s), out, verbosity=0) == 0
        rows[s] = _history(out)
    ref, other = rows[1.0], rows[scale]
    assert len(ref) == len(other) == 3
    for a, b in zip(ref, other):
        for key in ("staggered", "newton", "linear"):
            assert a[key] == b[key], (key, a[key], b[key])
        assert float(b["stress_x"]) == pytest.approx(scale * float(a["stress_x"]), rel=1e-7)
        assert float(b["max_damage"]) == pytest.approx(float(a["max_damage"]), rel=1e-7)
    assert float(ref[-1]["max_damage"]) > 0.05   # the damage did evolve


# ------------------------------------------------------- switching CHOLMOD / MUMPS factor
def test_switching_factor_modes():
    """CHOLMOD reused while factors live long; refactoring with MUMPS at every update once
    a factor lived SHORT_LIFE updates or fewer; back when a probe reuse needs few CG
    iterations; renew = a new solver."""
    from petsc4py import PETSc
    from pfpetsc.solvers.switching import PROBE_EVERY, PROBE_ITS, SHORT_LIFE, SwitchingCholesky
    P = PETSc.Mat().createAIJ([4, 4], nnz=1, comm=PETSc.COMM_SELF)
    for i in range(4):
        P.setValue(i, i, 2.0)
    P.assemble()
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOperators(P, P)
    ksp.setType("cg")
    ksp.getPC().setType("cholesky")
    ksp.getPC().setFactorSolverType("cholmod")
    sw = SwitchingCholesky(ksp, "t_")

    def serve(updates):          # the factor serves `updates` updates, then a rebuild
        for _ in range(updates - 1):
            assert not sw.force(1)
            sw.reused()
        sw.rebuilt()

    sw.rebuilt()
    assert sw.active == "cholmod"
    serve(SHORT_LIFE + 1)                   # a long life: still CHOLMOD reuse
    assert (sw.active, sw.burst) == ("cholmod", False)
    serve(SHORT_LIFE)                       # a short one: burst mode
    assert (sw.active, sw.burst) == ("mumps", True)
    def burst_until_probe():
        for _ in range(PROBE_EVERY - 1):    # burst: every update rebuilds ...
            assert sw.force(1)
            sw.rebuilt()
            assert sw.active == "mumps"
        assert not sw.force(1)              # ... except the probe, which reuses
        sw.reused()

    burst_until_probe()
    assert sw.force(PROBE_ITS + 5)          # the old factor was bad: stay in burst
    sw.rebuilt()
    assert sw.active == "mumps"
    burst_until_probe()
    assert sw.force(PROBE_ITS)              # the old factor was good: back to CHOLMOD
    sw.rebuilt()
    assert (sw.active, sw.burst) == ("cholmod", False)
    assert sw.bursts == 1
    sw.renew()
    sw.rebuilt()
    assert (sw.active, sw.burst) == ("cholmod", False)
    b = P.createVecLeft()
    b.set(1.0)
    x = b.duplicate()
    for package in ("mumps", "cholmod"):    # each package, swapped into the KSP, solves
        sw._use(package)
        assert ksp.getPC().getFactorSolverType() == package
        x.set(0.0)
        ksp.solve(b, x)
        assert np.allclose(x.getArray(), 0.5)


def _run(params, out):
    from pfpetsc.problem.run import Run, standard_observers
    run = Run(params, str(out), standard_observers(0), verbosity=0)
    assert run.execute() == 0
    return run


def test_switching_factor_only_up_to_its_size_cap():
    """One rank, the default CHOLMOD factor: the switching factor up to SWITCH_MAX_DOFS
    rows, one CHOLMOD factor above (its second factor would double the memory where it was
    not measured to win); -<prefix>pc_switch decides at any size; never on 2 ranks, nor
    without reuse or with a preconditioner the user chose."""
    from petsc4py import PETSc
    from pfpetsc.solvers.newton import use_switching
    from pfpetsc.solvers.switching import SWITCH_MAX_DOFS
    from pfpetsc.solvers.petsc_opts import set_defaults
    db = PETSc.Options()
    pre = "swcap_"
    # the solver's defaults, not the user's choice
    set_defaults(pre, {"pc_type": "cholesky", "pc_factor_mat_solver_type": "cholmod"})
    try:
        assert use_switching(pre, 1, True, SWITCH_MAX_DOFS)
        assert not use_switching(pre, 1, True, SWITCH_MAX_DOFS + 1)
        assert not use_switching(pre, 2, True, 1000)
        assert not use_switching(pre, 1, False, 1000)
        db[pre + "pc_switch"] = "true"
        assert use_switching(pre, 1, True, 10 * SWITCH_MAX_DOFS)
        db[pre + "pc_switch"] = "false"
        assert not use_switching(pre, 1, True, 1000)
        db.delValue(pre + "pc_switch")
        db[pre + "pc_factor_mat_solver_type"] = "mumps"      # the user's choice
        assert not use_switching(pre, 1, True, 1000)
    finally:
        set_defaults(pre, {})
        for k in ("pc_type", "pc_factor_mat_solver_type", "pc_switch"):
            db.delValue(pre + k)


def test_switching_factor_gives_the_plain_factor_results(plate_msh, tmp_path, monkeypatch):
    """Through the plate's crack step (1 rank), for the u- and (on a factor here) the
    d-solve: MUMPS refactoring takes over while factors live short and CHOLMOD comes back;
    the curve is the one of CHOLMOD alone. Exact solves (-u_forcing / -d_forcing 0): the
    inexact intermediate ones need so few CG iterations on old factors that this coarse
    crack step no longer makes factors short-lived."""
    from petsc4py import PETSc
    from pfpetsc.solvers import bounded, schur_factor
    if PETSc.COMM_WORLD.getSize() != 1:
        pytest.skip("the switching factor is a one-rank default")
    monkeypatch.setattr(bounded, "DAMAGE_DIRECT_MIN", 0)   # the d-solve on a factor too
    # it is the one-rank default where schur_factor.py's library is missing
    monkeypatch.setattr(schur_factor, "available", lambda: False)
    db = PETSc.Options()
    db["u_forcing"] = db["d_forcing"] = "0"
    try:
        _switching_against_plain(tmp_path)
    finally:
        db.delValue("u_forcing")
        db.delValue("d_forcing")


def _switching_against_plain(tmp_path):
    from petsc4py import PETSc
    fine = str(tmp_path / "plate.msh")
    plate_with_hole.make(fine, 0.02)
    p = plate_params(fine, steps=9, inc=1e-3)
    run = _run(p, tmp_path / "switch")
    for sw in (run.sim.disp.solver.switching, run.sim.dmg.solver.switching):
        assert sw is not None and sw.bursts >= 1 and sw.factorizations["mumps"] > 0
        assert not sw.burst and sw.active == "cholmod"  # calm again after the crack
    db = PETSc.Options()
    db["u_pc_switch"] = db["d_pc_switch"] = "false"
    try:
        plain = _run(p, tmp_path / "plain")
    finally:
        db.delValue("u_pc_switch")
        db.delValue("d_pc_switch")
    assert plain.sim.disp.solver.switching is None and plain.sim.dmg.solver.switching is None
    a, b = _history(tmp_path / "switch"), _history(tmp_path / "plain")
    assert [r["staggered"] for r in a] == [r["staggered"] for r in b]
    assert min(float(r["stress_x"]) for r in a) < 0.05 * max(float(r["stress_x"]) for r in a)
    for x, y in zip(a, b):
        assert float(x["stress_x"]) == pytest.approx(float(y["stress_x"]), rel=1e-7, abs=1e-9)


def test_the_plate_is_affine_and_its_probes_are_a_matmult(plate_msh, tmp_path, monkeypatch):
    """The plate with the hybrid split and no cohesive cell: the u-residual is affine at a
    frozen state, so the line search's probe is F(x) - J y (one MatMult). The run takes
    the same iterations at every step and gives the same stresses to round-off as with
    the probe assembled (-u_affine_probe false), with one bulk residual assembly fewer
    per Newton step."""
    from petsc4py import PETSc
    from pfpetsc.fem.assembly import BulkOperator
    from pfpetsc.problem.run import run_scene
    calls = {"n": 0}
    residual = BulkOperator.residual

    def counted(self, u, d):
        calls["n"] += 1
        return residual(self, u, d)
    monkeypatch.setattr(BulkOperator, "residual", counted)
    rows, assembled = {}, {}
    opts = PETSc.Options()
    for mode in ("true", "false"):
        opts["u_affine_probe"] = mode
        calls["n"] = 0
        try:
            assert run_scene(plate_params(plate_msh), tmp_path / mode, verbosity=0) == 0
        finally:
            opts.delValue("u_affine_probe")
        rows[mode], assembled[mode] = _history(tmp_path / mode), calls["n"]
    newton = sum(int(r["newton"]) for r in rows["true"])
    assert newton > 0
    assert assembled["false"] - assembled["true"] == newton
    for a, b in zip(rows["true"], rows["false"]):
        for key in ("staggered", "newton", "linear"):
            assert a[key] == b[key], (key, a[key], b[key])
        assert float(a["stress_x"]) == pytest.approx(float(b["stress_x"]), rel=1e-10)
        assert float(a["max_damage"]) == pytest.approx(float(b["max_damage"]), rel=1e-10)


@pytest.mark.parametrize("split, fibers, affine", [("hybrid", False, True),
                                                   ("none", False, True),
                                                   ("spectral", False, False),
                                                   ("hybrid", True, False)])
def test_affine_only_with_an_isotropic_split_and_no_cohesive_cell(plate_msh, split, fibers,
                                                                   affine):
    from pfpetsc.problem.simulation import Simulation
    from scenes import params
    p = params(**{"model.split": split, "output.fields": False}) if fibers else \
        plate_params(plate_msh, split=split)
    sim = Simulation(p)
    assert sim.disp.affine is affine
    assert (sim.disp.solver.linesearch.jacobian is not None) is affine
