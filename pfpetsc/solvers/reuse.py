"""Keeping a preconditioner (a Cholesky factor or an AMG hierarchy) across solves.

In the staggered loop the u- and d-operators change little from one solve to the next
(damage moves slowly except in a few unstable steps), so a factor built a few solves ago
is an excellent preconditioner for CG on the current operator: one numeric factorization
costs as much as 8 (MUMPS) to 20 (CHOLMOD) triangular solves (docs/bench/code_decisions.md). The
preconditioner is rebuilt when CG needs more than `rebuild_its` iterations beyond what it
needed right after the last rebuild.

It is built from the operator A itself, which is then re-assembled in place: `update` says
whether to rebuild, and the owner passes that on to PETSc (PCSetReusePreconditioner, or
SNES's preconditioner lag for a Newton solve, which SNES applies after the Jacobian
callback). Until 2026-12-17 it was built from a copy P of A: one more matrix (0.2 KiB per
cell for the u-operator) for the same preconditioner, since what a set-up computes from
its matrix (a factor; an AMG hierarchy, its smoothers' diagonal and eigenvalue bounds) is
kept either way, and the Krylov method and the finest AMG level always used the current A.
"""
from __future__ import annotations

from petsc4py import PETSc

from .petsc_opts import get_int

REBUILD_ITS = 8


class PreconditionerReuse:
    def __init__(self, A: PETSc.Mat, prefix: str, near_null=None):
        opts = PETSc.Options(prefix)
        self.rebuild_its = get_int(prefix, "pc_rebuild_its", REBUILD_ITS)
        # an old preconditioner needs a Krylov method to make up for it
        self.enabled = opts.getString("ksp_type", "preonly") != "preonly" and self.rebuild_its >= 0
        self.P = A           # the preconditioner's matrix (no copy: see the module's doc)
        if near_null is not None:
            A.setNearNullSpace(near_null)
        self._rebuild = True   # nothing built yet
        self._fresh = False    # the last solve ran on a just-built preconditioner
        self._base_its = 0
        self.always = False    # rebuild at every update (plain behaviour; retries use it)
        self.listener = None   # told of every rebuild and reuse (switching.py)
        self.builds = 0        # preconditioner builds
        self.updates = 0       # operator updates (a build or a reuse each)

    def invalidate(self) -> None:
        self._rebuild = True
        if self.listener is not None:
            self.listener.renew()

    def update(self, A: PETSc.Mat, last_its: int) -> bool:
        """A was re-assembled; `last_its` = Krylov iterations of the last solve. Returns
        whether the preconditioner is to be rebuilt from A at the next solve (the owner
        tells PETSc: `keep`)."""
        self.updates += 1
        if not self.enabled:
            self.builds += 1
            return True
        if self.updates > 1:   # a solve has run since the first update
            if self._fresh:
                self._base_its = last_its
            elif last_its > self._base_its + self.rebuild_its:
                self._rebuild = True
        forced = self.listener.force(last_its) if self.listener is not None else False
        rebuild = self._rebuild or self.always or forced
        if rebuild:
            self.builds += 1
        if self.listener is not None:
            (self.listener.rebuilt if rebuild else self.listener.reused)()
        self._fresh = rebuild
        self._rebuild = False
        return rebuild


def keep(pc: PETSc.PC, rebuild: bool) -> None:
    """Tell `pc` whether its next set-up rebuilds it from its (changed) operator."""
    pc.setReusePreconditioner(not rebuild)
