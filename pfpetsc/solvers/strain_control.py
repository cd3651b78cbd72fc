"""Strain control with the debond onset located: the first path control.

A step's load is its input: the accepted load plus the controller's increment. Until the
first interface point breaks, the response is linear in the load (no bulk damage is reached
first in the reference scenes; `predict_onset` returns None when that does not hold), and
the failure criterion f scales with load^4, so the load at which f first reaches 1 is
predicted from any intact state. Near it the onset load is located (secant steps on
f ~ load^4 inside a bisection bracket, each an intact staggered solve) and the step goes
to just above it (relative precision `onset_tol`), so the onset does not depend on the
step size.

The problem it drives provides `solve_at(load) -> StepStats` (the staggered solve at a
load, not yet accepted), `restore(state)`, `predict_onset() -> load or None`,
`intact_criterion(load) -> float` (the largest criterion value with the interface held
intact) and `can_debond() -> bool` (False: no interface point can ever break, so there is
no onset to locate).
"""
from __future__ import annotations

from .petsc_opts import SolverError


class StrainControl:
    traced = False   # the step may jump a snap-back: its drop is unstable
    jumped = False   # (a traced path's exception)

    def __init__(self, problem, onset_refine: bool, onset_tol: float, log=None):
        self.problem = problem
        self.refine = bool(onset_refine) and problem.can_debond()
        self.onset_tol = float(onset_tol)
        self.log = log or (lambda msg: None)
        self.onset_found = False
        self.skip_locate = False   # a step failed before the onset: plain steps from then
        self.onset_located = None  # the located onset load, once the onset is crossed
        # A located onset whose crossing step failed. The location comes from intact
        # solves and stays valid: the criterion reaches 1 there whatever happens in the
        # failure cascade after it, so it is still the onset when a later, plain step
        # crosses (that step only computes the cascade from a higher load).
        self.located_failed = None
        self._located = None       # the location of the step in progress

    # PathControl ---------------------------------------------------------------------------
    def step(self, load, increment, cap, state):
        target = self._target(load, increment, cap)
        self._located = None
        if self._near_onset(target):
            # Locate the load where the intact interface's criterion reaches 1 (the
            # predictor assumes a linear response, which the AT2 damage before the onset
            # spoils by ~1 %) and step to just above it.
            try:
                star = self.locate(load, target, state)
            except SolverError as e:   # an intact trial solve failed: step as usual
                self.problem.restore(state)
                self.log(f"onset location skipped ({e})")
                star = None
            if star is not None:
                target = self._just_above(star, load)
                self._located = star
                self.log(f"onset located at {star:.8g}: stepping to {target:.8g}")
        return target, self.problem.solve_at(target)

    def failed(self) -> None:
        # Before the onset, a target pinned by the predictor or the location would be the
        # same load again after a failure (the paper mesh retried one load until
        # min_step): from now on plain, smaller increments (the cascade is then computed
        # from a higher load; the location stays valid, `located_failed`; without one, the
        # onset is only known within the increment that crossed it).
        if not self.onset_found:
            self.skip_locate = True
            if self._located is not None:
                self.located_failed = self._located

    def accepted(self, stats) -> None:
        if stats.broken_new and not self.onset_found:
            self.onset_found = True
            self.onset_located = self._located if self._located is not None \
                else self.located_failed

    def state(self) -> dict:
        return {"onset_found": self.onset_found, "skip_locate": self.skip_locate,
                "located_failed": self.located_failed, "onset_located": self.onset_located}

    def restore_state(self, s: dict) -> None:
        self.onset_found = bool(s["onset_found"])
        self.skip_locate = bool(s["skip_locate"])
        self.located_failed = s["located_failed"]
        self.onset_located = s["onset_located"]

    # the onset ---------------------------------------------------------------------------
    def onset_load(self, crossed: float) -> float:
        """The load reported as the onset, given the load of the step that crossed it: the
        target just above the located onset when there is one (the crossing step itself
        in the usual case), else that step's load."""
        if self.onset_located is None:
            return crossed
        return min(crossed, self._just_above(self.onset_located, 0.0))

    def _just_above(self, star: float, load: float) -> float:
        """A target just past the onset load `star` (and past `load`)."""
        return max(star * (1.0 + 0.5 * self.onset_tol), load * (1 + 1e-12))

    def _target(self, load, increment, cap) -> float:
        target = load + (increment if cap is None else min(increment, cap))
        # (after a failed step at the predicted/located onset the predictor would pin the
        # retry to the same load: plain increments then)
        if self.refine and not self.onset_found and not self.skip_locate:
            star = self.problem.predict_onset()
            if star is not None and star < target * (1 + self.onset_tol):
                target = self._just_above(star, load)
        return target

    def _near_onset(self, target: float) -> bool:
        """Worth locating the onset before this step: no failure yet, and the linear
        predictor puts it within 10 % above the target (or cannot predict)."""
        if not self.refine or self.onset_found or self.skip_locate:
            return False
        star = self.problem.predict_onset()
        return star is None or star < 1.1 * target

    def locate(self, load: float, target: float, state):
        """Load in (load, target] at which the intact interface first reaches the criterion,
        to relative precision `onset_tol`: secant steps on f ~ load^4 kept inside a
        bisection bracket, each an intact staggered solve from the state at `load`. The
        state is restored on return. None when the bracket does not hold an onset."""
        tol = self.onset_tol
        problem = self.problem
        lo, hi = load, target
        t = target
        try:
            f = problem.intact_criterion(t)
            if f < 1.0:
                return None
            for _ in range(30):
                if (hi - lo) <= tol * hi:
                    break
                t_new = t * f ** -0.25 if f > 0 else 0.5 * (lo + hi)
                if not (lo < t_new < hi):
                    t_new = 0.5 * (lo + hi)
                problem.restore(state)
                t = t_new
                f = problem.intact_criterion(t)
                if f >= 1.0:
                    hi = t
                else:
                    lo = t
                if abs(f - 1.0) < tol:  # |f - 1| < tol: t within tol/4 of the root
                    return t if f >= 1.0 else t * (1.0 + 0.25 * tol)
            return hi
        finally:
            problem.restore(state)
