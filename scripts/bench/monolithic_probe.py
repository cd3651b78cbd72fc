#!/usr/bin/env python
"""Monolithic Newton on the coupled (u, d) problem against alternate minimisation (issue 15,
item 3), on one scene and one rank. A probe of the method, not a solver option: the
results in docs/bench/same_problem.md ("A monolithic Newton, measured") are why.

The coupled residual is the staggered loop's own pair of equations, so both schemes have
the same fixed points:
  R_u(u, d) = the u-problem's residual at damage d (hybrid split: g(d) sigma0),
  R_d(u, d) = the AT2 damage gradient with the history H = max(H_accepted, psi_drive(u)),
and its exact Jacobian [[K_uu, K_ud], [K_du, K_dd]] adds to the two sub-problems' own
tangents the couplings
  K_ud = sum_T B^T sigma0_T area_T dg_T/dd  (g_T the exact mean of (1 - d)^2 + k),
  K_du = -2 M_T (1 - d_T) (B^T dpsi+/deps)_T where the history grows (else 0),
solved with MUMPS LU (assembled once per Newton iteration with numpy: the probe counts
iterations and answers, its time per iteration is not a solver's).

Modes:
  --step N [--fd]   steps 1..N-1 by alternate minimisation, then step N twice from the same
                    state: by alternate minimisation (iterations, damage change per
                    iteration) and by Newton from the load predictor with backtracking on
                    |F|; --fd first checks J against central differences of F.
  --polish TOL      every step: alternate minimisation to TOL, then Newton to convergence
                    (|F_u| < 1e-9 x the force scale, |dd| < 1e-9); the totals.

Scope (refused with a message otherwise): AT2 with history, the hybrid split, no cohesive
interface, not periodic, one rank.

    .venv/bin/python scripts/bench/monolithic_probe.py plate.toml --step 35 --fd
    .venv/bin/python scripts/bench/monolithic_probe.py plate.toml --polish 1e-2
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--step", type=int, help="compare both schemes at this load step")
    mode.add_argument("--polish", type=float, metavar="TOL",
                      help="every step: staggered to TOL, then Newton")
    ap.add_argument("--steps", type=int, default=0, help="--polish: the first N steps only")
    ap.add_argument("--fd", action="store_true", help="--step: finite-difference check of J")
    ap.add_argument("--max-it", type=int, default=50, help="Newton iterations at most")
    a = ap.parse_args(argv)
    if a.step is not None and a.step < 1:
        ap.error(f"--step {a.step}: must be a load step number >= 1")
    if a.polish is not None and not a.polish > 0:
        ap.error(f"--polish {a.polish}: must be a positive tolerance")
    if a.max_it < 1:
        ap.error(f"--max-it {a.max_it}: must be >= 1")
    return a


def out_of_scope(sim) -> str | None:
    p = sim.params.model
    if sim.comm.getSize() != 1:
        return "runs on one rank"
    if sim.dmg is None:
        return "needs a scene whose materials crack"
    if (p.damage, p.irreversibility, p.split) != ("AT2", "history", "hybrid"):
        return (f"model.damage = {p.damage}, model.irreversibility = {p.irreversibility}, "
                f"model.split = {p.split}: the probe covers AT2, history, hybrid")
    if len(sim.lm.coh):
        return "the scene has a cohesive interface (its d-coupling is not in the probe)"
    if sim.disp.periodic:
        return "the scene is periodic (its macro strain loop is not in the probe)"
    return None


class Coupled:
    """F(u, d) and its Jacobian as one AIJ matrix over [free u dofs, d dofs] (1 rank)."""

    def __init__(self, sim):
        from petsc4py import PETSc
        self.PETSc = PETSc
        self.sim, self.disp, self.dmg = sim, sim.disp, sim.dmg
        disp, dmg = self.disp, self.dmg
        self.gu = disp.V.lgmap.apply(np.arange(disp.V.nlocal_dofs, dtype=PETSc.IntType))
        self.gd = dmg.D.lgmap.apply(np.arange(dmg.D.nlocal_dofs, dtype=PETSc.IntType))
        self.nu, self.nd = disp.x.getSize(), dmg.x.getSize()
        self.N = self.nu + self.nd
        cells = dmg.cells
        self.cells = cells
        self.udofs = disp.bulk.dofs[cells]
        self.ddofs = dmg.op.dofs
        self.area = disp.bulk.area[cells]
        self.lam, self.mu = disp.bulk.lam[cells], disp.bulk.mu[cells]
        self.fu = disp.x.duplicate()
        self.fd = dmg.x.duplicate()

    def set_state(self, xu, xd) -> None:
        xu.copy(self.disp.x)
        self.disp._to_local(self.disp.x)
        self.dmg.set_global(xd)

    def residual(self, xu, xd) -> np.ndarray:
        PETSc = self.PETSc
        disp, dmg = self.disp, self.dmg
        self.set_state(xu, xd)
        disp.residual(disp.x, self.fu)
        H = dmg.driving()            # max(H_accepted, psi_drive(u))
        dmg._psi = H
        dmg._work.setArray(dmg.op.gradient(disp.d, H))
        self.fd.zeroEntries()
        dmg.D.dm.localToGlobal(dmg._work, self.fd, addv=PETSc.InsertMode.ADD_VALUES)
        return np.concatenate([self.fu.getArray(), self.fd.getArray()])

    def jacobian(self):
        """At the state of the last residual call."""
        from pfpetsc.physics import elasticity as el
        PETSc = self.PETSc
        disp, dmg, bulk = self.disp, self.dmg, self.disp.bulk
        u, d, nu = disp.u, disp.d, self.nu
        parts = []
        disp.jacobian(disp.x, disp.A)
        parts.append(_coo(disp.A, 0))
        dmg.hessian(dmg.x, dmg.A)            # (2H + Gc/l) M + Gc l K at dmg._psi = H
        parts.append(_coo(dmg.A, nu))
        eps = bulk.strains(u)[self.cells]
        sig0 = el.bulk_response(eps, self.lam, self.mu, 1.0, "hybrid", energies=False)[0]
        f0 = bulk._forces_of(np.ascontiguousarray(sig0.T), self.cells)     # (6, n)
        a = 1.0 - d[self.ddofs]                                             # (n, 3)
        dg = -(a + a.sum(axis=1, keepdims=True)) / 6.0    # d mean((1-d)^2) / d d_j
        kud = f0.T[:, :, None] * dg[:, None, :]                             # (n, 6, 3)
        parts.append((np.broadcast_to(self.gu[self.udofs][:, :, None], kud.shape).ravel(),
                      np.broadcast_to(self.gd[self.ddofs][:, None, :], kud.shape).ravel() + nu,
                      kud.ravel()))
        spec = el.bulk_response(eps, self.lam, self.mu, 0.0, "spectral", energies=True)
        pp, pm = spec[2], spec[3]
        sigp = sig0 - spec[0]                           # dpsi+/deps = sigma0 - sigma_-
        grows = (pp > dmg.history_accepted) & ~(pp < pm)   # where H = psi_drive(u)
        bs = bulk._forces_of(np.ascontiguousarray(sigp.T), self.cells) / self.area
        ma = -2.0 * np.einsum("nij,nj->ni", dmg.op.M, a)                   # (n, 3)
        kdu = ma[:, :, None] * (bs.T * grows[:, None])[:, None, :]        # (n, 3, 6)
        parts.append((np.broadcast_to(self.gd[self.ddofs][:, :, None], kdu.shape).ravel() + nu,
                      np.broadcast_to(self.gu[self.udofs][:, None, :], kdu.shape).ravel(),
                      kdu.ravel()))
        R, C, V = (np.concatenate(x) for x in zip(*parts))
        ok = (R >= 0) & (C >= 0)          # constrained u dofs map to negative indices
        N = self.N
        key = R[ok].astype(np.int64) * N + C[ok]
        uk, inv = np.unique(key, return_inverse=True)
        vals = np.bincount(inv, weights=V[ok], minlength=len(uk))
        rows, cols = (uk // N).astype(PETSc.IntType), (uk % N).astype(PETSc.IntType)
        ip = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=N))]).astype(PETSc.IntType)
        return PETSc.Mat().createAIJ((N, N), csr=(ip, cols, vals), comm=PETSc.COMM_SELF)


def _coo(A, shift: int):
    ip, j, v = A.getValuesCSR()
    return np.repeat(np.arange(len(ip) - 1), np.diff(ip)) + shift, j + shift, v


class Newton:
    def __init__(self, cs: Coupled):
        PETSc = cs.PETSc
        self.cs = cs
        self.ksp = PETSc.KSP().create(PETSc.COMM_SELF)
        self.ksp.setOptionsPrefix("mono_")
        self.ksp.setType("preonly")
        pc = self.ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        self.ksp.setFromOptions()

    def solve(self, max_it: int, backtrack: bool, log=None) -> tuple[int, bool]:
        """Newton from the current state; the state is left at the last iterate."""
        PETSc, cs = self.cs.PETSc, self.cs
        xu, xd = cs.disp.x.copy(), cs.dmg.x.copy()
        scale = cs.disp.force_scale(cs.disp.x)
        F = cs.residual(xu, xd)
        nu = cs.nu
        # the merit of the backtracking: each residual relative to its own force scale
        # (|F| alone is ruled by whichever equation has the larger units)
        scale_d = np.linalg.norm(cs.dmg.op.rhs_history(cs.dmg._psi))

        def merit(F):
            return np.linalg.norm(F[:nu]) / scale + np.linalg.norm(F[nu:]) / scale_d
        for it in range(1, max_it + 1):
            J = cs.jacobian()
            self.ksp.setOperators(J)
            dx = J.createVecRight()
            self.ksp.solve(PETSc.Vec().createWithArray(-F), dx)
            if self.ksp.getConvergedReason() <= 0:
                raise RuntimeError(f"coupled LU solve failed: KSP reason "
                                   f"{self.ksp.getConvergedReason()}")
            step = dx.getArray().copy()
            u0, d0, f0 = xu.getArray().copy(), xd.getArray().copy(), merit(F)
            alpha = 1.0
            while True:
                xu.setArray(u0 + alpha * step[:nu])
                xd.setArray(d0 + alpha * step[nu:])
                F = cs.residual(xu, xd)
                if not backtrack or merit(F) < (1.0 - 1e-4 * alpha) * f0 \
                        or alpha < 1e-3:
                    break
                alpha *= 0.5
            J.destroy()
            fu, dd = np.linalg.norm(F[:nu]), alpha * np.abs(step[nu:]).max()
            if log is not None:
                log(f"  Newton {it:3d}  step {alpha:.3g}  |F_u|/scale {fu / scale:.2e}  "
                    f"|F_d| {np.linalg.norm(F[nu:]):.2e}  |dd| {dd:.2e}  "
                    f"stress {cs.disp.average_stresses()[0]:.6f}")
            if not np.isfinite(fu):
                return it, False
            if fu < 1e-9 * scale and dd < 1e-9:
                return it, True
        return max_it, False

    def fd_check(self, log) -> float:
        """The relative difference of J v against central differences of F, smallest over
        three step sizes."""
        cs = self.cs
        xu, xd = cs.disp.x.copy(), cs.dmg.x.copy()
        cs.residual(xu, xd)
        J = cs.jacobian()
        rng = np.random.default_rng(0)
        v = rng.standard_normal(cs.N)
        v[:cs.nu] *= 1e-3 * max(np.abs(xu.getArray()).max(), 1e-30)
        v[cs.nu:] *= 1e-2
        jv = J.createVecLeft()
        J.mult(cs.PETSc.Vec().createWithArray(v), jv)
        jv = jv.getArray().copy()
        best = np.inf
        for h in (1e-2, 1e-3, 1e-4):
            f = []
            for sgn in (1.0, -1.0):
                yu, yd = xu.copy(), xd.copy()
                yu.setArray(xu.getArray() + sgn * h * v[:cs.nu])
                yd.setArray(xd.getArray() + sgn * h * v[cs.nu:])
                f.append(cs.residual(yu, yd))
            fd = (f[0] - f[1]) / (2.0 * h)
            err = np.linalg.norm(jv - fd) / np.linalg.norm(fd)
            log(f"  finite differences, h = {h:g}: |J v - dF|/|dF| = {err:.2e}")
            best = min(best, err)
        cs.set_state(xu, xd)
        return best


def main(argv) -> int:
    a = parse(argv)
    from pfpetsc.problem.simulation import Simulation
    from pfpetsc.scene import load_scene
    from pfpetsc.scene.params import Params
    try:
        params = Params.from_scene(load_scene(a.scene, a.set))
    except (ValueError, OSError) as e:
        print(f"monolithic_probe: {e}", file=sys.stderr)
        return 2
    sim = Simulation(params)
    why = out_of_scope(sim)
    if why:
        print(f"monolithic_probe: {a.scene}: {why}", file=sys.stderr)
        return 2
    inc = params.loading.initial_step
    if params.loading.max_step != inc:
        print("monolithic_probe: needs fixed increments (loading.max_step = "
              "loading.initial_step)", file=sys.stderr)
        return 2
    nsteps = int(round(params.loading.max_strain / inc))
    try:
        return _probe(a, sim, inc, nsteps)
    except RuntimeError as e:      # a failed coupled solve or staggered loop: said once
        print(f"monolithic_probe: {e}", file=sys.stderr)
        return 1


def _probe(a, sim, inc: float, nsteps: int) -> int:
    cs = Coupled(sim)
    newton = Newton(cs)
    disp = sim.disp
    if a.step is not None:
        if a.step > nsteps:
            print(f"monolithic_probe: --step {a.step}: the scene has {nsteps} steps",
                  file=sys.stderr)
            return 2
        for s in range(1, a.step):
            sim.solve_at(s * inc)
            sim.accept()
        state = sim.save()
        t0 = time.perf_counter()
        st = sim.solve_at(a.step * inc)
        print(f"step {a.step}, alternate minimisation: {st.staggered} iterations "
              f"({time.perf_counter() - t0:.2f} s), stress {disp.average_stresses()[0]:.6f}")
        print("  damage change per iteration: " + " ".join(f"{x:.1e}" for x in st.dd))
        sim.restore(state)
        sim._predict(a.step * inc)
        if a.fd:
            err = newton.fd_check(print)
            print(f"finite-difference check: {err:.2e}")
        t0 = time.perf_counter()
        its, ok = newton.solve(a.max_it, backtrack=True, log=print)
        print(f"step {a.step}, monolithic Newton: {'converged' if ok else 'NOT converged'} "
              f"after {its} iterations ({time.perf_counter() - t0:.2f} s), stress "
              f"{disp.average_stresses()[0]:.6f}")
        return 0
    sim.stag.tol = a.polish
    last = nsteps if a.steps <= 0 else min(a.steps, nsteps)
    tot_s = tot_n = 0
    peak = 0.0
    t0 = time.perf_counter()
    for s in range(1, last + 1):
        st = sim.solve_at(s * inc)
        before = disp.average_stresses()[0]
        its, ok = newton.solve(a.max_it, backtrack=False)
        if not ok:
            print(f"step {s}: Newton NOT converged after {its} iterations")
            return 1
        tot_s, tot_n = tot_s + st.staggered, tot_n + its
        stress = disp.average_stresses()[0]
        peak = max(peak, stress)
        print(f"step {s:3d}  staggered {st.staggered:3d}  Newton {its:2d}  stress "
              f"{before:.6f} -> {stress:.9f}", flush=True)
        sim.accept()
    print(f"polish {a.polish:g}: {tot_s} staggered + {tot_n} Newton iterations over {last} "
          f"steps, peak {peak:.9f}, {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
