"""The interface Schur-complement factor (solvers/schur_factor.py): an exact solve on any
number of ranks, against the residual and against the whole CHOLMOD factor; failures
reported as PC failures on every rank; refactorization and re-analysis."""
import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from pfpetsc.solvers import schur_factor
from scenes import damage_hessian_paths, params

pytestmark = pytest.mark.skipif(not schur_factor.available(),
                                reason="libpfschur.so not built (scripts/setup.sh)")


def _simulation():
    from pfpetsc.problem.simulation import Simulation
    sim = Simulation(params(**{"mesh.h_fine": 0.002, "mesh.h_coarse": 0.01,
                               "output.fields": False}))
    P, lm = sim.disp, sim.disp.lm
    m = P.D.vertex_mask
    xy = lm.coords
    # a damage field that varies by orders of magnitude of stiffness, cohesive cells in
    dv = 0.45 * (1.0 + np.sin(60.0 * xy[:, 0]) * np.cos(50.0 * xy[:, 1]))
    P.d[P.D.vdof[m, 0]] = dv[m]
    x = P.A.createVecRight()
    rng = np.random.default_rng(5 + PETSc.COMM_WORLD.getRank())
    x.setArray(rng.normal(scale=1e-4, size=x.getLocalSize()))
    P.jacobian(x, P.A)
    return sim, rng


def _ksp(A, kind):
    ksp = PETSc.KSP().create(comm=A.getComm())
    ksp.setOperators(A)
    if kind == "schur":
        ksp.setType("preonly")
        ksp.getPC().setType("python")
        ksp.getPC().setPythonContext(schur_factor.SchurFactor())
        return ksp
    # the reference: the whole CHOLMOD factor (on rank 0 of several), CG to round-off
    nranks = A.getComm().getSize()
    opts = {"pc_type": "cholesky", "pc_factor_mat_solver_type": "cholmod"} if nranks == 1 else {
        "pc_type": "telescope", "pc_telescope_reduction_factor": nranks,
        "telescope_pc_type": "cholesky", "telescope_pc_factor_mat_solver_type": "cholmod"}
    opts.update({"ksp_type": "cg", "ksp_rtol": 1e-14, "ksp_atol": 0.0,
                 "ksp_norm_type": "unpreconditioned"})
    db = PETSc.Options()
    for k, v in opts.items():
        db["schurref_" + k] = v
    try:
        ksp.setOptionsPrefix("schurref_")
        ksp.setFromOptions()
    finally:
        for k in opts:
            db.delValue("-schurref_" + k)
    return ksp


def _solve(ksp, b):
    x = b.duplicate()
    ksp.solve(b, x)
    assert ksp.getConvergedReason() > 0
    return x


def _check_exact(A, rng):
    b = A.createVecLeft()
    b.setArray(rng.normal(size=b.getLocalSize()))
    ksp = _ksp(A, "schur")
    x = _solve(ksp, b)
    r = b.duplicate()
    A.mult(x, r)
    r.axpy(-1.0, b)
    assert r.norm() <= 1e-10 * b.norm()
    ref = _solve(_ksp(A, "reference"), b)
    ref.axpy(-1.0, x)
    assert ref.norm() <= 1e-9 * x.norm()
    ctx = ksp.getPC().getPythonContext()
    nranks = A.getComm().getSize()
    # several ranks: the interface is not empty, and it is what couples the blocks
    assert (ctx.stats["interface"] > 0) == (nranks > 1)
    return ksp, b, x


@pytest.mark.mpi
def test_schur_factor_solves_the_u_jacobian_and_the_damage_hessian_exactly():
    """The u-Jacobian of a cell with cohesive cells and a damaged bulk, and the damage
    Hessian of a random history field: one application solves to round-off, on 1, 2 and
    4 ranks, and equals the whole CHOLMOD factor's solution."""
    sim, rng = _simulation()
    _check_exact(sim.disp.A, rng)
    A, _ = damage_hessian_paths(sim.dmg, rng)
    _check_exact(A, rng)


