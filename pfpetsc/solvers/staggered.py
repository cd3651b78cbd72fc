"""Alternate minimisation of one load step: u-solve -> interface failure -> d-solve -> ...

Converged when the last damage update changed d by less than `tol` (L-inf) and the
u-solve that followed it broke no interface point: the accepted u is in equilibrium with
the accepted d (that u-solve converges to the SNES tolerances; the intermediate ones,
which only feed the next damage update, stop at a looser tolerance that shrinks with the
damage change: newton.FORCING). Interface points are only
broken after such a converged u-d state (then at fixed d until no more break, which is
the unstable growth), and the loop goes on until the state with the new breaks has
converged again.

Acceleration of the fixed-point map d -> G(d) (one u-solve and one d-solve):
- "overrelax": d <- d + w (G(d) - d);
- "anderson": Anderson mixing of depth m (type II, as in Storvik et al. 2021 for phase
  field): d <- G(d) - dG gamma, gamma the least-squares fit of the last m residual
  differences dF to the current residual. The history restarts whenever interface
  points break (the map itself changed) and whenever the residual fell by less than 10 %
  in an iteration (measured: without that safeguard it converged, at the matrix-crack
  step of the coarse benchmark, to an uncracked state at 54.4 MPa instead of 1.2 MPa).
Both keep d within the irreversibility bounds (widened only where the plain map itself
leaves them, see `_clip`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from petsc4py import PETSc

from .petsc_opts import SolverError


@dataclass
class StepStats:
    staggered: int = 0
    newton: int = 0
    linear: int = 0
    damage_its: int = 0
    broken_new: int = 0
    failure_passes: list = field(default_factory=list)
    dd: list = field(default_factory=list)
    converged: bool = False
    stopped: bool = False      # ended early by the caller's `stop` test (not converged)

    def add_work(self, other: "StepStats") -> None:
        """Count the iterations of another solve of the same step (a path control that
        solves several times per step: event location)."""
        for k in ("staggered", "newton", "linear", "damage_its"):
            setattr(self, k, getattr(self, k) + getattr(other, k))


class AlternateMinimisation:
    def __init__(self, disp, dmg, tol: float, max_it: int, acceleration: str, omega: float,
                 depth: int):
        self.disp = disp
        self.dmg = dmg
        self.tol = float(tol)
        self.max_it = int(max_it)
        self.acceleration = acceleration
        self.omega = float(omega)
        if acceleration not in ("none", "overrelax", "anderson"):
            raise ValueError(f"solver.acceleration = {acceleration!r}: allowed none, "
                             "overrelax, anderson")
        self.anderson = Anderson(depth, disp.comm.tompi4py()) \
            if acceleration == "anderson" else None
        # told (0, inf) when a solve starts and (iteration, damage change) after every
        # damage update (a Heartbeat: long failure steps of large cells run for an hour
        # without another line)
        self.progress = None

    @classmethod
    def from_params(cls, disp, dmg, sp) -> "AlternateMinimisation":
        """From the scene's solver parameters."""
        return cls(disp, dmg, tol=sp.staggered_tol, max_it=sp.staggered_max_it,
                   acceleration=sp.acceleration, omega=sp.overrelax, depth=sp.anderson_depth)

    def solve(self, stop=None) -> StepStats:
        """The staggered solve at the current load. `stop`: a test called after every
        damage update; when it returns True the loop ends there, not converged, with
        `stopped` set (a path control that watches the dissipation of a trial step)."""
        st = StepStats()
        disp, dmg = self.disp, self.dmg
        n0 = disp.solver.stats["newton"]
        l0 = disp.solver.stats["linear"]
        dd = float("inf")
        if self.anderson is not None:
            self.anderson.reset()
        if self.progress is not None:
            self.progress(0, float("inf"))
        for it in range(1, self.max_it + 1):
            # the damage change an intermediate solve is loosened by (newton.FORCING); the
            # first of a step, before any damage update, at the one the loop converges at
            change = self.tol if it == 1 else dd
            # The interface may only break from a state in equilibrium with its damage
            # (the last damage update below tol): breaking on the first u-solve of a step,
            # still with the previous step's damage, made the onset load depend on the
            # step size (measured: +-0.6 % for max_step 2e-3 / 5e-4).
            if dmg is None or dd < self.tol:
                passes = disp.solve_with_failure()
            else:
                # an intermediate solve: it only feeds the next damage update
                disp.solve(change=change)
                passes = []
            st.failure_passes.extend(passes)
            nb = sum(passes)
            st.broken_new += nb
            st.staggered = it
            # Converged once the last damage update was below tol and the u-solve that
            # followed it broke nothing: u is then in equilibrium with the accepted d.
            if dmg is None or (dd < self.tol and nb == 0):
                st.converged = True
                break
            if self.anderson is not None and nb:
                self.anderson.reset()
            prev = dmg.x.copy() if self.acceleration != "none" else None
            # intermediate too (bounded.DAMAGE_FORCING): the accepted d is the output of
            # an update whose change was below tol, solved to a fraction DAMAGE_FORCING *
            # (the change before it) of its initial residual
            dd = dmg.solve(change=change)
            st.damage_its += 1
            mapped = dmg.x.copy() if self.acceleration != "none" else None
            if self.acceleration == "overrelax" and self.omega != 1.0:
                self._overrelax(prev, mapped)
            elif self.anderson is not None:
                # safeguard: when the residual stops falling (the bounds clip the mixed
                # iterate, or the fit extrapolates badly) restart from a plain step
                if st.dd and dd > 0.9 * st.dd[-1]:
                    self.anderson.reset()
                mixed = self.anderson.update(prev.getArray(readonly=True),
                                             dmg.x.getArray(readonly=True))
                dmg.x.setArray(mixed)
                self._clip(mapped)
            st.dd.append(dd)
            if self.progress is not None:
                self.progress(it, dd)
            if stop is not None and stop():
                st.stopped = True
                break
        st.newton = disp.solver.stats["newton"] - n0
        st.linear = disp.solver.stats["linear"] - l0
        if not st.converged and not st.stopped:
            raise SolverError("staggered loop", "max iterations",
                              f"{self.max_it} iterations, last damage change "
                              f"{st.dd[-1] if st.dd else float('nan'):.3g} > {self.tol:g}")
        return st

    def _overrelax(self, prev: PETSc.Vec, mapped: PETSc.Vec) -> None:
        """d <- d_prev + w (d - d_prev), kept within the bounds."""
        x = self.dmg.x
        tmp = x.copy()
        tmp.axpy(-1.0, prev)
        prev.axpy(self.omega, tmp)
        prev.copy(x)
        self._clip(mapped)

    def _clip(self, mapped: PETSc.Vec) -> None:
        """The mixed iterate within the bounds widened to contain the plain map's output
        (DamageProblem.set_within_bounds)."""
        dmg = self.dmg
        dmg.set_within_bounds(dmg.x.getArray(readonly=True), mapped.getArray(readonly=True))


