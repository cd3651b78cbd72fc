"""The coupled problem of one scene: mesh, loading, constraints, the displacement and
damage sub-problems, the staggered solver, and the state of the fields.

The state of the fields is one list, `STATE`: the displacement u, the damage d and its
history field, the broken and closed flags of every interface point, the load, the
energy dissipated by broken points and the free macro strains of a periodic cell.
`save`/`restore` keep it in memory on each rank (a retried step), `state_rows` /
`load_state_rows` give and take each rank's rows of it for a checkpoint, which holds it in
the mesh's natural numbering (a restart may use another number of ranks); the checkpoint
also holds the load and damage of the state before the last accepted step (`last_step`,
the predictor of a dissipation-controlled step).
"""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..fem.constraints import cell_sets, periodic_sets, resolve
from ..mesh.build import build_mesh
from ..mesh.cell import geometry_of
from ..mesh.from_arrays import nearest_circle_periodic
from ..solvers.staggered import AlternateMinimisation
from .damage import DamageProblem
from .displacement import DisplacementProblem
from .energy import EnergyLedger
from .events import InterfacePoints
from .loading import Loading

STATE = ("u", "d", "history", "broken", "closed", "load", "dissipated", "free_strain")


def cell_setup(lm, params):
    """(geometry, loading, displacement constraint sets) of a scene's cell on `lm`."""
    geometry = geometry_of(lm.bounds, [(*f[:3], m) for f, m in
                                       zip(lm.fibers, lm.fiber_materials)],
                           "periodic" if lm.period is not None else params.geometry.symmetry)
    loading = Loading.from_params(params.loading)
    symmetry = geometry.cell.symmetry
    sets = resolve(lm, geometry.cell, periodic_sets() if symmetry == "periodic"
                   else cell_sets(symmetry, loading.controlled))
    return geometry, loading, sets


