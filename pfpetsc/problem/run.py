"""One run of a scene: the driver.

It owns the run state (problem/state.py, the checkpoint's content), a step controller and
a path control (solvers/stepping.py, solvers/strain_control.py), the event detector
(problem/events.py), and notifies the observers (problem/observers.py), which write every
output. The loop itself does no I/O.

Exit status of `Run.execute`: 0 finished (max strain or stress drop), 1 stopped early
(the step fell below the minimum; results so far kept), 2 cannot restart.
"""
from __future__ import annotations

import os
import sys
import time

from petsc4py import PETSc

from ..mesh.build import mesh_summary
from ..output.checkpoint import CheckpointError, read_checkpoint, write_checkpoint
from ..output.gather import serial_counts
from ..output.natural import NaturalLayout
from ..solvers import profiling
from ..solvers.profiling import phase, stage
from ..solvers.staggered import Heartbeat
from ..solvers.event_control import EventControl
from ..solvers.stepping import StepController, Stepper, StopRun
from ..solvers.strain_control import StrainControl
from .events import EventDetector
from .loading import LOAD_COLUMNS
from .observers import StepRecord, field_payload, standard_observers
from .simulation import Simulation
from .state import RunState, StateError
from .summary import build_summary, reset_peak_rss

CHECKPOINT_DIR = "checkpoint"
HEARTBEAT_S = 60.0   # a staggered solve longer than this prints a progress line this often


