"""Adaptive load stepping with retries and precise location of the debond onset.

The stepper drives a `step(load) -> StepStats` callable with state save/restore; it grows
the increment after easy steps, shrinks it after hard ones, retries a failed step from the
saved state with half the increment, and stops cleanly below the minimum increment.

Onset: until the first interface point breaks, the response is linear in the load (no
bulk damage is reached first in the reference scenes; `predict_onset` returns None when
that does not hold), and the criterion f scales with load^4, so the load at which f first
reaches 1 is predicted from any intact state. The stepper then steps to just above that
load (relative precision `onset_tol`), so the onset does not depend on the step size.
"""
from __future__ import annotations

from dataclasses import dataclass

from .petsc_opts import SolverError


class StopRun(RuntimeError):
    """The run cannot continue (step below the minimum); results so far are kept."""


@dataclass
class StepControl:
    initial: float
    minimum: float
    maximum: float
    grow: float = 1.5
    shrink: float = 0.5
    easy_its: int = 20
    hard_its: int = 150


class LoadStepper:
    def __init__(self, control: StepControl, save, restore, step, predict_onset=None,
                 onset_tol: float = 1e-3, log=None, locate_onset=None):
        self.c = control
        self.save, self.restore, self.step = save, restore, step
        self.predict_onset = predict_onset
        self.onset_tol = float(onset_tol)
        self.inc = control.initial
        self.onset_found = False
        self.log = log or (lambda msg: None)
        self.retries = 0
        self.last_increment = 0.0
        self.locate_onset = locate_onset
        self.skip_locate = False   # a step failed before the onset: plain steps from then
        self.onset_located = None   # the located onset load, once the onset is crossed
        # A located onset whose crossing step failed. The location comes from intact
        # solves and stays valid: the criterion reaches 1 there whatever happens in the
        # failure cascade after it, so it is still the onset when a later, plain step
        # crosses (that step only computes the cascade from a higher load).
        self.located_failed = None

    def next_target(self, load: float, cap: float | None = None) -> float:
        target = load + (self.inc if cap is None else min(self.inc, cap))
        # (after a failed step at the predicted/located onset the predictor would pin the
        # retry to the same load: plain increments then)
        if not self.onset_found and self.predict_onset is not None and not self.skip_locate:
            star = self.predict_onset()
            if star is not None and star < target * (1 + self.onset_tol):
                target = self._just_above(star, load)
        return target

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

    def _near_onset(self, target: float) -> bool:
        """Worth locating the onset before this step: no failure yet, and the linear
        predictor puts it within 10 % above the target (or cannot predict)."""
        if self.onset_found or self.locate_onset is None or self.skip_locate:
            return False
        star = self.predict_onset() if self.predict_onset is not None else None
        return star is None or star < 1.1 * target

    def advance(self, load: float, cap: float | None = None):
        """Take one accepted step from `load`, of at most `cap` (the end of the run, which
        does not change the increment the control has reached); returns (new_load, stats)."""
        while True:
            target = self.next_target(load, cap)
            state = self.save()
            located = None
            if self._near_onset(target):
                # Locate the load where the intact interface's criterion reaches 1 (the
                # predictor assumes a linear response, which the AT2 damage before the
                # onset spoils by ~1 %) and step to just above it.
                try:
                    star = self.locate_onset(load, target, state)
                except SolverError as e:   # an intact trial solve failed: step as usual
                    self.restore(state)
                    self.log(f"onset location skipped ({e})")
                    star = None
                if star is not None:
                    target = self._just_above(star, load)
                    located = star
                    self.log(f"onset located at {star:.8g}: stepping to {target:.8g}")
            try:
                stats = self.step(target)
            except SolverError as e:
                self.restore(state)
                self.retries += 1
                # Before the onset, a target pinned by the predictor or the location
                # would be the same load again after a failure (measured: the paper mesh
                # retried 0.0187814 until min_step): from now on plain, smaller increments
                # (the cascade is then computed from a higher load; the location stays
                # valid, `located_failed`; without one, the onset is only known within the
                # increment that crossed it: summary onset_located = false).
                if not self.onset_found:
                    self.skip_locate = True
                    if located is not None:
                        self.located_failed = located
                self.inc *= self.c.shrink
                self.log(f"step to {target:.6g} failed ({e}); retrying with increment {self.inc:.3g}")
                if self.inc < self.c.minimum:
                    raise StopRun(f"the load increment fell below loading.min_step = "
                                  f"{self.c.minimum:g} at load {load:.6g}: {e}") from e
                continue
            its = stats.staggered
            if its <= self.c.easy_its and stats.broken_new == 0:
                self.inc = min(self.inc * self.c.grow, self.c.maximum)
            elif its >= self.c.hard_its:
                self.inc = max(self.inc * self.c.shrink, self.c.minimum)
            if stats.broken_new and not self.onset_found:
                self.onset_found = True
                self.onset_located = located if located is not None else self.located_failed
            self.last_increment = target - load
            return target, stats