class Simulation:
    def __init__(self, params, comm=PETSc.COMM_WORLD):
        self.params = params
        self.comm = comm
        self.lm = lm = build_mesh(params.geometry, params.mesh, comm)
        self.geometry, self.loading, sets = cell_setup(lm, params)
        self.disp = DisplacementProblem(lm, params, sets, self.loading, comm)
        self.dmg = DamageProblem(self.disp, params) if self.disp.D is not None else None
        self.stag = AlternateMinimisation.from_params(self.disp, self.dmg, params.solver)
        # the x-displacement of the right edge per unit eps_xx (history's delta_x)
        self.half_cell = self.geometry.cell.xmax - self.geometry.cell.origin[0]
        self.ledger = EnergyLedger(self.disp, self.dmg)
        # the state before the last accepted step (its load, its damage): a predictor
        self._load_prev = self._load_acc = 0.0
        self._d_prev = self.dmg.x.duplicate() if self.dmg is not None else None
        if self._d_prev is not None:
            self._d_prev.zeroEntries()
        self._damage_fiber = self._nearest_fiber()

    # state ------------------------------------------------------------------------------
    def save(self) -> dict:
        """In-memory copy of the state (this rank's part), for a retry."""
        d = self.disp
        s = {"u": d.x.copy(), "broken": d.broken.copy(), "closed": d.closed.copy(),
             "load": d.load, "dissipated": d.dissipated, "free_strain": d.free_strain.copy()}
        if self.dmg is not None:
            s.update(d=self.dmg.x.copy(), history=self.dmg.history.copy())
        return s

    def restore(self, s: dict) -> None:
        d = self.disp
        s["u"].copy(d.x)
        d.broken[:] = s["broken"]
        d.closed[:] = s["closed"]
        d.dissipated = s["dissipated"]
        d.free_strain[:] = s["free_strain"]
        self.ledger.clear_waypoint()
        d.set_load(s["load"])
        d._to_local(d.x)
        if self.dmg is not None:
            self.dmg.set_global(s["d"])
            self.dmg.history = s["history"].copy()

    def state_rows(self) -> tuple[dict, dict, dict]:
        """Collective: the (accepted) state for a checkpoint, as (rows, extra, scalars):
        this rank's rows of every field (all local vertices, cells, cohesive cells; the
        kinds of output/checkpoint.KIND), the small arrays every rank holds alike, and the
        scalars (rank 0's values count)."""
        d, lm = self.disp, self.lm
        rows = {"u": d.V.vertex_values(d.u), "broken": d.broken.astype(np.int8),
                "closed": d.closed.astype(np.int8)}
        if self.dmg is not None:
            hist = np.zeros(len(lm.tri))
            hist[self.dmg.cells] = self.dmg.history
            rows["d"] = self.dmg.D.vertex_values(d.d)
            rows["history"] = hist
            prev = self.dmg.D.local_vec()
            self.dmg.D.dm.globalToLocal(self._d_prev, prev,
                                        addv=PETSc.InsertMode.INSERT_VALUES)
            rows["d_prev"] = self.dmg.D.vertex_values(prev.getArray())
        mc = self.comm.tompi4py()
        scalars = {"load": d.load, "dissipated": mc.allreduce(d.dissipated),
                   "load_prev": self._load_prev}
        return rows, {"free_strain": d.free_strain.copy()}, scalars

    def load_state_rows(self, rows: dict, extra: dict, scalars: dict) -> None:
        """Collective: set the state from a checkpoint's rows (this rank's, as `state_rows`
        gives them), its small arrays and its scalars (the same on every rank)."""
        mc = self.comm.tompi4py()
        d = self.disp
        # checkpoints from before periodic cells have no free strains (they had none)
        d.free_strain[:] = np.asarray(extra.get("free_strain", np.zeros(3)), dtype=float)
        d.set_load(float(scalars["load"]))
        m = d.V.vertex_mask
        d.u[d.V.vdof[m]] = np.asarray(rows["u"])[m]
        d.V.to_global(d.uloc, d.x, add=False)
        d._to_local(d.x)
        d.broken[:] = np.asarray(rows["broken"]) != 0
        d.closed[:] = np.asarray(rows["closed"]) != 0
        d.dissipated = float(scalars["dissipated"]) if mc.Get_rank() == 0 else 0.0
        if self.dmg is not None:
            dmg = self.dmg
            self._damage_from_rows(rows["d"], dmg.dloc, dmg.x)
            dmg._local(dmg.x)
            dmg.history = np.asarray(rows["history"])[:, 0][dmg.cells].copy()
            dmg.commit()
            # checkpoints from before the predictor: no previous state (no prediction)
            self._damage_from_rows(rows.get("d_prev", rows["d"]), dmg.D.local_vec(),
                                   self._d_prev)
        self._load_acc = d.load
        self._load_prev = float(scalars.get("load_prev", d.load))

    def _damage_from_rows(self, values, loc: PETSc.Vec, g: PETSc.Vec) -> None:
        """A damage field per local vertex (a checkpoint's rows) into the global vector g,
        through the local vector loc."""
        D = self.dmg.D
        dv = np.asarray(values).reshape(len(values), -1)[:, 0]
        md = D.vertex_mask
        loc.getArray()[D.vdof[md, 0]] = dv[md]
        D.to_global(loc, g, add=False)

    def fresh_preconditioners(self) -> None:
        """Rebuild the u- and d-preconditioners at their next solve (and the u-solve's
        force scale), as a run restarted from this state does: with reused ones the
        iterates depend on when the last one was built (at the solver tolerances), and a
        restart has to continue the same sequence of numbers to give the same results."""
        self.disp.solver.renew()
        if self.dmg is not None and hasattr(self.dmg.solver, "pc"):
            self.dmg.solver.pc.invalidate()

    # solving (the problem strain control drives) -----------------------------------------
    def solve_at(self, load: float, stop=None):
        """Solve at `load` (not yet accepted: the stepper may restore and retry).

        Predictor: the last solution scaled by the load ratio. The boundary values are
        proportional to the load and, at fixed damage and interface state, the bulk
        response is positively homogeneous of degree one (every split is), so the
        prediction is exact up to the cohesive law of the intact interface; starting from
        the last solution with only the boundary moved costs one more Newton iteration in
        every load step."""
        self._predict(load)
        return self.stag.solve(stop)

    def _predict(self, load: float) -> None:
        """Move to `load` with the last solution scaled by the load ratio (solve_at)."""
        delta = load * self.half_cell
        d0 = self.disp.load * self.half_cell
        if d0 != 0.0 and delta != 0.0:
            self.disp.x.scale(delta / d0)
            self.disp.free_strain *= delta / d0
        self.disp.set_load(load)

    def accept(self) -> None:
        """The step is accepted: freeze history/bounds, book the external work; keep the
        load and damage of the state before it (last_step)."""
        if self.dmg is not None:
            self.dmg.lb.copy(self._d_prev)
            self.dmg.commit()
        self._load_prev, self._load_acc = self._load_acc, self.disp.load
        self.ledger.accept()

    def last_step(self) -> tuple[float, np.ndarray]:
        """(load change, this rank's owned damage change) of the last accepted step."""
        return (self._load_acc - self._load_prev,
                self.dmg.x.getArray(readonly=True) - self._d_prev.getArray(readonly=True))

    def can_debond(self) -> bool:
        """Collective: whether any interface point can break (breakable, and there is an
        interface)."""
        return self.disp.breakable and self.comm.tompi4py().allreduce(len(self.lm.coh)) > 0

    def intact_criterion(self, load: float) -> float:
        """Largest failure-criterion value of the interface, solved at `load` with the
        interface held intact (collective)."""
        self.solve_frozen(load)
        f = self.disp.criterion()
        return self.comm.tompi4py().allreduce(float(f.max()) if f.size else 0.0, op=MPI.MAX)

    @contextmanager
    def _frozen_interface(self):
        """No interface point may break inside (the setting is restored after)."""
        d = self.disp
        keep = d.breakable
        d.breakable = False
        try:
            yield
        finally:
            d.breakable = keep

    # what event control drives (solvers/event_control.py) ---------------------------------
    def solve_frozen(self, load: float, stop=None):
        """The staggered solve at `load` with no interface point allowed to break (`stop`:
        AlternateMinimisation.solve's early-end test)."""
        with self._frozen_interface():
            return self.solve_at(load, stop)

    def solve_u_frozen(self, load: float, change: float = 0.0) -> tuple[int, int]:
        """One u-solve at `load` and the current damage, no interface point allowed to
        break; returns its (Newton, linear) iterations. `change` > 0: an intermediate solve
        (the last damage change; DisplacementProblem.solve)."""
        stats = self.disp.solver.stats
        n0, l0 = stats["newton"], stats["linear"]
        with self._frozen_interface():
            self._predict(load)
            self.disp.solve(change)
        return stats["newton"] - n0, stats["linear"] - l0

    def damage_update(self, scale: float = 1.0) -> float:
        """One d-solve at the current u with the driving energy times `scale` (the u of
        the load sqrt(scale) times the current one); the L-inf change of d."""
        return self.dmg.solve(scale)

    def damage_values(self) -> np.ndarray:
        """A copy of this rank's owned damage values."""
        return self.dmg.x.getArray(readonly=True).copy()

    def set_damage_values(self, values: np.ndarray, mapped: np.ndarray) -> None:
        """Set this rank's owned damage values (a mixed iterate), kept within the bounds of
        irreversibility widened to contain `mapped`, the plain update's values
        (DamageProblem.set_within_bounds)."""
        self.dmg.set_within_bounds(values, mapped)

    def bulk_cracks(self) -> bool:
        """Whether there is a cracking bulk material."""
        return self.dmg is not None

    def bulk_dissipation(self) -> float:
        """The bulk fracture energy now (collective; 0 without a cracking material)."""
        return self.dmg.fracture_energy() if self.dmg is not None else 0.0

    def elastic_energy(self) -> float:
        """The stored elastic energy of the bulk now (collective)."""
        return self.ledger.elastic()

    def intact_max(self) -> float:
        """Largest failure criterion of the intact interface points (collective; 0 when
        none can break)."""
        d = self.disp
        f = d.criterion()[~d.broken] if d.breakable else d.criterion()[:0]
        return self.comm.tompi4py().allreduce(float(f.max()) if f.size else 0.0, op=MPI.MAX)

    def break_batch(self, tie: float, most: int) -> int:
        """Break the intact points whose criterion is within `tie` (relative) of the
        largest, at most `most` of them, the largest first (ties in the natural order, the
        same on any number of ranks); collective, returns how many broke."""
        d, lm = self.disp, self.lm
        f = d.criterion()
        ids = 2 * lm.coh_source[:, None] + np.arange(2)[None, :]
        ok = ~d.broken
        local = np.column_stack([f[ok], ids[ok]]) if ok.any() else np.zeros((0, 2))
        allf = np.concatenate(self.comm.tompi4py().allgather(local))
        if not len(allf):
            return 0
        fmax = allf[:, 0].max()
        cand = allf[allf[:, 0] >= fmax * (1.0 - tie)]
        cand = cand[np.lexsort((cand[:, 1], -cand[:, 0]))][:most]
        pick = np.isin(ids, cand[:, 1].astype(np.int64)) & ok
        return d.break_points(pick)

    def load_stress(self) -> float:
        """The average stress conjugate to the load parameter (collective)."""
        return float(self.disp.average_stress()[self.loading.component])

    def accounted_energy(self, waypoint: bool = False) -> float:
        """Stored + dissipated energy now (collective); `waypoint`: the state is on the
        step's path for the external work (EnergyLedger.waypoint)."""
        if waypoint:
            self.ledger.waypoint()
        return self.ledger.energies()["accounted"]

    def pending_supply(self) -> float:
        """The energy supplied since the accepted state (external work and a
        non-variational drive's, EnergyLedger.pending_supply; collective)."""
        return self.ledger.pending_supply()

    def book_released(self, energy: float) -> None:
        """Add `energy` (a global value) to the interface dissipation (rank 0's share)."""
        if self.comm.getRank() == 0:
            self.disp.dissipated += float(energy)

    def predict_onset(self):
        """Load at which the intact interface's criterion first reaches 1, predicted from
        the current (linear, undamaged) state; None if the state is not linear."""
        mc = self.comm.tompi4py()
        if not self.disp.breakable or mc.allreduce(int(self.disp.broken.sum())) > 0:
            return None
        # AT2 damages a little from the start; a small damage keeps the response nearly
        # linear, and the prediction is refreshed every step as the onset nears.
        if self.dmg is not None and self.dmg.max_damage() > 0.25:
            return None
        if self.disp.load <= 0:
            return None
        f = self.disp.criterion()
        fmax = mc.allreduce(float(f.max()) if f.size else 0.0, op=MPI.MAX)
        if fmax <= 0:
            return None
        # scaled as the right edge's displacement (the rounding of the runs before the
        # loading was a macro strain, kept so that their results stay the same)
        delta = self.disp.load * self.half_cell
        return delta * fmax ** -0.25 / self.half_cell

    # results ----------------------------------------------------------------------------
    def point_angles(self):
        """(polar angle in degrees about its fiber's centre from the load axis x, fiber) of
        every local interface point, (nc * 2,) in `coh` order."""
        lm = self.lm
        pts = self.disp.coh.points.reshape(-1, 2)
        fib = np.repeat(np.clip(lm.coh_fiber, 0, max(len(lm.fibers) - 1, 0)), 2)
        rel = lm.min_image(pts - np.array([f[:2] for f in lm.fibers])[fib]) \
            if len(lm.fibers) and len(pts) else pts
        ang = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))
        # in (-180, 180]: a point on the left pole reads 180 whatever the sign of the
        # round-off in its y (a mesh node on a symmetry line sits at y = +-1e-17)
        return np.where(ang <= -180.0 + 1e-9, ang + 360.0, ang), fib

    def interface_points(self) -> InterfacePoints:
        """Collective: every interface point of the mesh on every rank, in natural order."""
        lm, d = self.lm, self.disp
        ang, fib = self.point_angles()
        local = np.column_stack([
            2 * lm.coh_source.repeat(2) + np.tile([0, 1], len(lm.coh_source)),
            ang, d.broken.ravel(), fib,
            # the fiber side has no damage: twice the mean of the two sides is the matrix's
            d.coh.dbar(d.d).ravel() * 2.0]) if len(ang) else np.zeros((0, 5))
        a = np.concatenate(self.comm.tompi4py().allgather(local))
        a = a[np.argsort(a[:, 0], kind="stable")]
        return InterfacePoints(angle=a[:, 1], broken=a[:, 2].astype(bool),
                               fiber=a[:, 3].astype(np.int64), damage=a[:, 4],
                               mirror=np.array(self.geometry.mirrors(), bool).reshape(-1, 2))

    def _nearest_fiber(self):
        """For each local damage dof, the fiber whose surface is nearest (the matrix
        around each fiber, for its kink)."""
        if self.dmg is None or not len(self.lm.fibers):
            return None
        D = self.dmg.D
        v = np.flatnonzero(D.vertex_mask)
        # a grid search: the search over every fiber took 518 s of a 4M-cell RVE's set-up
        # with 6000 fibers (docs/rve.md). Damage dofs lie outside the fibers, where the
        # distance to a circle and its absolute value agree.
        near = nearest_circle_periodic(self.lm.coords[v], np.asarray(self.lm.fibers)[:, :3],
                                       self.lm.period)
        fiber = np.full(D.nlocal_dofs, -1, dtype=np.int64)
        fiber[D.vdof[v, 0]] = near
        return fiber

    def fiber_damage(self) -> np.ndarray | None:
        """Collective: the largest bulk damage in each fiber's part of the matrix."""
        if self._damage_fiber is None:
            return None
        out = np.full(len(self.lm.fibers), 0.0)
        sel = self._damage_fiber >= 0
        np.maximum.at(out, self._damage_fiber[sel], self.disp.d[sel])
        total = np.empty_like(out)
        self.comm.tompi4py().Allreduce(out, total, op=MPI.MAX)
        return total

    def energies(self) -> dict:
        return self.ledger.energies()
