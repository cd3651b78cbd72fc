"""SNES newtonls wrapper for the displacement sub-problem (options prefix `u_`)."""
from __future__ import annotations

import os

from mpi4py import MPI
from petsc4py import PETSc

from .linesearch import EnergyLineSearch, ResidualProbe
from .petsc_opts import (SolverError, get_bool, get_int, get_real, reason_name,
                         set_defaults, user_given)
from ..capi import snes_set_lag_preconditioner
from . import schur_factor
from .reuse import REBUILD_ITS, PreconditionerReuse, keep
from .switching import SWITCH_MAX_DOFS, SwitchingCholesky

# CG on a reused Cholesky factor below a limit of global dofs, CG + GAMG with the rigid-body
# near-null space above. The factor is far faster: at 1.15M u-dofs (the 1500-fiber RVE, 1
# rank, alone on this machine, 2026-12-17, docs/bench/iterations.md) one CG iteration on it
# took 0.29 s against 27-53 s for one AMG solve when intact (set-up + 32-119 iterations of
# GAMG, GAMG with threshold 0.05, BoomerAMG). Only its memory (n log n in 2D) limits it.
# The limit is therefore the size whose whole job on the factor path fits in
# DIRECT_MEMORY_SHARE of the memory it may use (the node's, or its cgroup limit under
# SLURM; the smallest over the ranks), counted per u-dof: DIRECT_KIB_RUN for the whole job
# with one whole factor set (u and d), on 1 rank and on 2 (where rank 0 holds the factors,
# FACTOR_MAX_RANKS). Measured on the same-problem plate, 2026-12-17 (docs/solvers.md, "The
# direct limit"): the whole run on one CHOLMOD factor each for u and d peaked at 4.6 KiB
# per u-dof at 2.62M u-dofs on 1 rank, and at 4.2 KiB per u-dof at 2.0M on 2 ranks with
# the factors on rank 0 (7.1 with a whole set on each rank, PCREDUNDANT, until the
# fifteenth sitting); the u factor alone takes 1.38 KiB per row (1.16 at 264k, 1.25 at
# 656k: the n log n growth), the d factor 0.80 per d-row (half a d-row per u-dof), MUMPS's
# 2-6 % more. The constant adds 9 % to the 1-rank figure.
# It is never below DIRECT_LIMIT (1M, the former fixed limit), and on more than
# FACTOR_MAX_RANKS ranks (MUMPS's distributed factor, not measured here) it is
# DIRECT_LIMIT. On this machine (23.5 GiB) 1 and 2 ranks get 2.96M. A second factor set
# on 1 rank, the switching factor's, is used only up to SWITCH_MAX_DOFS (switching.py),
# far below the limit. `-u_direct_limit N` sets it (0: always AMG).
DIRECT_LIMIT = 1_000_000
DIRECT_KIB_RUN = 5.0
DIRECT_MEMORY_SHARE = 0.6
_CGROUP_LIMITS = ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes")


def physical_memory() -> int:
    """Bytes of memory this process may use: the node's, or less under a cgroup limit
    (SLURM, containers); 0 when the OS does not say."""
    try:
        mem = int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        mem = 0
    for path in _CGROUP_LIMITS:
        try:
            with open(path) as fh:
                raw = fh.read().strip()
        except OSError:
            continue
        if raw.isdigit() and int(raw) > 0:
            mem = min(mem, int(raw)) if mem else int(raw)
    return mem


def direct_limit(nranks: int, memory_bytes: int | None = None) -> int:
    """Most global u-dofs solved on a factor by default on `nranks` ranks (see above)."""
    if nranks > FACTOR_MAX_RANKS:
        return DIRECT_LIMIT
    mem = physical_memory() if memory_bytes is None else memory_bytes
    return max(DIRECT_LIMIT, int(DIRECT_MEMORY_SHARE * mem / (DIRECT_KIB_RUN * 1024)))

# Up to this many ranks the u- and d-solves use CHOLMOD factors instead of MUMPS's
# distributed one (with the factor reused the u-solve is mostly triangular solves, and
# MUMPS's distributed ones are slower than one serial CHOLMOD solve: docs/bench/
# code_decisions.md). Since the sixteenth sitting each rank factors its own block and the
# interface between the blocks is solved through its dense Schur complement
# (schur_factor.py): an exact solve whose work divides. On the 2.0M-u-dof plate (10
# elastic steps, 5 alternated pairs, 2026-12-17) 2 ranks took 1.22 s per staggered
# iteration against 2.04 s on 1 rank (1.67x; 1.73x at 0.88M u-dofs, 1.74x at 2.62M; the
# factor on rank 0, PCTELESCOPE, the default until then, does not divide the solve); the
# same stresses to 1e-15 and the same iteration counts. Where its library was not built,
# the whole factor on rank 0. The interface's Schur complement is dense and grows with the
# ranks (a few thousand dofs on 2 here), so from 3 ranks (not measurable on this 2-core
# machine) MUMPS stays the choice.
FACTOR_MAX_RANKS = 2