@pytest.mark.mpi
def test_the_baseline_sweeps_give_the_vectorized_ones_result():
    """The triangular sweeps are compiled for AVX2 + FMA and for the baseline, chosen at run
    time; a CPU without AVX2 runs the baseline ones, which must solve alike."""
    sim, rng = _simulation()
    ksp, b, x = _check_exact(sim.disp.A, rng)
    lib = schur_factor._lib()
    try:
        has_avx2 = lib.pfs_sweeps_baseline(1)
        y = _solve(ksp, b)
    finally:
        lib.pfs_sweeps_baseline(0)
    r = b.duplicate()
    sim.disp.A.mult(y, r)
    r.axpy(-1.0, b)
    assert r.norm() <= 1e-10 * b.norm()
    y.axpy(-1.0, x)
    assert y.norm() <= 1e-12 * x.norm()
    if has_avx2:    # another summation order: equal to round-off, not bit for bit
        assert y.norm() > 0.0


@pytest.mark.mpi
def test_schur_factor_refactors_on_new_values_and_reanalyses_on_a_new_pattern():
    sim, rng = _simulation()
    A = sim.disp.A
    ksp, b, x = _check_exact(A, rng)
    ctx = ksp.getPC().getPythonContext()
    assert (ctx.stats["analyses"], ctx.stats["factorizations"]) == (1, 1)
    # values change (as a re-assembled Jacobian): refactored, not re-analysed
    A.scale(2.0)
    y = _solve(ksp, b)
    assert (ctx.stats["analyses"], ctx.stats["factorizations"]) == (1, 2)
    y.scale(2.0)
    y.axpy(-1.0, x)
    assert y.norm() <= 1e-9 * x.norm()
    # the same values again and the factor kept (PCSetReusePreconditioner): no set-up
    ksp.getPC().setReusePreconditioner(True)
    A.scale(0.5)
    _solve(ksp, b)
    assert ctx.stats["factorizations"] == 2
    ksp.getPC().setReusePreconditioner(False)
    # another pattern (a new symmetric pair of entries in rank 0's block): analysed again
    A2 = A.duplicate(copy=True)
    A2.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
    r0, r1 = A2.getOwnershipRange()
    if A.getComm().getRank() == 0:
        i, j = r0, r1 - 1
        A2.setValue(i, j, 1e-9 * A.getValue(i, i), addv=PETSc.InsertMode.ADD_VALUES)
        A2.setValue(j, i, 1e-9 * A.getValue(i, i), addv=PETSc.InsertMode.ADD_VALUES)
    A2.assemble()
    ksp.setOperators(A2)
    x2 = _solve(ksp, b)
    assert ctx.stats["analyses"] == 2
    r = b.duplicate()
    A2.mult(x2, r)
    r.axpy(-1.0, b)
    assert r.norm() <= 1e-10 * b.norm()


@pytest.mark.mpi
def test_schur_factor_failure_on_one_rank_is_a_pc_failure_on_every_rank():
    """An operator that is not SPD on rank 0's block only: KSP stops with
    DIVERGED_PCSETUP_FAILED (-11) on every rank (no exception, no rank left waiting), and the next
    SPD operator is solved again."""
    sim, rng = _simulation()
    A = sim.disp.A.duplicate(copy=True)
    rstart = A.getOwnershipRange()[0]
    if A.getComm().getRank() == 0:
        A.setValue(rstart, rstart, -1e30, addv=PETSc.InsertMode.INSERT_VALUES)
    A.assemble()
    ksp = _ksp(A, "schur")
    b = A.createVecLeft()
    b.set(1.0)
    x = b.duplicate()
    ksp.solve(b, x)
    assert ksp.getConvergedReason() == PETSc.KSP.ConvergedReason.DIVERGED_PCSETUP_FAILED
    reasons = MPI.COMM_WORLD.allgather(ksp.getConvergedReason())
    assert len(set(reasons)) == 1
    ksp.setOperators(sim.disp.A)
    x = _solve(ksp, b)
    r = b.duplicate()
    sim.disp.A.mult(x, r)
    r.axpy(-1.0, b)
    assert r.norm() <= 1e-10 * b.norm()


