"""A dissipation-controlled step of bulk fracture: the load is the unknown of the step,
fixed by the constraint that the step dissipates `tau` in the bulk (the dissipation-based
arc length of Gutierrez 2004 and Verhoosel, Remmers & Gutierrez 2009, used for phase field
by May, Vignollet & de Borst 2016), in staggered form.

At a fixed damage and interface state the u-problem is homogeneous of degree one in the
load, so the driving energy at load sqrt(s) t is s times that at t: one u-solve gives the
damage update of every load. An iteration of the step:
- the u-solve at the current load t and damage;
- the damage update at s = 1; if the bulk dissipation of the step, D(d) - D_0, is within
  rtol = min(TAU_RTOL, the staggered tolerance) of tau the load stays; otherwise the
  root s of g(s) = D(d(s)) - D_0 - tau, each evaluation one damage update with the
  driving energy times s (g increases with s: more driving energy, more damage, for the
  history solve and the bounded solve alike; g(0) = -tau), by the Illinois form of
  regula falsi on log s, and t <- t sqrt(s).
With `depth` > 0 the map (d, log t) -> (its update, log t + log s / 2) is Anderson-mixed
(staggered.Anderson, restarted when the damage change stops falling; the mixed d kept
within the bounds): on the coarse default scene it cut the iterations of a step from
14-27 to 6-8 (the run's staggered iterations 1123 -> 924, 12.2 -> 9.5 s). The iteration
starts from the current state, which need not be an equilibrium: event control hands over
the plain step's last iterate, or inside a running crack a predictor along the path (from
the accepted state itself the first root, with the u of the uncracked state, put the load
45 % too high).
It has converged when an iteration kept the load and changed d by less than the staggered
tolerance; the step ends with the u-solve at that d (the convergence test of the plain
staggered solve), so it is a converged equilibrium, and its dissipation is tau within
rtol. Where a plain step at held load jumps (the crack snaps back), this one
lowers the load instead: the snap-back is traced.

The problem it drives provides `solve_u_frozen(load, change) -> (newton, linear its)`,
`damage_update(scale) -> L-inf change of d`, `bulk_dissipation()` (collective),
`damage_values()`, `set_damage_values(values, mapped)` and `comm`.
"""
from __future__ import annotations

import math

import numpy as np

from .petsc_opts import SolverError
from .staggered import Anderson, StepStats

TAU_RTOL = 1e-2        # relative tolerance of the dissipation constraint, at most (it is
                       # also at most the staggered tolerance: a wider band lets the
                       # iteration drift at the held load near a limit point)
ROOT_MAX_EVALS = 60    # damage updates of one root search at most
FIRST_STEP = 0.2       # first trial of log s when no slope is known (load x 1.105)
MAX_FIRST = 2.0        # largest first trial of |log s| (load x 2.7)
MAX_LOG_SCALE = 40.0   # |log s| searched at most (the load within a factor 5e8)
MAX_ITS = 300          # iterations of one step at most (measured: converged steps took
                       # 4-130; one that cycled for 2000 converged in 25 with half tau)