SCHUR_FACTOR = "pfpetsc.solvers.schur_factor.SchurFactor"


def factor_options(nranks: int) -> dict:
    """The Cholesky preconditioner for `nranks` ranks (u- and d-solves alike): up to
    FACTOR_MAX_RANKS a CHOLMOD factor of each rank's block with the interface's dense Schur
    complement (schur_factor.py; on one rank the whole factor, with no interface), where
    its library was built; else PETSc's CHOLMOD factor (on one rank; on 2 the whole factor
    on rank 0); MUMPS above.

    On one rank schur_factor.py is PETSc's CHOLMOD factor with faster triangular sweeps of
    its own (schur_cholmod.c): the same-problem plate at 100k unknowns, the full curve,
    28.7 / 34.8 s against 39.7 / 41.5 s (alternated, 2026-12-18, docs/solvers.md "Own
    triangular sweeps"), the same stresses to 1e-9."""
    if nranks <= FACTOR_MAX_RANKS and schur_factor.available():
        return {"pc_type": "python", "pc_python_type": SCHUR_FACTOR}
    if nranks == 1:
        return {"pc_type": "cholesky", "pc_factor_mat_solver_type": "cholmod"}
    if nranks <= FACTOR_MAX_RANKS:
        return {"pc_type": "telescope", "pc_telescope_reduction_factor": nranks,
                "telescope_pc_type": "cholesky",
                "telescope_pc_factor_mat_solver_type": "cholmod"}
    return {"pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps"}


def default_options(nglobal: int, atol: float, nranks: int = 1,
                    energy_linesearch: bool = True, limit: int | None = None) -> dict:
    """The u-solver's PETSc defaults; `limit`: the direct limit (None: direct_limit)."""
    if limit is None:
        limit = direct_limit(nranks)
    # The energy line search (linesearch.py) chooses the step length and `basic` takes it;
    # without it, backtracking on the residual norm (bt), which stalls in the onset cascade
    # at h_fine <= l/3 (docs/solvers.md, "The onset cascade").
    # snes_max_it 300, not 50: in the failure cascade of the onset step on the paper mesh
    # (h = l/2) Newton converges, but slowly (with 50 every crossing of the onset failed
    # and the run ended at min_step: docs/bench/code_decisions.md).
    opts = {"snes_type": "newtonls", "snes_linesearch_type": "basic" if energy_linesearch else "bt",
            "snes_rtol": 1e-9,
            "snes_atol": atol, "snes_stol": 1e-14, "snes_max_it": 300,
            "ksp_type": "cg", "ksp_rtol": 1e-10, "pc_rebuild_its": REBUILD_ITS,
            # the true residual decides: CG then skips the preconditioner application
            # after its last iteration, one triangular solve in four here
            "ksp_norm_type": "unpreconditioned"}
    if nglobal <= limit:
        # CG on a (possibly old) factor: with a fresh one it stops after one iteration.
        # CHOLMOD's factor up to FACTOR_MAX_RANKS (factor_options): its triangular solves
        # take half the time of MUMPS's, and with a reused factor those are most of the
        # linear algebra; MUMPS on more ranks.
        opts["ksp_max_it"] = 60
        opts.update(factor_options(nranks))
    else:
        opts.update({"pc_type": "gamg", "pc_gamg_threshold": 0.0, "mg_levels_ksp_max_it": 2})
    return opts


# Scale-aware stopping (used unless -<prefix>snes_atol / -<prefix>ksp_atol are given): the
# absolute tolerance of each solve is ATOL_REL (-<prefix>atol_rel) times the force scale of
# its initial guess, the 2-norm of the sum of the absolute element contributions to the
# residual (`force_scale` of the problem). That is the scale of the internal forces
# whatever the units, mesh size and load, and the residual's round-off is ~eps times it, so
# the tolerance stays 1e7 above the round-off floor at every size (the former fixed 1e-9 sigma_c h_fine sat at the
# round-off floor at 400k unknowns and stalled the crack step: issue 15). CG stops at
# KSP_ATOL_FRACTION of it, so the Newton step it returns meets the SNES test.
ATOL_REL = 1e-9
KSP_ATOL_FRACTION = 0.1
ROUNDOFF = 64 * 2.0 ** -52

