"""Damage sub-solvers (options prefix `d_`): a linear KSP for AT2 with Miehe's history,
TAO bounded minimisation for the bound-constrained formulation (AT1 needs it)."""
from __future__ import annotations

from petsc4py import PETSc

from .newton import FACTOR_MAX_RANKS, factor_options, forcing_term, use_switching
from .petsc_opts import SolverError, get_real, reason_name, set_defaults
from .reuse import REBUILD_ITS, PreconditionerReuse, keep
from .switching import SwitchingCholesky

# TAO's reasons: PETSc.TAO.Reason up to petsc4py 3.18, PETSc.TAO.ConvergedReason later
TAO_REASON = getattr(PETSc.TAO, "ConvergedReason", None) or PETSc.TAO.Reason


# From this many damage dofs, CG runs on a reused CHOLMOD factor instead of Jacobi, on one
# rank and, as for the u-solve (newton.FACTOR_MAX_RANKS), on 2 ranks with each rank's
# block factored (schur_factor.py): Jacobi's iteration count grows like l/h, and below
# this size the failure cascade, which rebuilds the factor often, favours Jacobi. MUMPS's
# distributed solves cost more than Jacobi's iterations, so Jacobi on more ranks
# (docs/bench/code_decisions.md).
DAMAGE_DIRECT_MIN = 50_000

# The forcing term of the intermediate damage updates (-d_forcing; the rule of the u-solve,
# newton.FORCING, but smaller): the accepted d is such an update's output, and the damage
# map is what the staggered loop iterates, so a loose update changes the path through a
# crack step. Measured on `make run`'s AT2 scene (2 ranks, 2026-12-16), the stress after
# the matrix crack 2.2255 MPa with exact updates: 2.2254 with 0.005, 2.2255 with 0.02,
# 2.1689 with 0.1, 2.3075 with 0.5 (the onset and angles the same in all); on the plate of
# issue 15 (100k, 1 rank) the d-solves 8.3 -> 6.1 s with 0.02 and the curve the same.
DAMAGE_FORCING = 0.02


def damage_default_options(nglobal: int, nranks: int) -> dict:
    # CG + Jacobi: the operator is a mass matrix (weighted by 2 psi_H + Gc/l) plus Gc l times
    # a stiffness, so with h ~ l its condition number is that of a mass matrix scaled by
    # (l/h)^2 and Jacobi absorbs the orders of magnitude psi_H varies by near a crack
    # (40-100 iterations at 32k dofs). GAMG's default Chebyshev
    # smoother gave DIVERGED_INDEFINITE_PC here near a debond. The iteration count grows
    # like l/h, hence the factor on large meshes.
    opts = {"ksp_type": "cg", "pc_type": "jacobi", "ksp_rtol": 1e-10, "ksp_atol": 1e-14,
            "ksp_max_it": 10000, "pc_rebuild_its": REBUILD_ITS}
    if nglobal >= DAMAGE_DIRECT_MIN and nranks <= FACTOR_MAX_RANKS:
        opts["ksp_norm_type"] = "unpreconditioned"
        opts.update(factor_options(nranks))
    return opts