class DissipationStep:
    def __init__(self, problem, tol: float, max_it: int, depth: int = 0):
        """`depth`: Anderson mixing of that depth on (d, log t), 0 for none."""
        self.problem = problem
        self.tol = float(tol)          # the staggered tolerance on the damage change
        self.max_it = min(int(max_it), MAX_ITS)
        self.rtol = min(TAU_RTOL, self.tol)
        self.slope = None              # d g / d log s of the last root search
        self.anderson = Anderson(depth, problem.comm.tompi4py()) if depth else None
        self._rank0 = problem.comm.getRank() == 0

    def solve(self, t: float, tau: float, d0: float) -> tuple[float, StepStats]:
        """The load and the equilibrium where the bulk has dissipated `tau` more than the
        accepted state's `d0`, starting from the current state at load t (any iterate:
        the accepted state, or the plain step's last one). Raises SolverError."""
        p = self.problem
        st = StepStats()
        aa = self.anderson
        if aa is not None:
            aa.reset()
        last = None
        dd = self.tol
        for it in range(1, self.max_it + 1):
            # intermediate: it feeds the next damage update (newton.FORCING)
            self._u_solve(t, st, change=dd)
            st.staggered = it
            before = p.damage_values() if aa is not None else None
            dd = p.damage_update(1.0)
            st.damage_its += 1
            g = p.bulk_dissipation() - d0 - tau
            s = 1.0
            if abs(g) <= self.rtol * tau:
                if dd < self.tol:
                    break
            else:
                s, evals = self._root(g, d0, tau)
                st.damage_its += evals
            if aa is None:
                t *= math.sqrt(s)
                continue
            # Anderson mixing of the map (d, log t) -> (its update, log t + log s / 2),
            # restarted when the damage change stops falling (as in staggered.py)
            if last is not None and dd > 0.9 * last:
                aa.reset()
            last = dd
            x = math.log(t)
            mapped = p.damage_values()
            tail = [x] if self._rank0 else []
            mixed = aa.update(np.concatenate([before, tail]),
                              np.concatenate([mapped, [x + 0.5 * math.log(s)]
                                              if self._rank0 else []]))
            x_new = mixed[-1] if self._rank0 else 0.0
            t = math.exp(p.comm.tompi4py().bcast(x_new, root=0))
            p.set_damage_values(mixed[:len(mapped)], mapped)
        else:
            raise SolverError("dissipation-controlled step", "max iterations",
                              f"{self.max_it} iterations at load {t:.6g}, tau {tau:.3g}")
        # u in equilibrium with the accepted d, which its last update changed by < tol:
        # the convergence test of AlternateMinimisation (a plain staggered solve at this
        # load would not do: on a snap-back the state is an unstable fixed point of the
        # load-controlled iteration, which drifts off to a healed or a cracked state)
        self._u_solve(t, st)
        st.converged = True
        return t, st

    def _u_solve(self, t, st, change: float = 0.0) -> None:
        newton, linear = self.problem.solve_u_frozen(t, change)
        st.newton += newton
        st.linear += linear

    def _root(self, g0: float, d0: float, tau: float) -> tuple[float, int]:
        """s with |g(s)| <= rtol tau from g(1) = g0 (the damage of the last update is
        the current one); Illinois regula falsi on x = log s. Returns (s, updates)."""
        p = self.problem

        def g(x):
            p.damage_update(math.exp(x))
            return p.bulk_dissipation() - d0 - tau

        lo = hi = None                       # (x, g) with g < 0 and g > 0
        if g0 < 0:
            lo = (0.0, g0)
        else:
            hi = (0.0, g0)
        step = -g0 / self.slope if self.slope else math.copysign(FIRST_STEP, -g0)
        step = max(-MAX_FIRST, min(MAX_FIRST, step))
        x, evals = step, 0
        side = 0
        while evals < ROOT_MAX_EVALS and abs(x) <= MAX_LOG_SCALE:
            gx = g(x)
            evals += 1
            if abs(gx) <= self.rtol * tau:
                if x != 0.0 and (gx - g0) / x > 0:
                    self.slope = (gx - g0) / x   # the next search's first guess
                return math.exp(x), evals
            if gx < 0:
                if lo is not None and side == -1 and hi is not None:
                    hi = (hi[0], hi[1] / 2)  # Illinois: the stale end's value halved
                lo, side = (x, gx), -1
            else:
                if hi is not None and side == 1 and lo is not None:
                    lo = (lo[0], lo[1] / 2)
                hi, side = (x, gx), 1
            if lo is None:                   # too much dissipation: lower the load more
                x = hi[0] - 2.0 * abs(step)
                step *= 2.0
            elif hi is None:                 # not enough: raise it more
                x = lo[0] + 2.0 * abs(step)
                step *= 2.0
            else:
                x = lo[0] - lo[1] * (hi[0] - lo[0]) / (hi[1] - lo[1])
        raise SolverError("dissipation constraint", "not satisfiable",
                          f"no load within a factor {math.exp(MAX_LOG_SCALE / 2):.0e} "
                          f"dissipates tau = {tau:.3g} ({evals} damage updates, bracket "
                          f"{lo}, {hi})")