# Inexact intermediate solves (an inexact alternate minimisation, issue 15). A u-solve of
# the staggered loop whose damage is still moving (the last damage update changed d by
# `change` >= the staggered tolerance, in L-inf) only feeds the next damage update, and
# solving it to ATOL_REL spends Newton and CG iterations on digits the next update throws
# away. Such a solve stops once its residual has fallen by the forcing term
# eta = FORCING * min(change, 1) (-<prefix>forcing; 0: exact solves), each CG at
# KSP_RTOL_FRACTION of eta: loose where d jumps (the crack step), tight as the loop
# converges; the solve after the last damage update, whose u is accepted, is exact. A
# relative reduction, not a looser absolute tolerance: a large but local damage change
# barely moves the global residual norm, and with an absolute tolerance of the force
# scale such a solve returned its initial guess, the next damage update saw no change and
# the loop "converged" with the crack not advanced (measured with 0.03: the paper
# benchmark's matrix crack never ran). Measured on `make run` (2 ranks, 2026-12-16,
# docs/solvers.md "Inexact intermediate solves", alternated with exact solves): AT2 27 ->
# 15 s, AT1 48 -> 32 s, the same onset, angles and stress after the crack, the AT1 peak
# within 2e-8; with 1.0 AT1's stress after the crack differed by 1.6 %.
FORCING = 0.5
KSP_RTOL_FRACTION = 0.1
# CG tolerance of the condensed-tangent solves of a periodic cell's free macro strains
# (tangent_solve; 0: the u-solve's own, 1e-10). The macro loop checks its own residual, so
# a looser tangent costs more passes at most (1e-4 did; 0.5 did not converge in 20).
# 1e-6 kept every pass count and cut the linear iterations by 26 % (GAMG) and 23 %
# (factor) on rve-tension (docs/solvers.md).
TANGENT_RTOL = 1e-6


def forcing_term(forcing: float, change: float) -> float:
    """eta of an intermediate solve after a damage change `change` (0: an exact solve)."""
    return forcing * min(float(change), 1.0)


def scaled_atol(scale: float, rel: float = ATOL_REL) -> float:
    """The absolute residual tolerance for a force scale: `rel` of it, and never below
    the residual's round-off (nor zero, so a problem at rest converges at once)."""
    return max(rel * scale, ROUNDOFF * scale, 1e-300)


def use_switching(prefix: str, nranks: int, reuse: bool, nglobal: int) -> bool:
    """The switching CHOLMOD/MUMPS factor (switching.py) replaces PETSc's one-rank CHOLMOD
    factor, the default where schur_factor.py's library is missing, of an operator of
    `nglobal` rows up to SWITCH_MAX_DOFS, unless the user chose the preconditioner;
    `-<prefix>pc_switch true|false` decides at any size."""
    opts = PETSc.Options(prefix)
    return (nranks == 1 and reuse
            and get_bool(prefix, "pc_switch", nglobal <= SWITCH_MAX_DOFS)
            and opts.getString("pc_type", "") == "cholesky"
            and opts.getString("pc_factor_mat_solver_type", "") == "cholmod"
            and not user_given(prefix, "pc_type")
            and not user_given(prefix, "pc_factor_mat_solver_type"))


# SNES stopped on snes_stol (a step too short to change x) with the residual still above
# snes_atol and snes_rtol: a stagnation, not a solution, so it is reported as a failure
STALLED = -1000


