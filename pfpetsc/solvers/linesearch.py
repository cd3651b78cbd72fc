"""Energy line search for a Newton solve of a convex potential, as a SNES line-search pre-check.

The displacement sub-problem at a frozen damage, broken set and contact branch is the
minimization of a convex potential E(u) whose gradient is the residual F(u): the spectral
split's ψ⁺ and ψ⁻ are convex in the strain, and every cohesive branch is a convex quadratic.
E is only C¹, though: the tangent jumps where a principal strain or a gap changes sign, by a
factor up to 1/k_res next to a broken element. The residual norm is then a poor merit
function. At h_fine = l/3 in the onset cascade backtracking on ‖F‖
stalled at ‖F‖ = 4.5e-4 for 30 Newton iterations, every full step raising ‖F‖ although it
lowered E, and the solve ended in DIVERGED_LINE_SEARCH.

Along a Newton direction p = -y (PETSc steps x ← x - λy, with J y = F and J positive
definite) φ(λ) = E(x - λy) is convex with φ'(λ) = -F(x - λy)·y and φ'(0) = -F·J⁻¹F < 0. The
pre-check finds λ with |φ'(λ)| ≤ c|φ'(0)| by a safeguarded secant iteration on the
monotone φ' and scales y by it; the line search after it (`basic`) takes that step. Every λ
with φ'(λ) ≤ 0 decreases E, so the iteration is a descent method on E and needs no energy
differences (which fall below round-off near convergence: an objective-based backtracking
failed there). Where the problem is quadratic (intact, no sign change within the step),
φ'(1) = 0 up to the linear-solver tolerance, λ = 1 is accepted after one residual, and the
SNES reuses that residual (`ResidualProbe`), so the easy steps cost what they did.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

# |φ'(λ)| ≤ CURVATURE |φ'(0)|: a strong-Wolfe curvature condition; 0.1 is the usual choice
# for Newton-type methods with an (almost) exact line search.
CURVATURE = 0.1
# residuals per line search beyond the full step (bisection alone would narrow the bracket
# to 1e-9 in 30)
MAX_EVALS = 30


class ResidualProbe:
    """The residual at the last probed point, handed to the SNES if it asks for that point.

    `evaluate(x, f)` computes a residual; `probe(x)` computes it into the probe's own
    vector and remembers x; `take(x, f)` copies the remembered residual into f when x is,
    bit for bit on every rank, the probed point (then nothing else has been evaluated since,
    so the problem's internal state is that of x as well), and returns False otherwise.
    """

    def __init__(self, evaluate: Callable[[PETSc.Vec, PETSc.Vec], None], template: PETSc.Vec):
        self._evaluate = evaluate
        self.x = template.duplicate()
        self.f = template.duplicate()
        self._valid = False
        self._comm = template.getComm().tompi4py()

    def probe(self, x: PETSc.Vec) -> PETSc.Vec:
        x.copy(self.x)
        self._valid = False
        self._evaluate(self.x, self.f)
        self._valid = True
        return self.f

    def take(self, x: PETSc.Vec, f: PETSc.Vec) -> bool:
        valid, self._valid = self._valid, False
        if not valid:
            return False
        same = np.array_equal(x.getArray(readonly=True), self.x.getArray(readonly=True))
        if not self._comm.allreduce(same, op=MPI.LAND):
            return False
        self.f.copy(f)
        return True

    def store(self, x: PETSc.Vec, f: PETSc.Vec) -> PETSc.Vec:
        """Remember f as the residual at x, computed by the caller (an affine residual's
        update); returns the probe's copy."""
        x.copy(self.x)
        f.copy(self.f)
        self._valid = True
        return self.f

    def forget(self) -> None:
        self._valid = False


class EnergyLineSearch:
    """SNES line-search pre-check: scale the Newton step y to the minimizer of E along it.

    `f` is the SNES's residual vector (it holds F(x) when the pre-check runs), `probe` a
    ResidualProbe of the same problem. `jacobian`: for a residual that is affine in x at the
    frozen state, the matrix J of the Newton step (assembled at x, so the derivative of F
    everywhere): the residual at x - λy is then F(x) - λ J y, one MatMult instead of an
    assembly (the SNES takes it from the probe as the next residual). Counters in `stats`:
    searches, residuals spent beyond the full step, shortened steps, and searches that
    ended without meeting the curvature condition (then the last point with φ' < 0 is
    taken, still a decrease of E).
    """

    def __init__(self, f: PETSc.Vec, probe: ResidualProbe, curvature: float = CURVATURE,
                 max_evals: int = MAX_EVALS, jacobian: PETSc.Mat | None = None):
        if not 0.0 < curvature < 1.0:
            raise ValueError(f"curvature must lie in (0, 1), got {curvature}")
        self.f = f
        self.probe = probe
        self.jacobian = jacobian
        self._jy = f.duplicate() if jacobian is not None else None
        self.c = curvature
        self.max_evals = max_evals
        self._w = f.duplicate()
        self._t = f.duplicate()
        self.stats = {"searches": 0, "extra_residuals": 0, "shortened": 0, "unresolved": 0,
                      "not_descent": 0}

    def slope(self, x: PETSc.Vec, y: PETSc.Vec, lam: float) -> float:
        """φ'(λ) = -F(x - λy)·y."""
        # x - (λy) with λy rounded first: the point the SNES forms after y.scale(λ), bit for
        # bit, so that it finds the residual in the probe
        y.copy(self._t)
        self._t.scale(lam)
        self._w.waxpy(-1.0, self._t, x)
        if self.jacobian is None:
            return -self.probe.probe(self._w).dot(y)
        # F(x - λy) = F(x) - J (λy), with λy as rounded above
        self.jacobian.mult(self._t, self._jy)
        self._jy.aypx(-1.0, self.f)
        return -self.probe.store(self._w, self._jy).dot(y)

    def __call__(self, x: PETSc.Vec, y: PETSc.Vec) -> bool:
        self.stats["searches"] += 1
        s0 = -self.f.dot(y)
        if not s0 < 0.0:
            # not a descent direction (an indefinite or inaccurate tangent): leave the step
            # to the line search proper
            self.stats["not_descent"] += 1
            return False
        tol = self.c * -s0
        s1 = self.slope(x, y, 1.0)
        if s1 <= tol or not np.isfinite(s1):
            # E still falls at the full step, or flattens there; a non-finite residual is
            # left to SNES, which reports it
            return False
        lam = self._bracketed_root(x, y, s0, s1, tol)
        self.stats["shortened"] += 1
        y.scale(lam)
        return True

    def _bracketed_root(self, x, y, s0, s1, tol) -> float:
        """Root of the monotone φ' in [0, 1] (φ'(0) < 0 < φ'(1)), stopped at |φ'| <= tol.

        φ' is piecewise smooth, nearly linear between kinks whose slopes differ by up to
        1/k_res, so neither regula falsi (it creeps along the flat piece) nor Brent's method
        (it keeps the point of smallest |φ'|, on the flat piece, as its best guess) does
        well. A secant through the last two points on one side of the root is exact once
        both lie on the root's linear piece; it is taken when it falls inside the bracket,
        regula falsi otherwise, and a bisection whenever the last residual did not halve the
        bracket (so the bracket at least halves every second residual)."""
        lo, slo, hi, shi = 0.0, s0, 1.0, s1
        sides = {False: [(0.0, s0)], True: [(1.0, s1)]}  # points with φ' < 0 / > 0
        last = True
        widths = [2.0, 1.0]  # bracket widths; the first residual may go to regula falsi
        for _ in range(self.max_evals):
            lam = None
            pts = sides[last]
            if len(pts) >= 2:
                (l1, v1), (l2, v2) = pts[-2], pts[-1]
                if v2 != v1:
                    cand = l2 - v2 * (l2 - l1) / (v2 - v1)
                    if lo < cand < hi:
                        lam = cand
            if lam is None:
                lam = lo - slo * (hi - lo) / (shi - slo)
            if hi - lo > 0.5 * widths[-2] or not lo < lam < hi:
                lam = 0.5 * (lo + hi)
            s = self.slope(x, y, lam)
            self.stats["extra_residuals"] += 1
            if abs(s) <= tol:
                return lam
            last = s > 0.0
            sides[last].append((lam, s))
            if last:
                hi, shi = lam, s
            else:
                lo, slo = lam, s
            widths.append(hi - lo)
            if hi - lo <= 1e-12:
                break
        self.stats["unresolved"] += 1
        # φ' < 0 on [0, lo]: E(x - lo·y) < E(x). Only if no point with φ' < 0 was found is
        # the shortest step with φ' > 0 taken instead.
        return lo if lo > 0.0 else hi
