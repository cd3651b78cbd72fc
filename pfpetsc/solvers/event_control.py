"""Event-by-event control of interface failure: the load of a step is an outcome.

For a linear-brittle interface point the natural path following is event by event (issue
18, "brittle interface points"). At a frozen interface state the displacement problem is
homogeneous of degree one in the load (every split is, the intact cohesive law is linear,
and the contact set does not change along a ray), so the failure criterion of every point
scales with load^4: from a solve at load t with the largest intact criterion f, the next
point reaches its criterion at t f^(-1/4). With bulk damage the response is not linear;
the same secant, iterated with the staggered (damage) solve at a frozen interface, finds
the load where the most loaded intact point reaches f = 1 in equilibrium with its damage.

A step is then:
- if the step controller's increment reaches no event (no intact point of the accepted
  state is at its criterion, and at load + increment the largest intact criterion stays
  below 1): a plain step to load + increment, interface frozen;
- otherwise the event: the located load t* (below the current load after a point broke:
  the snap-back; the secant then starts from the accepted state itself, which costs no
  solve), the batch broken there (the points within BATCH_TIE of the largest
  criterion, at most MAX_BATCH points, the largest first; ties of symmetric points break
  together), and the equilibrium at t* with the new broken set (interface frozen again).
So every accepted step is a converged equilibrium, breaks at most MAX_BATCH points and is
never an unstable jump; the load of the history may decrease from row to row.

The problem it drives (problem/simulation.py) provides `solve_frozen(load) -> StepStats`
(a staggered solve at `load` with no interface point allowed to break), `intact_max()`
(the largest criterion of the intact points, collective), `break_batch(tie, most) -> int`,
`load_stress()` (the stress conjugate to the load, collective),
`accounted_energy(waypoint=False)` (stored + dissipated energy, collective; with waypoint
the state is on the step's path for the external work), `book_released(e)` (add e
to the interface dissipation) and `restore(state)`.

Energy: an event happens at a held load, so no external work is done in it; the drop of
the stored energy (elastic, interface, bulk fracture) beyond the cohesive energy the broken
points held is booked as their dissipation too. Between events the path is a converged
equilibrium path, where the trapezoidal external work is exact for a linear response.
"""
from __future__ import annotations

from .petsc_opts import SolverError
from .staggered import StepStats

MAX_BATCH = 8          # interface points broken in one event at most
BATCH_TIE = 1e-6       # points within this relative distance of the largest criterion


class EventControl:
    def __init__(self, problem, tol: float, log=None):
        self.problem = problem
        self.tol = float(tol)          # relative precision of an event's load
        self.log = log or (lambda msg: None)
        self.snapback = 0.0            # the largest decrease of the load between steps
        self.events = 0
        self._drop = 0.0               # the load decrease of the step in progress
        self.before_break = None       # (load, stress) of the last event before its break

    # PathControl ---------------------------------------------------------------------------
    def step(self, load, increment, cap, state):
        target = load + (increment if cap is None else min(increment, cap))
        p = self.problem
        self._drop = 0.0
        # the accepted state is an equilibrium at `load`: its criterion says where the next
        # event is (at or below `load` when a break left a point overloaded) without a solve
        f = p.intact_max()
        t = load
        work = StepStats()
        if f < 1.0 - self.tol:
            t = target
            stats = p.solve_frozen(t)
            f = p.intact_max()
            if f < 1.0:
                return t, stats
            work.add_work(stats)
        star = self.locate(t, f, state, work)
        # the equilibrium just before the break: the intact-branch point of the event
        self.before_break = (star, p.load_stress())
        before = p.accounted_energy(waypoint=True)
        broken = p.break_batch(BATCH_TIE, MAX_BATCH)
        stats = p.solve_frozen(star)
        # at the held load no work is done: what the stored energies lost in the event is
        # what the breaking points dissipate (beyond the cohesive energy they held)
        p.book_released(before - p.accounted_energy())
        stats.broken_new = broken
        stats.failure_passes = [broken]
        # the step's iterations: the location's solves too
        stats.add_work(work)
        self.log(f"event at load {star:.8g}: {broken} interface point(s) broken")
        self._drop = load - star
        return star, stats

    def failed(self) -> None:
        pass

    def accepted(self, stats) -> None:
        self.events += int(bool(stats.broken_new))
        self.snapback = max(self.snapback, self._drop)
        if stats.broken_new and self.onset_located is None:
            self.onset_located = self.before_break[0]

    def state(self) -> dict:
        return {"snapback": self.snapback, "events": self.events,
                "onset_located": self.onset_located}

    def restore_state(self, s: dict) -> None:
        self.snapback = float(s.get("snapback", 0.0))
        self.events = int(s.get("events", 0))
        self.onset_located = s.get("onset_located")

    # the driver's onset columns ------------------------------------------------------------
    onset_located = None      # the load of the first event (located by construction)

    def onset_load(self, crossed: float) -> float:
        """An event's load is located by construction: the onset is the step's load."""
        return crossed

    # the event -----------------------------------------------------------------------------
    def locate(self, t: float, f: float, state, work: StepStats | None = None) -> float:
        """The load where the largest intact criterion is 1, from the equilibrium at t (the
        current state) with value f: secant steps t <- t f^(-1/4), each a frozen staggered
        solve from `state`, until |f - 1| < tol (one step when the response is linear).
        Returns with the equilibrium at that load as the current state; the solves'
        iterations are added to `work`."""
        p = self.problem
        try:
            for _ in range(50):
                if abs(f - 1.0) < self.tol:
                    return t
                if not f > 0.0:
                    raise SolverError("event location", "no loaded interface point",
                                      f"largest intact criterion {f:g} at load {t:.6g}")
                t = t * f ** -0.25
                p.restore(state)
                stats = p.solve_frozen(t)
                if work is not None:
                    work.add_work(stats)
                f = p.intact_max()
            raise SolverError("event location", "max iterations",
                              f"50 secant steps, criterion {f:.6g} at load {t:.6g}")
        except SolverError:
            p.restore(state)
            raise