class NewtonSolver:
    """Owns one SNES, its Jacobian and residual vectors; built once, reused every solve.

    `problem` provides residual(x, f) and jacobian(x, A) on global vectors, and may provide
    force_scale(x) (the scale-aware tolerances above; without it `atol` is fixed); residual
    is the gradient of a convex potential (the u-problem at a frozen state), which the energy
    line search relies on (`-<prefix>energy_linesearch false` switches it off). The
    preconditioner is reused across solves while the Krylov solver converges quickly on
    it (see REBUILD_ITS); a solve that fails on an old preconditioner is repeated once
    with a fresh one at every Newton iteration, so reuse never turns a solvable step
    into a failed one.
    """

    def __init__(self, comm, problem, A: PETSc.Mat, prefix: str = "u_", atol: float = 1e-10,
                 near_null=None):
        self.problem = problem
        self.A = A
        self.f = A.createVecLeft()
        self._x0 = A.createVecLeft()
        energy = get_bool(prefix, "energy_linesearch", True)
        scale = getattr(problem, "force_scale", None)
        self._scale_snes = None if user_given(prefix, "snes_atol") else scale
        self._scale_ksp = None if user_given(prefix, "ksp_atol") else scale
        self.atol_rel = get_real(prefix, "atol_rel", ATOL_REL)
        self.forcing = get_real(prefix, "forcing", FORCING, kind="non-negative real")
        # -u_tangent_rtol: the CG tolerance of tangent_solve (0: the solve's own)
        self.tangent_rtol = get_real(prefix, "tangent_rtol", TANGENT_RTOL,
                                     kind="non-negative real") if prefix == "u_" else 0.0
        self._loose = 0.0   # the forcing term of the current solve (0: exact)
        self._scaled = False  # absolute tolerances set from a force scale yet
        nranks = A.getComm().getSize()
        # the smallest memory over the ranks: every rank must pick the same solver
        mem = A.getComm().tompi4py().allreduce(physical_memory(), op=MPI.MIN)
        limit = get_int(prefix, "direct_limit", direct_limit(nranks, mem), kind="non-negative int")
        set_defaults(prefix, default_options(A.getSize()[0], atol, nranks, energy, limit))
        self.probe = ResidualProbe(problem.residual, self.f)
        # an affine residual (problem.affine): the probes are F(x) - lam J y, one MatMult
        # each instead of an assembly (-<prefix>affine_probe false: assembled)
        self.affine = bool(getattr(problem, "affine", False)) and \
            get_bool(prefix, "affine_probe", True)
        self.linesearch = EnergyLineSearch(self.f, self.probe,
                                           jacobian=A if self.affine else None) \
            if energy else None
        self.pc = PreconditionerReuse(A, prefix, near_null)
        snes = PETSc.SNES().create(comm=comm)
        snes.setOptionsPrefix(prefix)
        snes.setFunction(self._residual, self.f)
        snes.setJacobian(self._jacobian, A, self.pc.P)
        if self.linesearch is not None:
            snes.setLineSearchPreCheck(self.linesearch)
        snes.setFromOptions()
        self.switching = None
        if use_switching(prefix, A.getComm().getSize(), self.pc.enabled, A.getSize()[0]):
            self.switching = SwitchingCholesky(snes.getKSP(), prefix)
            self.pc.listener = self.switching
        snes.setConvergenceHistory(reset=True)  # its first entry: the initial residual norm
        self.snes = snes
        # the relative tolerances of an exact solve (defaults or the user's)
        self._rtols = (snes.getTolerances()[0], snes.getKSP().getTolerances()[0])
        self.stats = {"solves": 0, "newton": 0, "linear": 0, "retries": 0}
        self.last = {}

    def _residual(self, snes, x, f):
        if not self.probe.take(x, f):
            self.problem.residual(x, f)

    def _jacobian(self, snes, x, J, P):
        self.problem.jacobian(x, J)
        rebuild = self.pc.update(J, snes.getKSP().getIterationNumber())
        # SNES sets the KSP's reuse flag after this callback, from its lag: -2 rebuilds
        # once (then -1), -1 keeps the preconditioner built from an earlier J
        snes_set_lag_preconditioner(snes, -2 if rebuild else -1)
        return True

    def solve(self, x: PETSc.Vec, change: float = 0.0) -> int:
        """Solve in place; raise SolverError unless SNES and every KSP converged. `change`:
        for an intermediate solve of the staggered loop, the last damage change (the solve
        then stops once its residual fell by FORCING * min(change, 1)); 0 for a solve whose
        result is used."""
        loose = self._loose = forcing_term(self.forcing, change)
        try:
            return self._solve_checked(x)
        finally:
            self._loose = 0.0
            if loose > 0.0:   # the KSP serves tangent_solve too: exact tolerances again
                self.snes.setTolerances(rtol=self._rtols[0])
                self.snes.getKSP().setTolerances(rtol=self._rtols[1])

    def _solve_checked(self, x: PETSc.Vec) -> int:
        if self.pc.enabled:
            x.copy(self._x0)
        b0, u0 = self.pc.builds, self.pc.updates
        reason, its, lits = self._solve(x)
        if reason <= 0 and self.pc.enabled and self.pc.updates - u0 > self.pc.builds - b0:
            # some Newton steps ran on an old preconditioner and it may be what failed:
            # again from the start, rebuilt at every Newton iteration (plain Newton)
            self.stats["retries"] += 1
            self._x0.copy(x)
            self.pc.always = True
            try:
                reason, its2, lits2 = self._solve(x)
            finally:
                self.pc.always = False
                self.pc.invalidate()
            its, lits = its + its2, lits + lits2
        self.last = {"reason": reason, "newton": its, "linear": lits}
        if reason <= 0:
            ksp_reason = self.snes.getKSP().getConvergedReason()
            name = ("STALLED (a step below snes_stol with the residual norm "
                    f"{self.snes.getFunctionNorm():.3e} above snes_atol and snes_rtol)"
                    if reason == STALLED else reason_name(PETSc.SNES.ConvergedReason, reason))
            raise SolverError("displacement (SNES u_)", name,
                              f"after {its} Newton iterations; last KSP reason "
                              f"{reason_name(PETSc.KSP.ConvergedReason, ksp_reason)}")
        return its

    def renew(self) -> None:
        """The state of a new solver at the next solve, as a restarted run builds it: a
        fresh preconditioner and a force scale of its own (an intermediate solve reuses
        the last one's)."""
        self.pc.invalidate()
        self._scaled = False

    def tangent_solve(self, x: PETSc.Vec, b: PETSc.Vec, y: PETSc.Vec) -> None:
        """y = J(x)^-1 b with the SNES's own KSP (and its current preconditioner) on the
        Jacobian re-assembled at x; SolverError unless the KSP converged. A KSP that fails
        on a reused preconditioner is repeated once on one built from J(x), as a Newton
        solve is (measured: rve-500's failure step stopped on DIVERGED_MAX_IT of a tangent
        solve on the factor of an earlier damage state)."""
        self.problem.jacobian(x, self.A)
        pc = self.snes.getKSP().getPC()
        # the preconditioner of the last Newton step, unless there is no Krylov method to
        # make up for an old one (preonly: rebuilt from J(x))
        keep(pc, rebuild=not self.pc.enabled)
        reason, its = self._tangent_ksp(b, y)
        if reason <= 0 and self.pc.enabled:
            self.stats["retries"] += 1
            self.pc.invalidate()
            keep(pc, self.pc.update(self.A, its))   # rebuilt from J(x)
            reason, its = self._tangent_ksp(b, y)
        if reason <= 0:
            raise SolverError("displacement tangent (KSP u_)",
                              reason_name(PETSc.KSP.ConvergedReason, reason),
                              f"after {its} iterations")

    def _tangent_ksp(self, b: PETSc.Vec, y: PETSc.Vec) -> tuple[int, int]:
        ksp = self.snes.getKSP()
        y.zeroEntries()
        rtol = ksp.getTolerances()[0]
        if self.tangent_rtol > 0:
            ksp.setTolerances(rtol=self.tangent_rtol)
        try:
            ksp.solve(b, y)
        finally:
            ksp.setTolerances(rtol=rtol)
        self.stats["linear"] += ksp.getIterationNumber()
        return ksp.getConvergedReason(), ksp.getIterationNumber()

    def _residual_converged(self) -> bool:
        rtol, atol = self.snes.getTolerances()[:2]
        hist = self.snes.getConvergenceHistory()[0]
        f0 = float(hist[0]) if len(hist) else float("inf")
        return self.snes.getFunctionNorm() <= max(atol, rtol * f0)

    def _set_tolerances(self, x) -> None:
        if self._loose > 0.0:
            snes_rtol, ksp_rtol = self._rtols
            self.snes.setTolerances(rtol=max(snes_rtol, self._loose))
            self.snes.getKSP().setTolerances(rtol=max(ksp_rtol, KSP_RTOL_FRACTION * self._loose))
        if self._scale_snes is None and self._scale_ksp is None:
            return
        if self._loose > 0.0 and self._scaled:
            # an intermediate solve keeps the absolute tolerances of the last solve: its
            # forcing term decides, and the force scale (one residual's cost) changes little
            # from one solve of a step to the next
            return
        self._scaled = True
        atol = scaled_atol(self._scale_snes(x) if self._scale_snes else self._scale_ksp(x),
                           self.atol_rel)
        if self._scale_snes is not None:
            self.snes.setTolerances(atol=atol)
        else:
            atol = self.snes.getTolerances()[1]
        if self._scale_ksp is not None:
            self.snes.getKSP().setTolerances(atol=KSP_ATOL_FRACTION * atol)

    def _solve(self, x):
        # the frozen state may have changed since the last probe
        self.probe.forget()
        self._set_tolerances(x)
        self.snes.solve(None, x)
        reason = self.snes.getConvergedReason()
        if reason == PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE and \
                not self._residual_converged():
            reason = STALLED
        its = self.snes.getIterationNumber()
        lits = self.snes.getLinearSolveIterations()
        self.stats["solves"] += 1
        self.stats["newton"] += its
        self.stats["linear"] += lits
        return reason, its, lits
