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

Under event control (`loading.control = "dissipation"`, solvers/event_control.py) an
interface event happens at a held load: the work of the step is integrated through the
equilibrium just before the break (`waypoint`), and the stored energy the break releases is
booked as the breaking points' dissipation, so the balance closes across interface events;
a running crack is traced by dissipation-controlled steps, so it closes there too, to the
trapezoidal error, with the variational AT2/AT1 (`model.irreversibility = "bounds"`). The
history field (Miehe) is not variational: where the load falls the history stays above
the driving energy and the damage it drives dissipates more than the stored energy
released (measured: -0.9 % of W at the end of the coarse default scene, -1.16 % with tau
and tau/2 alike in an earlier variant; -2.8 % at the paper's resolution).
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
        self._via = None

    def waypoint(self) -> None:
        """The state now is on the step's path (an equilibrium before a break at held
        load): the work of the step is integrated through it."""
        self._via = self.disp.boundary_state()

    def clear_waypoint(self) -> None:
        self._via = None

    def accept(self) -> None:
        """Advance the external work to the current (accepted) state."""
        r, u = self.disp.boundary_state()
        dw = 0.0
        r0, u0 = self.r, self.u
        if self._via is not None:
            rv, uv = self._via
            dw += 0.5 * float(np.dot(r0 + rv, uv - u0))
            r0, u0 = rv, uv
        dw += 0.5 * float(np.dot(r0 + r, u - u0))
        self.work += self.mc.allreduce(dw)
        self.r, self.u = r, u
        self._via = None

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
        w = self.work
        err = (w - total) / w if abs(w) > 0 else 0.0
        return {"elastic": el, "interface_stored": stored, "bulk_fracture": frac,
                "interface_dissipated": diss, "external_work": w, "balance_error": err,
                "accounted": total}

    def reset(self, work: float) -> None:
        """Continue from the current state with `work` done so far (restart)."""
        self.r, self.u = self.disp.boundary_state()
        self.work = float(work)