class LinearDamageSolver:
    """(2 psi_H + Gc/l) d - Gc l lap d = 2 psi_H (psi_H: the history field): SPD, one KSP solve per staggered iteration.

    CG from the previous d on a preconditioner kept across solves (solvers/reuse.py): the
    operator changes only through the history field; on one rank with a factor, the
    switching CHOLMOD/MUMPS factor of the u-solve (switching.py)."""

    def __init__(self, comm, A: PETSc.Mat, prefix: str = "d_"):
        set_defaults(prefix, damage_default_options(A.getSize()[0], A.getComm().getSize()))
        self.A = A
        self.pc = PreconditionerReuse(A, prefix)
        self.ksp = PETSc.KSP().create(comm=comm)
        self.ksp.setOptionsPrefix(prefix)
        self.ksp.setOperators(A, self.pc.P)
        self.ksp.setFromOptions()
        self.ksp.setInitialGuessNonzero(self.pc.enabled)
        # as for the u-solve: MUMPS refactoring while the history changes fast
        self.switching = None
        if use_switching(prefix, A.getComm().getSize(), self.pc.enabled, A.getSize()[0]):
            self.switching = SwitchingCholesky(self.ksp, prefix)
            self.pc.listener = self.switching
        self._x0 = A.createVecLeft()
        self._r = A.createVecLeft()
        self._z = A.createVecLeft()
        # inexact intermediate solves (DAMAGE_FORCING): a damage update of the staggered
        # loop with the damage still moving stops once its residual fell by -d_forcing
        # times the last damage change (an absolute tolerance of that fraction of its
        # initial residual: PETSc's rtol is relative to |b|, which for a solve from the
        # previous d is orders of magnitude above the initial residual)
        self.forcing = get_real(prefix, "forcing", DAMAGE_FORCING, kind="non-negative real")
        self._atol = self.ksp.getTolerances()[1]
        self.stats = {"solves": 0, "linear": 0, "retries": 0}

    def solve(self, b: PETSc.Vec, x: PETSc.Vec, change: float = 0.0) -> int:
        """Solve A x = b in place (x: the initial guess); A was re-assembled. `change` > 0:
        an intermediate damage update (the last damage change), to the forcing term."""
        fresh = self.pc.update(self.A, self.ksp.getIterationNumber())
        keep(self.ksp.getPC(), fresh)   # after update: it may have swapped the PC in
        x.copy(self._x0)
        eta = forcing_term(self.forcing, change)
        if eta > 0.0:
            self.ksp.setTolerances(atol=max(self._atol, eta * self._initial_norm(b, x)))
        try:
            return self._solve_retried(b, x, fresh)
        finally:
            if eta > 0.0:
                self.ksp.setTolerances(atol=self._atol)

    def _initial_norm(self, b: PETSc.Vec, x: PETSc.Vec) -> float:
        """The norm of b - A x the KSP's convergence test measures: preconditioned (CG +
        Jacobi's default: then scale-free) or not."""
        self.A.mult(x, self._r)
        self._r.aypx(-1.0, b)
        self.ksp.setOperators(self.A, self.pc.P)
        self.ksp.setUp()       # (the solve's own set-up) resolves the default norm type
        if self.ksp.getNormType() != PETSc.KSP.NormType.PRECONDITIONED:
            return self._r.norm()
        self.ksp.getPC().apply(self._r, self._z)
        return self._z.norm()

    def _solve_retried(self, b, x, fresh: bool) -> int:
        r, its = self._solve(b, x)
        if r <= 0 and not fresh:
            self.stats["retries"] += 1    # the old preconditioner may be what failed
            self.pc.invalidate()
            keep(self.ksp.getPC(), self.pc.update(self.A, 0))
            self._x0.copy(x)
            r, its2 = self._solve(b, x)
            its += its2
        if r <= 0:
            raise SolverError("damage (KSP d_)", reason_name(PETSc.KSP.ConvergedReason, r),
                              f"after {its} iterations")
        return its

    def _solve(self, b, x):
        self.ksp.setOperators(self.A, self.pc.P)
        self.ksp.solve(b, x)
        its = self.ksp.getIterationNumber()
        self.stats["solves"] += 1
        self.stats["linear"] += its
        return self.ksp.getConvergedReason(), its


class BoundedDamageSolver:
    """min E(d) subject to lb <= d <= 1 with TAO (default TRON: a trust-region Newton
    method on the free variables with projected-gradient steps between, Lin & Moré; the
    energy is quadratic in d for fixed strains)."""

    def __init__(self, comm, problem, hess: PETSc.Mat, prefix: str = "d_"):
        # The gradient scales with element areas: an absolute gatol alone would make the
        # accuracy mesh-dependent, so the relative test (gttol) does the work.
        # TRON, not BNLS: on the AT1 scene at the paper's resolution BNLS stalled at a
        # projected gradient just above the tolerance for 200 and for 1000 iterations at
        # the kink load; TRON passed the same step at once (docs/solvers.md). The bnk
        # options stay for -d_tao_type bnls.
        set_defaults(prefix, {"tao_type": "tron", "tao_gatol": 1e-14, "tao_grtol": 0.0,
                              "tao_gttol": 1e-8, "tao_max_it": 200, "tao_bnk_ksp_type": "cg",
                              "tao_bnk_pc_type": "hypre", "tao_bnk_ksp_rtol": 1e-10})
        self.problem = problem
        tao = PETSc.TAO().create(comm=comm)
        tao.setOptionsPrefix(prefix)
        grad = hess.createVecLeft()
        tao.setObjectiveGradient(self._fg, grad)
        tao.setHessian(self._hess, hess)
        tao.setFromOptions()
        self.tao = tao
        self.hess = hess
        self.stats = {"solves": 0, "iterations": 0}

    def _fg(self, tao, x, grad):
        return self.problem.objective_gradient(x, grad)

    def _hess(self, tao, x, hess, P):
        self.problem.hessian(x, P)

    def solve(self, x: PETSc.Vec, lb: PETSc.Vec, ub: PETSc.Vec) -> int:
        self.tao.setVariableBounds(lb, ub)
        self.tao.solve(x)
        r = self.tao.getConvergedReason()
        its = self.tao.getIterationNumber()
        self.stats["solves"] += 1
        self.stats["iterations"] += its
        if r <= 0:
            raise SolverError("damage (TAO d_)", reason_name(TAO_REASON, r),
                              f"after {its} iterations")
        return its
