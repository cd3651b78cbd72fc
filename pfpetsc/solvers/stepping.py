"""Load stepping: a step controller (how large the next step is) apart from a path control
(what a step of that size is, and which load it reaches).

`Stepper.advance` takes one accepted step: it saves the state, asks the path control for a
step of the controller's size, and on a solver failure restores the state, tells both and
tries again; the controller stops the run below its minimum step. A path control
implements the `PathControl` protocol: its step returns the load it reached, so a control
whose load is an outcome of the step (dissipation control) fits as well as strain control
(strain_control.py), whose load is its input.
"""
from __future__ import annotations

from typing import Callable, Protocol, Tuple

from .petsc_opts import SolverError
from .staggered import StepStats


class StopRun(RuntimeError):
    """The run cannot continue (step below the minimum); results so far are kept."""


class PathControl(Protocol):
    # every accepted step is a point of a traced equilibrium path (its drops are not
    # unstable jumps), except one that `jumped` (a traced path's step accepted with an
    # unstable jump inside, after tracing it failed)
    traced: bool
    jumped: bool

    def step(self, load: float, increment: float, cap: float | None,
             state) -> Tuple[float, StepStats]:
        """One step from the accepted state at `load` (saved as `state`) with the
        controller's `increment`, at most to `load + cap` where that applies; returns the
        load reached and the step's statistics. Raises SolverError when a solve failed."""

    def failed(self) -> None:
        """The last step failed and its state was restored."""

    def accepted(self, stats: StepStats) -> None:
        """The last step was accepted."""

    def state(self) -> dict:
        """What a restart needs (JSON-serialisable)."""

    def restore_state(self, s: dict) -> None:
        ...


class StepController:
    """Grows the increment after easy steps, shrinks it after hard ones and after a failed
    step (retried from the saved state); below `minimum` the run stops."""

    GROW, SHRINK = 1.5, 0.5
    EASY_ITS, HARD_ITS = 20, 150     # staggered iterations of an easy / a hard step

    def __init__(self, initial: float, minimum: float, maximum: float):
        self.minimum, self.maximum = float(minimum), float(maximum)
        self.inc = float(initial)
        self.retries = 0
        self.last_increment = 0.0

    def failed(self, load: float, error: Exception) -> None:
        self.retries += 1
        self.inc *= self.SHRINK
        if self.inc < self.minimum:
            raise StopRun(f"the load increment fell below loading.min_step = "
                          f"{self.minimum:g} at load {load:.6g}: {error}") from error

    def accepted(self, stats: StepStats, increment: float) -> None:
        its = stats.staggered
        if its <= self.EASY_ITS and stats.broken_new == 0:
            self.inc = min(self.inc * self.GROW, self.maximum)
        elif its >= self.HARD_ITS:
            self.inc = max(self.inc * self.SHRINK, self.minimum)
        self.last_increment = increment

    def state(self) -> dict:
        return {"inc": self.inc, "retries": self.retries}

    def restore_state(self, s: dict) -> None:
        self.inc = float(s["inc"])
        self.retries = int(s["retries"])


class Stepper:
    def __init__(self, controller: StepController, path: PathControl,
                 save: Callable[[], object], restore: Callable[[object], None],
                 log: Callable[[str], None] | None = None):
        self.controller, self.path = controller, path
        self.save, self.restore = save, restore
        self.log = log or (lambda msg: None)

    def advance(self, load: float, cap: float | None = None) -> Tuple[float, StepStats]:
        """One accepted step from `load`, of at most `cap` (the end of the run, which does
        not change the increment the controller has reached): (new load, statistics)."""
        while True:
            state = self.save()
            try:
                new_load, stats = self.path.step(load, self.controller.inc, cap, state)
            except SolverError as e:
                self.restore(state)
                self.path.failed()
                self.controller.failed(load, e)
                self.log(f"step from {load:.6g} failed ({e}); retrying with increment "
                         f"{self.controller.inc:.3g}")
                continue
            self.controller.accepted(stats, new_load - load)
            self.path.accepted(stats)
            return new_load, stats
