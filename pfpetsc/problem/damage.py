"""The damage sub-problem on the cracking materials (prefix `d_`)."""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..fem.damage_ops import DamageOperator
from ..solvers.bounded import BoundedDamageSolver, LinearDamageSolver
from ..solvers.profiling import phase


class DamageProblem:
    """Holds d (local array shared with the displacement problem), the history field and
    the lower bound, and solves for d at fixed u."""

    def __init__(self, disp, params):
        self.disp = disp
        self.lm = lm = disp.lm
        self.D = disp.D
        self.comm = disp.comm
        cells = np.nonzero(disp.bulk.cracking)[0]
        self.cells = cells
        Gc = np.empty(len(cells))
        ell = np.empty(len(cells))
        mats = lm.tri_material[cells]
        for i, name in enumerate(lm.materials):
            sel = mats == i
            if np.any(sel):
                Gc[sel] = params.materials[name].Gc
                ell[sel] = params.materials[name].l
        model = params.model
        self.model = model.damage
        self.irreversibility = model.irreversibility
        if self.model == "AT1" and self.irreversibility != "bounds":
            raise ValueError("model.damage = AT1 needs model.irreversibility = bounds")
        self.k = model.residual_stiffness
        self.op = DamageOperator(lm, self.D, cells, Gc, ell, self.model)
        self.dloc = self.D.local_vec()
        disp.d = self.dloc.getArray()     # the u-problem reads d through this view
        self.x = self.D.global_vec()
        self.A = self.D.matrix()
        self.history = np.zeros(len(cells))  # history of psi+ (Miehe), per cracking cell
        self.history_accepted = self.history.copy()  # its value at the last accepted step
        self.lb = self.D.global_vec()     # d of the last accepted step (bounds mode)
        self.ub = self.D.global_vec()
        self.ub.set(1.0)
        self._work = self.D.local_vec()
        self._psi = np.zeros(len(cells))
        if self.irreversibility == "history" and self.model == "AT2":
            self.solver = LinearDamageSolver(self.comm, self.A)
            self.b = self.D.global_vec()
        else:
            self.solver = BoundedDamageSolver(self.comm, self, self.A)

    # driving force --------------------------------------------------------------------------
    def driving(self, scale: float = 1.0) -> np.ndarray:
        """The driving energy at the current u, times `scale` (the square of a load ratio:
        at fixed damage u is homogeneous of degree one in the load, psi of degree two)."""
        psi = self.disp.bulk.driving_energy(self.disp.u)[self.cells]
        if scale != 1.0:
            psi = psi * scale
        if self.irreversibility == "history":
            self.history = np.maximum(self.history_accepted, psi)
            return self.history
        return psi

    # TAO callbacks ------------------------------------------------------------------------
    def _local(self, x):
        self.D.dm.globalToLocal(x, self.dloc, addv=PETSc.InsertMode.INSERT_VALUES)

    def objective_gradient(self, x, grad):
        self._local(x)
        d = self.dloc.getArray()
        el, fr = self.op.energy(d, self._psi, self.k)
        self._work.setArray(self.op.gradient(d, self._psi))
        grad.zeroEntries()
        self.D.dm.localToGlobal(self._work, grad, addv=PETSc.InsertMode.ADD_VALUES)
        return self.comm.tompi4py().allreduce(el + fr)

    def hessian(self, x, hess):
        hess.zeroEntries()
        self.op.add_hessian(hess, self._psi)
        hess.assemble()

    # solve ------------------------------------------------------------------------------------
    def solve(self, scale: float = 1.0, change: float = 0.0) -> float:
        """Update d at the current u (its driving energy times `scale`: the u of the load
        sqrt(scale) times the current one); returns the global L-inf change of d.
        `change` > 0: an intermediate update of the staggered loop, the last damage change
        (the linear AT2 solve then stops at its forcing term, LinearDamageSolver)."""
        with phase("d-solve"):
            return self._solve(scale, change)

    def _solve(self, scale: float, change: float = 0.0) -> float:
        self._psi = self.driving(scale)
        old = self.x.copy()
        if isinstance(self.solver, LinearDamageSolver):
            self.hessian(self.x, self.A)
            self._work.setArray(self.op.rhs_history(self._psi))
            self.b.zeroEntries()
            self.D.dm.localToGlobal(self._work, self.b, addv=PETSc.InsertMode.ADD_VALUES)
            self.solver.solve(self.b, self.x, change)
        else:
            self.solver.solve(self.x, self.lb, self.ub)
        self._local(self.x)
        old.axpy(-1.0, self.x)
        return old.norm(PETSc.NormType.INFINITY)

    def set_global(self, arr_global: PETSc.Vec) -> None:
        arr_global.copy(self.x)
        self._local(self.x)

    def commit(self) -> None:
        """The step is accepted: freeze the history and the lower bound."""
        self.history_accepted = self.history.copy()
        self.x.copy(self.lb)

    def set_within_bounds(self, values: np.ndarray, mapped: np.ndarray) -> None:
        """d <- `values` (this rank's owned entries; a mixed iterate) kept within
        [min(d_prev_step, G(d)), max(1, G(d))], G(d) = `mapped` the plain update's output:
        the bounds of irreversibility, widened so that they never change the plain map's
        own output. The bounded (TAO) solves keep G(d) in [d_prev_step, 1] anyway; the
        linear AT2-history solve does not (P1 has no maximum principle: d overshoots 1 and
        dips below the last step's d by ~1e-4 near the crack), and clipping its fixed point
        would leave that gap as a residual for ever (measured: the staggered loop stagnated
        at |dd| = 1.07e-4 with the plain bounds)."""
        lo = np.minimum(mapped, self.lb.getArray(readonly=True))
        up = np.maximum(mapped, self.ub.getArray(readonly=True))
        self.x.setArray(np.clip(values, lo, up))
        self._local(self.x)

    def drive_excess(self) -> PETSc.Vec | None:
        """The gradient in d of stored + fracture energy at the current state, where the
        damage equation holds with its own drive: the gradient of int g(d) (psi+ - drive),
        psi+ the energy the stored energy degrades (a global vector; None for a
        variational model, where it vanishes). The history field (drive >= psi+ where the
        load fell) and the hybrid split (drive 0 where psi+ < psi-) make it nonzero: along
        the path d/dt (stored + fracture) = external power + excess . d', the work of a
        drive that is not the energy's derivative (EnergyLedger)."""
        if self.irreversibility != "history" and self.disp.bulk.split != "hybrid":
            return None
        disp = self.disp
        d = self.dloc.getArray()
        pp = disp.bulk.degraded_energy(disp.u, d)[self.cells]
        drive = self.history if self.irreversibility == "history" else \
            disp.bulk.driving_energy(disp.u)[self.cells]
        self._work.setArray(self.op.degradation_gradient(d, pp - drive))
        f = self.D.global_vec()
        self.D.dm.localToGlobal(self._work, f, addv=PETSc.InsertMode.ADD_VALUES)
        return f

    def fracture_energy(self) -> float:
        _, fr = self.op.energy(self.dloc.getArray(), np.zeros(len(self.cells)), self.k)
        return self.comm.tompi4py().allreduce(fr)

    def max_damage(self) -> float:
        return self.x.max()[1] if self.x.getSize() else 0.0
