"""The coupled problem of one scene: fields, staggered solver, state save/restore,
checkpoint snapshots and the derived results (angles, energies)."""
from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..mesh.build import build_mesh
from ..solvers.staggered import AlternateMinimisation
from .damage import DamageProblem
from .displacement import DisplacementProblem
from .energy import EnergyLedger


class Simulation:
    """The coupled problem of one scene, with save/restore of its state."""

    def __init__(self, scene, comm=PETSc.COMM_WORLD):
        self.scene = scene
        self.comm = comm
        self.lm = build_mesh(scene, comm)
        self.disp = DisplacementProblem(self.lm, scene, comm)
        self.dmg = DamageProblem(self.disp, scene) if self.disp.D is not None else None
        g = scene.get
        self.stag = AlternateMinimisation(
            self.disp, self.dmg, tol=float(g("solver.staggered_tol") or 1e-3),
            max_it=int(g("solver.staggered_max_it") or 300),
            acceleration=g("solver.acceleration") or "anderson",
            omega=float(g("solver.overrelax") or 1.0),
            depth=int(g("solver.anderson_depth") or 5))
        self.half_cell = 0.5 * self.disp.bc.cell
        self.ledger = EnergyLedger(self.disp, self.dmg)

    # state ------------------------------------------------------------------------------------
    def save(self):
        """In-memory state of the last accepted step, for a retry."""
        s = {"x": self.disp.x.copy(), "broken": self.disp.broken.copy(),
             "closed": self.disp.closed.copy(), "delta": self.disp.delta,
             "dissipated": self.disp.dissipated}
        if self.dmg is not None:
            s.update(d=self.dmg.x.copy(), H=self.dmg.H.copy())
        return s

    def restore(self, s):
        s["x"].copy(self.disp.x)
        self.disp.broken[:] = s["broken"]
        self.disp.closed[:] = s["closed"]
        self.disp.dissipated = s["dissipated"]
        self.disp.set_load(s["delta"])
        self.disp._to_local(self.disp.x)
        if self.dmg is not None:
            self.dmg.set_global(s["d"])
            self.dmg.H = s["H"].copy()

    # checkpoint: the accepted state in the natural numbering (any number of ranks) -----
    def snapshot(self) -> dict | None:
        """Collective: the accepted state gathered to rank 0 (None elsewhere)."""
        from ..output.gather import (gather_cell_field, gather_cohesive_field,
                                     gather_vertex_field)
        d, lm = self.disp, self.lm
        out = {"u": gather_vertex_field(lm, d.V.vertex_values(d.u)),
               "broken": gather_cohesive_field(lm, d.broken.astype(np.int8)),
               "closed": gather_cohesive_field(lm, d.closed.astype(np.int8))}
        if self.dmg is not None:
            H = np.zeros(len(lm.tri))
            H[self.dmg.cells] = self.dmg.H_step
            out["d"] = gather_vertex_field(lm, self.dmg.D.vertex_values(d.d))
            out["H"] = gather_cell_field(lm, H)
        mc = self.comm.tompi4py()
        scalars = {"delta": d.delta, "dissipated": mc.allreduce(d.dissipated)}
        return None if mc.Get_rank() else {"arrays": out, "scalars": scalars}

    def load_snapshot(self, snap: dict | None) -> None:
        """Collective: set the state from a `snapshot` (given on rank 0)."""
        mc = self.comm.tompi4py()
        snap = mc.bcast(snap, root=0)
        a, sc = snap["arrays"], snap["scalars"]
        d, lm = self.disp, self.lm
        vs = lm.vertex_source
        d.set_load(float(sc["delta"]))
        m = d.V.vertex_mask
        d.u[d.V.vdof[m]] = np.asarray(a["u"])[vs[m]]
        d.V.to_global(d.uloc, d.x, add=False)
        d._to_local(d.x)
        d.broken[:] = np.asarray(a["broken"])[lm.coh_source].astype(bool)
        d.closed[:] = np.asarray(a["closed"])[lm.coh_source].astype(bool)
        d.dissipated = float(sc["dissipated"]) if mc.Get_rank() == 0 else 0.0
        if self.dmg is not None:
            g = self.dmg
            dv = np.asarray(a["d"]).reshape(len(a["d"]), -1)[:, 0]
            md = g.D.vertex_mask
            loc = g.dloc.getArray()
            loc[g.D.vdof[md, 0]] = dv[vs[md]]
            g.D.to_global(g.dloc, g.x, add=False)
            g._local(g.x)
            g.H = np.asarray(a["H"])[lm.tri_source][g.cells].copy()
            g.commit()

    def fresh_preconditioners(self) -> None:
        """Rebuild the u- and d-preconditioners at their next solve, as a run restarted
        from this state does: with reused preconditioners the iterates depend on when the
        last one was built (at the solver tolerances), and a restart has to continue the
        same sequence of numbers to give the same results."""
        self.disp.solver.pc.invalidate()
        if self.dmg is not None and hasattr(self.dmg.solver, "pc"):
            self.dmg.solver.pc.invalidate()

    def step(self, strain: float):
        """Solve at `strain` (not yet accepted: the stepper may restore and retry).

        Predictor: the last solution scaled by the load ratio. The boundary values are
        proportional to the load and, at fixed damage and interface state, the bulk
        response is positively homogeneous of degree one (every split is), so the
        prediction is exact up to the cohesive law of the intact interface; starting from
        the last solution with only the boundary moved cost one more Newton iteration in
        every load step (measured: 27 -> 15 Newton iterations over 7 elastic steps, 64k cells)."""
        delta = strain * self.half_cell
        d0 = self.disp.delta
        if d0 != 0.0 and delta != 0.0:
            self.disp.x.scale(delta / d0)
        self.disp.set_load(delta)
        return self.stag.solve()

    def accept(self) -> None:
        """The step is accepted: freeze history/bounds, book the external work."""
        if self.dmg is not None:
            self.dmg.commit()
        self.ledger.accept()

    def intact_criterion(self, strain: float) -> float:
        """Largest failure-criterion value of the interface, solved at `strain` with the
        interface held intact (collective)."""
        d = self.disp
        keep = d.breakable
        d.breakable = False
        try:
            self.step(strain)
        finally:
            d.breakable = keep
        f = d.criterion()
        return self.comm.tompi4py().allreduce(float(f.max()) if f.size else 0.0, op=MPI.MAX)

    def locate_onset(self, load: float, target: float, state, tol: float = 1e-3):
        """Load in (load, target] at which the intact interface first reaches the
        criterion, to relative precision `tol`: secant steps on f ~ load^4 kept inside a
        bisection bracket, each an intact staggered solve from the state at `load`. The
        state is restored on return. None when the bracket does not hold an onset."""
        lo, hi = load, target
        t = target
        try:
            f = self.intact_criterion(t)
            if f < 1.0:
                return None
            for _ in range(30):
                if (hi - lo) <= tol * hi:
                    break
                t_new = t * f ** -0.25 if f > 0 else 0.5 * (lo + hi)
                if not (lo < t_new < hi):
                    t_new = 0.5 * (lo + hi)
                self.restore(state)
                t = t_new
                f = self.intact_criterion(t)
                if f >= 1.0:
                    hi = t
                else:
                    lo = t
                if abs(f - 1.0) < tol:  # |f - 1| < tol: t within tol/4 of the root
                    return t if f >= 1.0 else t * (1.0 + 0.25 * tol)
            return hi
        finally:
            self.restore(state)

    def predict_onset(self):
        """Strain at which the intact interface's criterion first reaches 1, predicted from
        the current (linear, undamaged) state; None if the state is not linear."""
        mc = self.comm.tompi4py()
        if not self.disp.breakable or mc.allreduce(int(self.disp.broken.sum())) > 0:
            return None
        # AT2 damages a little from the start; a small damage keeps the response nearly
        # linear, and the prediction is refreshed every step as the onset nears.
        if self.dmg is not None and self.dmg.max_damage() > 0.25:
            return None
        delta = self.disp.delta
        if delta <= 0:
            return None
        f = self.disp.criterion()
        fmax = mc.allreduce(float(f.max()) if f.size else 0.0, op=MPI.MAX)
        if fmax <= 0:
            return None
        return delta * fmax ** -0.25 / self.half_cell

    # results ---------------------------------------------------------------------------------
    def interface_angles(self):
        """Polar angle (deg, from the load axis, about each point's fiber centre) of every
        local interface point, and the local broken flags."""
        pts = self.disp.coh.points.reshape(-1, 2)
        fib = np.repeat(np.clip(self.lm.coh_fiber, 0, max(len(self.lm.fibers) - 1, 0)), 2)
        if len(self.lm.fibers) and len(pts):
            c = np.array([f[:2] for f in self.lm.fibers])[fib]
            rel = pts - c
        else:
            rel = pts
        return np.degrees(np.arctan2(rel[:, 1], rel[:, 0])), self.disp.broken.ravel(), fib

    def debond_angle(self) -> float | None:
        """Angular extent of the debond of fiber 0 from the pole of the load axis where it
        started: for each pole (0° and 180°) that the modelled interface reaches, the
        largest angular distance up to which every interface point is broken; the larger
        of the two. Two symmetric debonds give the same value; a single debond running
        past 90° (half cell) is measured as it is, not folded back. A quarter cell has no
        interface at 180°: that pole is skipped (else a fully broken quarter interface
        would read as 180°)."""
        ang, br, fib = self.interface_angles()
        mine = fib == 0
        mc = self.comm.tompi4py()
        every = np.sort(np.concatenate(mc.allgather(ang[mine] % 360.0)))
        if every.size == 0:
            return None
        spacing = float(np.diff(every).max()) if every.size > 1 else 360.0
        best = -1.0
        for pole in (0.0, 180.0):
            if np.abs((every - pole + 180.0) % 360.0 - 180.0).min() > spacing:
                continue
            dist = np.abs((ang[mine] - pole + 180.0) % 360.0 - 180.0)
            b = br[mine]
            first_intact = mc.allreduce(float(dist[~b].min()) if np.any(~b) else np.inf,
                                        op=MPI.MIN)
            inside = b & (dist < first_intact)
            ext = mc.allreduce(float(dist[inside].max()) if np.any(inside) else -1.0,
                               op=MPI.MAX)
            best = max(best, ext)
        return None if best < 0 else best

    def kink_angle(self, threshold: float = 0.95) -> float | None:
        """Polar angle of the interface point with the most damaged matrix side, once the
        bulk damage somewhere has reached `threshold` (where the crack leaves the interface)."""
        if self.dmg is None or self.dmg.max_damage() < threshold:
            return None
        ang, br, fib = self.interface_angles()
        db = self.disp.coh.dbar(self.disp.d).ravel() * 2.0  # matrix side only: fiber has no d
        cand = (float(db.max()), float(abs(ang[int(np.argmax(db))]))) if len(db) else (-1.0, 0.0)
        best = max(self.comm.tompi4py().allgather(cand))
        a = best[1]
        return 180.0 - a if a > 90.0 else a

    def energies(self) -> dict:
        return self.ledger.energies()
