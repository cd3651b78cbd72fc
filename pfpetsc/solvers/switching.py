"""A Cholesky preconditioner that switches between reusing CHOLMOD factors and
refactoring with MUMPS, by how long factors stay good.

On one core CHOLMOD's triangular solves take half the time of MUMPS's and its numeric
factorization three times as long (66k u-dofs: 7 against 18 ms per solve, 0.40 against
0.13 s per factorization; docs/bench/same_problem.md). In the elastic steps a CHOLMOD
factor serves many operator updates (reuse.py) and solves dominate: CHOLMOD wins. When
the damage changes so much between staggered iterations that a factor is rebuilt after
SHORT_LIFE updates or fewer (a crack crossing the cell at a fixed load), reuse no longer
pays and refactoring at every update with MUMPS is cheapest ("burst" mode; the crack step
of the 100k plate: 15.9 s against 30.2 s with reused CHOLMOD factors). In burst mode every
PROBE_EVERY-th update reuses the last factor once; if CG then needs at most PROBE_ITS
iterations the damage has calmed down and CHOLMOD's reused factors take over again.
Each package keeps its symbolic factorization, so a switch costs one numeric
factorization, as a rebuild does anyway.

Since 2026-12-18 it is used only where schur_factor.py's library was not built: that
factor's own triangular sweeps are faster than either package's, and on the AMD EPYC this
VM now has the switch gained nothing (below).
"""
from __future__ import annotations

from petsc4py import PETSc

# Used only for operators up to this many rows (newton.use_switching). On an Intel Xeon
# the switch won at 66k u-dofs (the 100k plate: -11 %, alternated) and gave -5 % at 264k
# (the 400k plate, one pair, 2026-12-16); on an AMD EPYC it neither won nor lost at 66k
# (alternated, 2026-12-17). Larger operators keep one CHOLMOD factor: the second factor
# costs as much memory again (MUMPS 1.41 against CHOLMOD's 1.38 KiB per row at 2.62M
# u-dofs), and on the EPYC MUMPS's numeric factorization was no faster than CHOLMOD's
# there (`scripts/bench/factor_choice.py`: 3.70 against 3.58 s at 656k u-dofs, 17.7
# against 17.1 s at 2.62M) while its triangular solves were 3-5x slower.
SWITCH_MAX_DOFS = 300_000
SHORT_LIFE = 3
PROBE_EVERY = 4
PROBE_ITS = 4
PACKAGES = ("cholmod", "mumps")


class SwitchingCholesky:
    """Two factor PCs on the same operators, swapped into the KSP as needed (no Python
    callback per application: a PCPYTHON would also be destroyed by PETSc after the
    interpreter at exit), and the listener of the PreconditionerReuse that decides rebuilds
    (`force`, `rebuilt`, `reused`, `renew`)."""

    def __init__(self, ksp: PETSc.KSP, prefix: str):
        self.ksp = ksp
        self.pcs = {PACKAGES[0]: ksp.getPC()}      # the KSP's own: CHOLMOD, from the options
        for name in PACKAGES[1:]:
            pc = PETSc.PC().create(ksp.getComm())
            pc.setOptionsPrefix(f"{prefix}{name}_")
            pc.setType("cholesky")
            pc.setFactorSolverType(name)
            self.pcs[name] = pc
        self.factorizations = {n: 0 for n in PACKAGES}
        self.bursts = 0
        self.renew()

    def renew(self) -> None:
        """The state of a new solver (CHOLMOD reuse next): a preconditioner rebuilt at a
        checkpoint must be the one a restarted run builds there."""
        self._use(PACKAGES[0])
        self.life = 0          # operator updates served by the current factor
        self.started = False   # a factor was built since the renewal
        self.burst = False     # refactoring with MUMPS at every update
        self.since_probe = 0
        self.probing = False   # the last update reused the factor to probe

    def _use(self, name: str) -> None:
        self.active = name
        pc = self.pcs[name]
        if self.ksp.getPC().handle != pc.handle:
            A, P = self.ksp.getOperators()
            self.ksp.setPC(pc)
            pc.setOperators(A, P)

    def force(self, last_its: int) -> bool:
        """Whether this update must rebuild (burst mode), given the CG iterations of the
        last solve."""
        if not self.burst:
            return False
        if self.probing:
            self.probing = False
            if last_its <= PROBE_ITS:   # an old factor is good again: back to reuse
                self.burst = False
            return True
        self.since_probe += 1
        if self.since_probe >= PROBE_EVERY:
            self.since_probe = 0
            self.probing = True
            return False
        return True

    def rebuilt(self) -> None:
        """P holds a new operator, factored at the next solve: choose the package."""
        self.probing = False
        # the life of a burst factor says nothing (it is rebuilt at every update)
        if self.started and not self.burst and self.active == PACKAGES[0] \
                and self.life <= SHORT_LIFE:
            self.burst = True
            self.since_probe = 0
            self.bursts += 1
        self._use("mumps" if self.burst else "cholmod")
        self.life = 1
        self.started = True
        self.factorizations[self.active] += 1

    def reused(self) -> None:
        self.life += 1
