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

Bulk fracture between events: the plain step is watched; once its bulk dissipation
exceeds tau = tau_scale * `tau` times the elastic energy stored at its start, it is
abandoned and replaced by a dissipation-controlled step (dissipation_step.py) that
dissipates tau at the load the constraint fixes (lower than the accepted one where the
crack snaps back; if it is above the plain step's, that plain step is solved after all).
After a dissipation-controlled step the next one starts from a predictor along the path
(the last step's changes of load and damage scaled by the ratio of the two tau,
Simulation.last_step), with no plain trial; it is given up for a plain step when the
constraint's load would rise by more than the controller's increment. tau_scale adapts to
the energy balance of those steps (their trapezoidal error, REJECT_BALANCE below) and to
their iterations (EASY_ITS, HARD_ITS), and is cut on a failure; below TAU_SCALE[0] the run
stops. So the control switches by itself: plain steps while the path is stable,
dissipation-controlled ones while a crack runs, back to plain steps when the crack no
longer needs them.

The problem it drives (problem/simulation.py) provides `solve_frozen(load) -> StepStats`
(a staggered solve at `load` with no interface point allowed to break), `intact_max()`
(the largest criterion of the intact points, collective), `break_batch(tie, most) -> int`,
`load_stress()` (the stress conjugate to the load, collective),
`accounted_energy(waypoint=False)` (stored + dissipated energy, collective; with waypoint
the state is on the step's path for the external work), `pending_supply()` (the
external and the drive's work since the accepted state), `book_released(e)` (add e
to the interface dissipation), `restore(state)`, `elastic_energy()`, `bulk_cracks()` and
what DissipationStep drives.

Energy: an event happens at a held load, so no external work is done in it; the drop of
the stored energy (elastic, interface, bulk fracture) beyond the cohesive energy the broken
points held is booked as their dissipation too. Between events the path is a converged
equilibrium path, where the trapezoidal external work is exact for a linear response.
"""
from __future__ import annotations

from .dissipation_step import DissipationStep
from .petsc_opts import SolverError
from .staggered import StepStats
from .stepping import StopRun

MAX_BATCH = 8          # interface points broken in one event at most
BATCH_TIE = 1e-6       # points within this relative distance of the largest criterion
TAU_SCALE = (1e-3, 4.0)  # tau relative to its nominal value: the range of its adaptation
# tau grows by 1.5 after a dissipation-controlled step of at most EASY_ITS staggered
# iterations and halves after one of HARD_ITS or more (measured at the paper's resolution:
# 30-80 iterations per step whatever tau; a single target count of 30 only shrank tau)
EASY_ITS, HARD_ITS = 60, 150
# a dissipation-controlled step may change the load by this fraction at most (it is
# retried with half tau): where the snap-back is brittle, little is dissipated while the
# load falls far (measured, n = 1: the whole crack, 64 -> 17 MPa, in one step of tau)
MAX_LOAD_CHANGE = 0.25
# tau is kept so that a dissipation-controlled step's energy balance (the work supplied
# against the change of the stored and dissipated energy: the trapezoidal error of a step
# whose path curves) stays near `balance` (loading.dissipation_balance) of its tau; summed
# over the steps the error then stays near that fraction of the bulk dissipation. The
# error of a step grows as tau^BALANCE_ORDER of tau (measured, coarse default scene: final
# errors 3.8e-3, 4.0e-4 and -1.9e-5 of W with uniform tau 0.02, 0.005 and 0.00125), which
# sets the next tau; a step above REJECT_BALANCE times the target is retried with the tau
# that meets it (measured, AT1 at the paper's resolution: the first crack step closed to
# 0.085 of its tau, 2.1e-3 of W)
REJECT_BALANCE, BALANCE_ORDER = 3.0, 1.5
# a plain step whose balance closes worse than this fraction of tau jumped (an unstable
# crack within it that dissipated less than tau): it is traced by a dissipation-controlled
# step instead (measured, default scene at the paper's resolution: the step in which the
# kink nucleated, max d 0.45 -> 1, put 4.3e-4 of W, 0.021 of its tau, into the balance,
# and shorter increments did not help). Fixed, not tied to loading.dissipation_balance: 3 x
# 0.0005 took an early smooth AT2 plain step for a jump, whose dissipation was too small
# for a dissipation-controlled step to close its balance, and the run stopped
JUMP_BALANCE = 0.01


class EventControl:
    traced = True    # events at held load, running cracks dissipation controlled

    def __init__(self, problem, tol: float, log=None, tau: float | None = None,
                 balance: float = 0.001, stag_tol: float = 1e-3, max_it: int = 2000,
                 depth: int = 0):
        """`tau`: the bulk dissipation a plain step may have, relative to the elastic
        energy stored at its start, before it is replaced by a dissipation-controlled
        step (None: the bulk is never dissipation controlled); `depth`: the Anderson
        depth of that step's iteration (0: none)."""
        self.problem = problem
        self.tol = float(tol)          # relative precision of an event's load
        self.log = log or (lambda msg: None)
        self.tau = None if tau is None else float(tau)
        self.balance = float(balance)  # a bulk step's balance target, of its tau
        self.bulk = DissipationStep(problem, stag_tol, max_it, depth)
        self.tau_scale = 1.0           # adapted to the iterations of the bulk steps
        self.snapback = 0.0            # the largest decrease of the load between steps
        self.events = 0
        self.bulk_steps = 0
        self._drop = 0.0               # the load decrease of the step in progress
        self._bulk_step = False        # the step in progress is dissipation controlled
        self._error = None
        self._cut = 0.5                # the cut of tau after a failed dissipation step
        self._balance = 0.0            # the last dissipation step's balance, of its tau
        self._tau_step = None          # the tau of the step in progress
        self._tau_last = None          # the tau of the last accepted step (predictor scale)
        self._retry_predicted = False  # the failed step's retry starts from the predictor
        self._plain_only = False       # the failed step's retry is plain (a jump not traced)
        self._jump = False             # the step in progress jumped, not traced
        self.jumped = False            # the last accepted step did (PathControl)
        self._last_bulk = False        # the last accepted step was dissipation controlled
        self.before_break = None       # (load, stress) of the last event before its break

    # PathControl ---------------------------------------------------------------------------
    def step(self, load, increment, cap, state):
        target = load + (increment if cap is None else min(increment, cap))
        p = self.problem
        self._drop = 0.0
        self._jump = False
        # the accepted state is an equilibrium at `load`: its criterion says where the next
        # event is (at or below `load` when a break left a point overloaded) without a solve
        self._bulk_step = False
        f = p.intact_max()
        t = load
        work = StepStats()
        try:
            if f < 1.0 - self.tol:
                t, stats = self._plain_or_dissipation(load, target, state, work)
                f = p.intact_max()
                if f < 1.0:
                    stats.add_work(work)
                    return t, stats
                work.add_work(stats)
                self._bulk_step = False
            return self._event(load, t, f, state, work)
        except SolverError as e:
            self._error = e
            raise

    def _plain_or_dissipation(self, load, target, state, work):
        """The step to `target` with the interface frozen: plain, or dissipation controlled
        when the plain one dissipates more than tau in the bulk (then also inside a
        running crack, from a predictor instead). Returns (load reached, statistics);
        `work` gets the iterations of what was tried and dropped."""
        p = self.problem
        tau, d0, stop = self._watch()
        acc0 = p.accounted_energy() if tau is not None else None
        jumped = False      # the plain step jumped (its balance): traced with a smaller tau
        if self._last_bulk and tau is not None:
            # inside a running crack: predict along the path (the last step's changes of
            # load and damage), correct by the dissipation constraint (measured, coarse
            # default scene: 679 staggered iterations in all against 924 with a plain
            # trial step first)
            dt, dd = p.last_step()
            # scaled to this step's tau: the changes along the path go with the dissipation
            r = min(2.0, tau / self._tau_last) if self._tau_last else 1.0
            base = p.damage_values()
            p.set_damage_values(base + r * dd, base)
            t = load + r * dt
        else:
            stats = p.solve_frozen(target, stop)
            if not stats.stopped:
                dissipated = p.bulk_dissipation() - d0 if tau is not None else 0.0
                # of tau before its cuts: after failed steps a smooth step would look like one
                jump = dissipated > 0.0 and \
                    self._defect(max(tau, tau / self.tau_scale), acc0) > JUMP_BALANCE
                if self._plain_only or not jump:
                    # after a failed attempt to trace it, the jump is the step (unstable)
                    self._jump = jump
                    return target, stats
                # it dissipated less than tau but jumped: traced by a dissipation-controlled
                # step of half what it dissipated (if that fails, the retry is plain)
                tau = min(tau, 0.5 * dissipated)
                jumped = True
            # the plain step dissipates too much in the bulk: control the load by it, from
            # the plain step's last iterate (measured from the accepted state instead: the
            # first root, with u of the uncracked state, put the load 45 % too high, and
            # the iteration spent half its steps coming back)
            work.add_work(stats)
            t = target
        self._bulk_step = True
        self._plain_only = jumped
        t, stats = self.bulk.solve(t, tau, d0)
        if t > target and jumped:
            raise SolverError("dissipation-controlled step", "above the plain step",
                              f"load {t:.6g} above {target:.6g} after a plain step that "
                              "jumped")
        if t > target:
            # the plain step's iterates overshot tau, its equilibrium would not have: it is
            # the step after all (the load never rises by more than the controller's
            # increment)
            work.add_work(stats)
            p.restore(state)
            self._bulk_step = False
            return target, p.solve_frozen(target)
        if abs(t - load) > MAX_LOAD_CHANGE * load:
            raise SolverError("dissipation-controlled step", "too large",
                              f"the load changed from {load:.6g} to {t:.6g} (more than "
                              f"{MAX_LOAD_CHANGE:g} of it) for tau = {tau:.3g}")
        self._balance = self._defect(tau, acc0)
        self._tau_step = tau
        if self._balance > REJECT_BALANCE * self.balance:
            # the tau that would meet the target, with a margin, at most a tenth; the
            # retry starts from the predictor again (it converged, only the step was long)
            self._cut = max(0.1, min(0.5, self._balance_factor()))
            self._retry_predicted = self._last_bulk
            raise SolverError("dissipation-controlled step", "energy balance",
                              f"its balance closes to {self._balance:.2g} of tau = "
                              f"{tau:.3g} (at most {REJECT_BALANCE * self.balance:g})")
        self.log(f"dissipation-controlled step to load {t:.8g} (tau {tau:.3g})")
        self._drop = load - t
        return t, stats

    def _defect(self, tau: float, acc0: float) -> float:
        """The energy balance of the state now against the accepted one (whose stored and
        dissipated energy is acc0), as a fraction of tau (collective)."""
        p = self.problem
        return abs(p.pending_supply() - (p.accounted_energy() - acc0)) / tau

    def _watch(self):
        """(tau, the bulk dissipation now, the trial's stop test: its bulk dissipation
        exceeds tau) at the accepted state; Nones when the bulk is not dissipation
        controlled. tau is relative to the elastic energy stored now: as a crack runs the
        stored energy falls and the steps get finer where the path needs it (measured
        with tau relative to the largest energy of the run instead: the last ligament
        broke in one step, and that step put 2.4 % of W into the balance error)."""
        p = self.problem
        if self.tau is None or not p.bulk_cracks():
            return None, None, None
        tau = self.tau_scale * self.tau * p.elastic_energy()
        if not tau > 0.0:
            return None, None, None
        d0 = p.bulk_dissipation()
        return tau, d0, lambda: p.bulk_dissipation() - d0 > tau

    def _event(self, load, t, f, state, work):
        """Locate the next event from the equilibrium at t (criterion f), break its batch
        and solve the equilibrium after it."""
        p = self.problem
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
        """A failed dissipation-controlled step is retried with half its tau; below the
        smallest the run stops."""
        if not self._bulk_step:
            return
        # the retry starts from a plain trial, not from a predictor that failed
        self._last_bulk = self._retry_predicted
        self._retry_predicted = False
        self.tau_scale *= self._cut
        self._cut = 0.5
        if self.tau_scale < TAU_SCALE[0]:
            raise StopRun(f"the dissipation-controlled step fell below its minimum "
                          f"({TAU_SCALE[0]:g} of loading.dissipation_step): {self._error}")

    def accepted(self, stats) -> None:
        self.events += int(bool(stats.broken_new))
        self.snapback = max(self.snapback, self._drop)
        if stats.broken_new and self.onset_located is None:
            self.onset_located = self.before_break[0]
        self._last_bulk = self._bulk_step
        self._plain_only = False
        self.jumped, self._jump = self._jump, False
        if self._bulk_step:
            self.bulk_steps += 1
            self._tau_last = self._tau_step
            grow = 0.5 if stats.staggered >= HARD_ITS else \
                1.5 if stats.staggered <= EASY_ITS else 1.0
            grow = min(grow, max(0.5, self._balance_factor()))
            self.tau_scale = min(max(self.tau_scale * grow, TAU_SCALE[0]), TAU_SCALE[1])

    def _balance_factor(self) -> float:
        """The factor of tau that would bring the last step's balance to the target."""
        if not self._balance > 0.0:
            return float("inf")
        return 0.9 * (self.balance / self._balance) ** (1.0 / BALANCE_ORDER)

    def state(self) -> dict:
        return {"snapback": self.snapback, "events": self.events,
                "onset_located": self.onset_located, "bulk_steps": self.bulk_steps,
                "tau_scale": self.tau_scale, "slope": self.bulk.slope,
                "last_bulk": self._last_bulk, "tau_last": self._tau_last}

    def restore_state(self, s: dict) -> None:
        self.snapback = float(s.get("snapback", 0.0))
        self.events = int(s.get("events", 0))
        self.onset_located = s.get("onset_located")
        self.bulk_steps = int(s.get("bulk_steps", 0))
        self.tau_scale = float(s.get("tau_scale", 1.0))
        self.bulk.slope = s.get("slope")
        self._last_bulk = bool(s.get("last_bulk", False))
        self._tau_last = s.get("tau_last")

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
