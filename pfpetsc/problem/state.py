"""The run state: everything a restart needs besides the fields, and the checkpoint's
content next to them (output/checkpoint.py stores it as JSON with its format version).

Fields (u, d, history, interface state) live in the Simulation and are snapshotted
separately; this is the rest: where the run is, what it has booked, what the step and path
controls have learnt, and the results the events have established.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

from .events import Results
from .state_format import CHECKPOINT_VERSION, check_run_state

# A step is "unstable" when interface points broke in it or the stress fell by more than
# this fraction within it: energy is then released faster than it is dissipated and the
# quasi-static energy balance does not close over that step.
UNSTABLE_DROP = 0.02


class StateError(ValueError):
    """A checkpoint's run state cannot be used (another version, or damaged)."""


@dataclass
class EnergyAccount:
    """External work and the energy balance, booked step by step."""

    work: float = 0.0              # external work up to the last accepted step
    nonvariational: float = 0.0    # the work of a non-variational drive (EnergyLedger)
    accounted: float = 0.0         # stored + dissipated energy at the last accepted step
    stress: float = 0.0            # stress_x of the last accepted step
    stable_error_max: float = 0.0  # largest |balance error| of a stable step, of W
    unstable_loss: float = 0.0     # energy released in unstable steps

    def book(self, en: dict, stress: float, broken_new: int, traced: bool = False,
             jumped: bool = False) -> tuple:
        """Book an accepted step with energies `en` (EnergyLedger.energies): returns the
        step's balance error (of the work done) and whether it was unstable (on a
        `traced` path only when it `jumped`, PathControl)."""
        dw = (en["external_work"] - self.work) + \
            (en["nonvariational_work"] - self.nonvariational)
        released = dw - (en["accounted"] - self.accounted)
        err = released / en["external_work"] if en["external_work"] > 0 else 0.0
        unstable = jumped or not traced and (bool(broken_new)
                                             or stress < (1.0 - UNSTABLE_DROP) * self.stress)
        if unstable:
            self.unstable_loss += released
        else:
            self.stable_error_max = max(self.stable_error_max, abs(err))
        self.work, self.accounted, self.stress = en["external_work"], en["accounted"], stress
        self.nonvariational = en["nonvariational_work"]
        return err, unstable


@dataclass
class Totals:
    staggered: int = 0
    newton: int = 0
    linear: int = 0
    # Newton steps the energy line search shortened, the residuals it spent on them and the
    # searches that ended without meeting the curvature condition
    u_steps_shortened: int = 0
    u_linesearch_residuals: int = 0
    u_linesearch_unresolved: int = 0
    # SNES solves of u (one per contact-active-set pass) and, on a periodic cell with free
    # macro strain components, the macro-strain corrections (DisplacementProblem)
    u_solves: int = 0
    macro_passes: int = 0


@dataclass
class RunState:
    step: int = 0
    load: float = 0.0
    wall_before: float = 0.0        # wall time of the earlier parts of a restarted run
    energy: EnergyAccount = field(default_factory=EnergyAccount)
    totals: Totals = field(default_factory=Totals)
    results: Results = field(default_factory=Results)
    controller: dict = field(default_factory=dict)   # StepController.state()
    path: dict = field(default_factory=dict)         # the path control's state()
    stop_reason: str = "max_strain"
    completed: bool = True

    def to_json(self) -> str:
        d = asdict(self)
        d["results"] = self.results.to_dict()
        return json.dumps({"version": CHECKPOINT_VERSION, "state": d})

    @classmethod
    def from_json(cls, text: str) -> "RunState":
        err, d = check_run_state(text)
        if err:
            raise StateError(err)
        try:
            d = dict(d)
            d["energy"] = EnergyAccount(**d["energy"])
            d["totals"] = Totals(**d["totals"])
            d["results"] = Results.from_dict(d["results"])
            return cls(**d)
        except (KeyError, TypeError, ValueError) as e:
            raise StateError(f"the run state is damaged ({type(e).__name__}: {e})") from None