class Run:
    def __init__(self, params, out_dir, observers, restart: bool = False,
                 verbosity: int = 1, comm=None):
        self.params = params
        self.out_dir = str(out_dir)
        self.observers = list(observers)
        self.restart = bool(restart)
        self.verbosity = verbosity
        self.comm = PETSc.COMM_WORLD if comm is None else comm
        self.rank = self.comm.getRank()
        self.state = RunState()
        self.stop_message = ""
        self._summary = None
        reset_peak_rss()        # summary.json's "memory" is this run's, not the process's
        self._t0 = time.perf_counter()

    # set-up -------------------------------------------------------------------------------
    def _setup(self) -> None:
        with stage("setup"):
            self.sim = sim = Simulation(self.params, self.comm)
        lp = self.params.loading
        say = self._printer(2)
        # a failed step and its retry are worth a line at the default verbosity: a long
        # run that retries its crack step otherwise only shows it in the step's time
        warn = self._printer(1)
        self.controller = StepController(lp.initial_step, lp.min_step, lp.max_step)
        solver = self.params.solver
        self.path = EventControl(sim, lp.onset_tol, log=say, tau=lp.dissipation_step,
                                 balance=lp.dissipation_balance,
                                 stag_tol=solver.staggered_tol,
                                 max_it=solver.staggered_max_it,
                                 depth=solver.anderson_depth
                                 if solver.acceleration == "anderson" else 0) \
            if lp.control == "dissipation" \
            else StrainControl(sim, lp.onset_refine, lp.onset_tol, log=say)
        self.stepper = Stepper(self.controller, self.path, sim.save, sim.restore, log=warn)
        if warn is not None:
            sim.stag.progress = Heartbeat(warn, HEARTBEAT_S, load=lambda: sim.disp.load)
        dofs = {k: sp.global_size for k, sp in sim.disp.spaces.items()}
        dofs.setdefault("damage", 0)
        self.mesh_summary = mesh_summary(sim.lm, dofs)
        self.counts = serial_counts(sim.lm)
        self.layout = NaturalLayout(sim.lm)      # the checkpoint's parallel I/O
        self.detector = EventDetector(len(sim.lm.fibers), self.state.results,
                                      LOAD_COLUMNS[lp.path])
        self._ls_seen = {"shortened": 0, "extra_residuals": 0, "unresolved": 0}
        self._solves_seen = (0, 0)     # (u solves, macro passes) booked so far

    def _printer(self, verbosity: int):
        """A line printer on rank 0 from this verbosity on (None below it)."""
        if self.rank == 0 and self.verbosity >= verbosity:
            return lambda msg: print(f"  {msg}", flush=True)
        return None

    def _resume(self) -> str:
        """Collective: the state of the checkpoint in out_dir; an error text if there is
        none that fits."""
        fields = ("u", "broken", "closed") + \
            (("d", "history") if self.sim.dmg is not None else ())
        try:
            rows, extra, scalars, text = read_checkpoint(
                os.path.join(self.out_dir, CHECKPOINT_DIR), self.layout, self.counts,
                arrays=fields)
            self.state = RunState.from_json(text)
        except (CheckpointError, StateError) as e:
            return str(e)
        self.sim.load_state_rows(rows, extra, scalars)
        self.sim.ledger.reset(self.state.energy.work, self.state.energy.nonvariational)
        self.controller.restore_state(self.state.controller)
        self.path.restore_state(self.state.path)
        self.detector = EventDetector(len(self.sim.lm.fibers), self.state.results,
                                      LOAD_COLUMNS[self.params.loading.path])
        return ""

    def execute(self) -> int:
        profiling.reset()
        self._setup()
        if self.restart:
            err = self._resume()
            if err:
                if self.rank == 0:
                    print(f"pfpetsc: error: cannot restart: {err}", file=sys.stderr, flush=True)
                return 2
        elif self.rank == 0:
            os.makedirs(self.out_dir, exist_ok=True)
        # the record of the restored state: an event of it may still come (its peak)
        self.last = self._record(None) if self.restart and self.state.step else None
        self.first_step = self.state.step + 1
        for o in self.observers:
            o.on_start(self)
        with stage("stepping"):
            self._loop()
        if self.last is not None:
            events = self.detector.finish(self.state.step)
            for o in self.observers:
                o.on_event(self, self.last, events)
        for o in self.observers:
            o.on_end(self)
        return 0 if self.state.completed else 1

    # the loop -----------------------------------------------------------------------------
    def _loop(self) -> None:
        st, lp = self.state, self.params.loading
        while st.load < lp.max_strain * (1 - 1e-12):
            try:
                load, stats = self.stepper.advance(st.load, cap=lp.max_strain - st.load)
            except StopRun as e:
                st.stop_reason, st.completed, self.stop_message = "min_step", False, str(e)
                return
            self.sim.accept()
            st.load = load
            st.step += 1
            rec = self._record(stats)
            events = self.detector.update(rec.row, rec.points, rec.fiber_damage)
            for name, step in events:
                if step != rec.step and self.last is not None and self.last.step == step:
                    for o in self.observers:
                        o.on_event(self, self.last, [name])
            now = [name for name, step in events if step == rec.step]
            for o in self.observers:
                o.on_step(self, rec, now)
            prev, self.last = self.last, rec
            if self._broken(rec, prev):
                st.stop_reason = "stress_drop"
                return

    def _broken(self, rec, prev) -> bool:
        """The stress has dropped by `loading.stop_drop` of the peak, after the peak: beyond
        the peak strain. On a traced path the strain falls along the snap-backs, and the
        broken cell would be reloaded past the peak strain first: there it is also the
        first step that reloads (strain and stress rise, no interface event) with a secant
        stress / strain fallen by stop_drop too (the bottom of a debond snap-back is not
        the end: measured, n = 1, the whole interface debonds down to 16 % of the peak
        stress, but the secant stays at 106 % of the peak's)."""
        drop = self.params.loading.stop_drop
        peak, peak_strain = self.state.results.peak_of()
        cols = LOAD_COLUMNS[self.params.loading.path]
        strain, stress = (rec.row[c] for c in cols)
        if not (peak > 0 and stress < (1.0 - drop) * peak):
            return False
        beyond = self.state.load > peak_strain
        if beyond or not self.path.traced:
            return beyond
        if prev is None or rec.row.get("broken_new"):
            return False
        strain0, stress0 = (prev.row[c] for c in cols)
        return strain > strain0 and stress > stress0 and \
            stress * peak_strain < (1.0 - drop) * peak * strain

    def _record(self, stats) -> StepRecord:
        """The accepted step's record (stats None: the restored state of a restart)."""
        sim, st = self.sim, self.state
        sx, sy, sxy = (float(v) for v in sim.disp.average_stress())
        ex, ey, gxy = (float(v) for v in sim.disp.macro_strain())
        en = sim.energies()
        row = {"step": st.step, "delta_x": st.load * sim.half_cell, "strain_x": ex,
               "stress_x": sx, "strain_y": ey, "stress_y": sy, "strain_xy": gxy,
               "stress_xy": sxy,
               "energy_elastic": en["elastic"],
               "energy_interface_stored": en["interface_stored"],
               "energy_bulk_fracture": en["bulk_fracture"],
               "energy_interface_dissipated": en["interface_dissipated"],
               "external_work": en["external_work"],
               "nonvariational_work": en["nonvariational_work"],
               "energy_balance_error": en["balance_error"],
               # the AT2 history solve has no maximum principle: d overshoots 1 by ~1e-3
               # next to a crack (solvers/staggered.py); the reported value is clipped
               "max_damage": min(1.0, sim.dmg.max_damage()) if sim.dmg is not None else 0.0,
               "broken_fraction": sim.disp.broken_fraction(),
               "wall_time_s": round(st.wall_before + time.perf_counter() - self._t0, 3)}
        if stats is not None:
            strain, stress = (row[c] for c in LOAD_COLUMNS[self.params.loading.path])
            row.update(self._book(stats, en, stress, strain))
        return StepRecord(st.step, row, sim.interface_points(), sim.fiber_damage(),
                          field_payload(sim))

    def _book(self, stats, en, sx, ex) -> dict:
        """Book an accepted step: energy balance, iteration totals; its history columns."""
        st = self.state
        err, unstable = st.energy.book(en, sx, stats.broken_new, self.path.traced,
                                       self.path.jumped)
        for k in ("staggered", "newton", "linear"):
            setattr(st.totals, k, getattr(st.totals, k) + int(getattr(stats, k)))
        disp = self.sim.disp
        now = (disp.solver.stats["solves"], disp.macro_passes)
        st.totals.u_solves += now[0] - self._solves_seen[0]
        st.totals.macro_passes += now[1] - self._solves_seen[1]
        self._solves_seen = now
        ls = disp.solver.linesearch
        if ls is not None:
            # increments of this process's counters: the totals survive restarts
            seen, self._ls_seen = self._ls_seen, dict(ls.stats)
            st.totals.u_steps_shortened += ls.stats["shortened"] - seen["shortened"]
            st.totals.u_linesearch_residuals += (ls.stats["extra_residuals"]
                                                 - seen["extra_residuals"])
            st.totals.u_linesearch_unresolved += ls.stats["unresolved"] - seen["unresolved"]
        return {"step_balance_error": err, "unstable": unstable, "staggered": stats.staggered,
                "newton": stats.newton, "linear": stats.linear,
                "damage_its": stats.damage_its, "failure_passes": len(stats.failure_passes),
                "broken_new": stats.broken_new, "increment": self.controller.last_increment,
                "retries": self.controller.retries, "converged": stats.converged,
                "onset_strain": self.path.onset_load(ex),
                # event control: the equilibrium just before the step's break (not a column)
                "onset_intact": getattr(self.path, "before_break", None),
                "onset_located": self.path.onset_located is not None}

    # what observers ask for ---------------------------------------------------------------
    def checkpoint(self) -> None:
        """Collective: write the checkpoint of the accepted state."""
        st = self.state
        st.controller = self.controller.state()
        st.path = self.path.state()
        wall_before = st.wall_before
        st.wall_before = wall_before + time.perf_counter() - self._t0
        text = st.to_json()
        st.wall_before = wall_before
        with phase("checkpoint"):
            rows, extra, scalars = self.sim.state_rows()
            self.sim.fresh_preconditioners()
            try:
                write_checkpoint(os.path.join(self.out_dir, CHECKPOINT_DIR), self.layout,
                                 rows, extra, scalars, text, self.counts)
            except CheckpointError as e:
                raise RuntimeError(str(e)) from None

    def wall_time(self) -> float:
        return self.state.wall_before + time.perf_counter() - self._t0

    def summary(self) -> dict:
        """summary.json's content (collective the first time; then kept)."""
        if self._summary is None:
            self._summary = build_summary(self)
        return self._summary


def run_scene(params, out_dir, restart: bool = False, verbosity: int = 1, comm=None,
              observers=None, extra_observers=()) -> int:
    """Run the scene of `params` into out_dir with the standard outputs (or `observers`)
    and `extra_observers` after them."""
    obs = list(standard_observers(verbosity) if observers is None else observers)
    return Run(params, out_dir, obs + list(extra_observers), restart, verbosity,
               comm).execute()