class Anderson:
    """Anderson mixing on the owned entries of a distributed vector (the small
    least-squares problem is reduced over ranks)."""

    def __init__(self, depth: int, comm):
        self.m = int(depth)
        self.comm = comm
        self.G: list = []
        self.F: list = []

    def reset(self) -> None:
        self.G.clear()
        self.F.clear()

    def update(self, x: np.ndarray, g: np.ndarray) -> np.ndarray:
        """x: the iterate the map was applied to, g = G(x); returns the mixed iterate."""
        self.G.append(np.array(g, dtype=float))
        self.F.append(np.asarray(g, dtype=float) - x)
        if len(self.F) > self.m + 1:
            self.G.pop(0)
            self.F.pop(0)
        if len(self.F) < 2:
            return self.G[-1]
        dF = np.array([b - a for a, b in zip(self.F[:-1], self.F[1:])])   # (k, n)
        dG = np.array([b - a for a, b in zip(self.G[:-1], self.G[1:])])
        M = self.comm.allreduce(dF @ dF.T)
        rhs = self.comm.allreduce(dF @ self.F[-1])
        # a tiny Tikhonov term keeps the fit defined when two residual differences align
        reg = 1e-12 * max(float(np.trace(M)), 1e-300)
        gamma = np.linalg.solve(M + reg * np.eye(len(M)), rhs)
        return self.G[-1] - gamma @ dG


class Heartbeat:
    """A line at most every `interval` seconds of one staggered solve: its iterations so
    far, the last damage change and the time in it (`say`: a line printer). Iteration 0
    starts a new solve."""

    def __init__(self, say, interval: float = 60.0, clock=None, load=None):
        self.say = say
        self.interval = float(interval)
        self.clock = clock or time.monotonic
        self.load = load          # () -> the load now, for the line (or None)
        self.start = self.last = self.clock()

    def __call__(self, it: int, dd: float) -> None:
        now = self.clock()
        if it == 0:
            self.start = self.last = now
            return
        if now - self.last < self.interval:
            return
        self.last = now
        at = f" at load {self.load():.6g}" if self.load is not None else ""
        its = f"{it} staggered iteration{'' if it == 1 else 's'}"
        self.say(f"still iterating{at}: {its}, last damage change {dd:.3g}, "
                 f"{(now - self.start) / 60.0:.1f} min in this solve")
