"""Energy bookkeeping of a run: stored, dissipated, external work and the balance error.

External work is the trapezoidal rule on the reactions at every constrained dof
(W += 1/2 (r_n-1 + r_n) . (u_n - u_n-1)), so it holds for any displacement BC (uniaxial,
biaxial, symmetry edges do no work). The balance

    W_ext = E_elastic + E_interface_stored + E_bulk_fracture + D_interface + error

closes up to the trapezoidal error on stable steps. It does not close across unstable
events (a debond or a crack jumping within one step under displacement control: the
released energy beyond the dissipation has no place in a quasi-static model) nor for the
energy the interface releases when the bulk damage next to it lowers its stiffness
(PF-CZM coupling, not a dissipation the interface law books).

With a drive that is not the energy's derivative the stored and dissipated energy does
not grow with the external work: the history field (Miehe) keeps driving damage with the
largest past psi+ where the load fell (more energy), the hybrid split degrades the whole
energy but is driven by psi+ only, and by none where psi+ < psi-.
Along the path d/dt (E_elastic + E_bulk_fracture) = P_ext + f . d', with
f = grad_d int g(d) (psi+ - drive) (DamageProblem.drive_excess; zero for a variational
model), so the ledger books that work too (`nonvariational_work`, the trapezoidal rule on
f . (d_n - d_n-1)) and the balance is

    W_ext + W_drive = E_elastic + E_interface_stored + E_bulk_fracture + D_interface + error.

Under event control (`loading.control = "dissipation"`, solvers/event_control.py) an
interface event happens at a held load: the work of the step is integrated through the
equilibrium just before the break (`waypoint`), and the stored energy the break releases is
booked as the breaking points' dissipation, so the balance closes across interface events;
a running crack is traced by dissipation-controlled steps whose size keeps each step's
balance near a fixed fraction of its dissipation, so it closes there too (measured on the
coarse default scene: W_drive 1.3 % of W with the history field; without it the balance
was off by -0.99 %, with it 4.3e-4 at every step; 4.0e-4 with bounds; docs/solvers.md).
"""
from __future__ import annotations

import numpy as np


class EnergyLedger:
    def __init__(self, disp, dmg=None):
        self.disp = disp
        self.dmg = dmg
        self.mc = disp.comm.tompi4py()
        self.r, self.u = disp.boundary_state()
        self.work = 0.0
        self.nonvariational = 0.0
        self._nv = self._drive_state()
        self._via = None

    def _drive_state(self):
        """(drive excess, d) now (DamageProblem.drive_excess), None for a variational
        model."""
        f = self.dmg.drive_excess() if self.dmg is not None else None
        return None if f is None else (f, self.dmg.x.copy())

    def waypoint(self) -> None:
        """The state now is on the step's path (an equilibrium before a break at held
        load): the work of the step is integrated through it."""
        self._via = self.disp.boundary_state(), self._drive_state()

    def clear_waypoint(self) -> None:
        self._via = None

    def _pending(self):
        """(external work, drive's work, the state now) from the last accepted state to
        now (collective)."""
        r, u = self.disp.boundary_state()
        nv = self._drive_state()
        dw, dnv = 0.0, 0.0
        r0, u0, nv0 = self.r, self.u, self._nv
        if self._via is not None:
            (rv, uv), nvv = self._via
            dw += 0.5 * float(np.dot(r0 + rv, uv - u0))
            dnv += self._drive_work(nv0, nvv)
            r0, u0, nv0 = rv, uv, nvv
        dw += 0.5 * float(np.dot(r0 + r, u - u0))
        return self.mc.allreduce(dw), dnv + self._drive_work(nv0, nv), (r, u, nv)

    def pending_supply(self) -> float:
        """The energy supplied (external work and the drive's) from the last accepted
        state to now, not booked (collective)."""
        dw, dnv, _ = self._pending()
        return dw + dnv

    def accept(self) -> None:
        """Advance the external work to the current (accepted) state."""
        dw, dnv, (self.r, self.u, self._nv) = self._pending()
        self.work += dw
        self.nonvariational += dnv
        self._via = None

    @staticmethod
    def _drive_work(a, b) -> float:
        """The drive's work from state a to state b (trapezoidal; collective)."""
        if a is None or b is None:
            return 0.0
        (fa, da), (fb, db) = a, b
        return 0.5 * (fa.dot(db) - fa.dot(da) + fb.dot(db) - fb.dot(da))

    def elastic(self) -> float:
        """The stored elastic energy of the bulk (collective)."""
        d = self.disp
        return self.mc.allreduce(d.bulk.energies(d.u, d.d))

    def energies(self) -> dict:
        d = self.disp
        mc = self.mc
        el = self.elastic()
        stored = mc.allreduce(d.coh.energy(d.u, d.d, d.broken, d.closed))
        frac = self.dmg.fracture_energy() if self.dmg is not None else 0.0
        diss = mc.allreduce(d.dissipated)
        total = el + stored + frac + diss
        w, nv = self.work, self.nonvariational
        err = (w + nv - total) / w if abs(w) > 0 else 0.0
        return {"elastic": el, "interface_stored": stored, "bulk_fracture": frac,
                "interface_dissipated": diss, "external_work": w,
                "nonvariational_work": nv, "balance_error": err, "accounted": total}

    def reset(self, work: float, nonvariational: float = 0.0) -> None:
        """Continue from the current state with `work` (and the drive's work
        `nonvariational`) done so far (restart)."""
        self.r, self.u = self.disp.boundary_state()
        self._nv = self._drive_state()
        self.work = float(work)
        self.nonvariational = float(nonvariational)