@pytest.mark.mpi
def test_schur_factor_analysis_failure_is_a_pc_failure_with_a_message(monkeypatch, capfd):
    """A symbolic analysis that fails (here: CHOLMOD's, faked) stops KSP with
    DIVERGED_PCSETUP_FAILED and says why, on every rank; no exception."""
    sim, _ = _simulation()
    real = schur_factor._lib()

    class Failing:
        def __getattr__(self, name):
            return (lambda *args: 0) if name == "pfs_new" else getattr(real, name)

    monkeypatch.setattr(schur_factor, "_lib", lambda: Failing())
    ksp = _ksp(sim.disp.A, "schur")
    b = sim.disp.A.createVecLeft()
    b.set(1.0)
    x = b.duplicate()
    ksp.solve(b, x)
    assert ksp.getConvergedReason() == PETSc.KSP.ConvergedReason.DIVERGED_PCSETUP_FAILED
    if PETSc.COMM_WORLD.getRank() == 0:
        assert "the analysis failed: CHOLMOD's analysis failed" in capfd.readouterr().out


def test_positions_finds_keys_and_reports_missing_ones():
    keys = np.array([3, 7, 9], dtype=np.int64)
    pos, ok = schur_factor._positions(keys, np.array([9, 3], dtype=np.int64))
    assert ok and list(pos) == [2, 0]
    assert not schur_factor._positions(keys, np.array([10], dtype=np.int64))[1]
    assert not schur_factor._positions(keys, np.array([4], dtype=np.int64))[1]
    assert not schur_factor._positions(keys[:0], np.array([4], dtype=np.int64))[1]


@pytest.mark.mpi
def test_a_schur_pc_that_never_solved_leaves_the_exit_clean():
    """A PC made from the options and dropped before any set-up (a run that stops before
    its first solve): petsc4py 3.18 would destroy it inside PetscFinalize, where calling
    back into Python crashes, unless it was registered at creation. The crash would show
    as this pytest process's exit status (the MPI runs of scripts/run_tests.sh)."""
    def make():
        ksp = PETSc.KSP().create(comm=PETSc.COMM_WORLD)
        pc = ksp.getPC()
        pc.setType("python")
        pc.setPythonType("pfpetsc.solvers.schur_factor.SchurFactor")
        return pc.handle
    handle = make()
    assert any(p.handle == handle for p in schur_factor._LIVE)


def _grid_laplacian(nx: int, ny: int) -> PETSc.Mat:
    """The 5-point Laplacian (plus a shift) of an nx x ny grid, on this rank alone."""
    n = nx * ny
    A = PETSc.Mat().createAIJ([n, n], nnz=5, comm=PETSc.COMM_SELF)
    for j in range(ny):
        for i in range(nx):
            r = j * nx + i
            cols, vals = [r], [4.01]
            for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                if 0 <= i + di < nx and 0 <= j + dj < ny:
                    cols.append(r + di + dj * nx)
                    vals.append(-1.0)
            A.setValues(r, cols, vals)
    A.assemble()
    return A


@pytest.mark.parametrize("nx, ny, expected", [(120, 120, "metis"), (4000, 1, "amd")])
def test_the_interior_gets_the_smaller_of_amd_and_metis_factors(nx, ny, expected):
    """AMD and METIS are both tried and the ordering with fewer factor entries is kept: on
    a square grid nested dissection fills less than minimum degree (3 % here; 19 % on the
    same-problem plate's u-operator at 66k rows, where CHOLMOD's own default kept AMD); on a
    chain neither fills and the first tried, AMD, stays. The solve is exact either way."""
    A = _grid_laplacian(nx, ny)
    ksp = _ksp(A, "schur")
    b = A.createVecLeft()
    b.setArray(np.random.default_rng(3).normal(size=b.getLocalSize()))
    x = _solve(ksp, b)
    r = b.duplicate()
    A.mult(x, r)
    r.axpy(-1.0, b)
    assert r.norm() <= 1e-12 * b.norm()
    st = ksp.getPC().getPythonContext().stats
    amd, metis = st["interior_entries"]["amd"], st["interior_entries"]["metis"]
    assert st["ordering"] == expected
    assert amd > 0 and metis > 0
    assert st["factor_entries"] >= min(amd, metis)
    assert (metis < amd) == (expected == "metis")
