#!/usr/bin/env python3
"""The peer: a plain legacy-FEniCS (dolfin 2019.2) AT2 staggered script for the
same-problem benchmark (scripts/bench/same_problem.py, docs/bench/same_problem.md).

Runs under the system Python that has Debian's python3-dolfin, not the project's venv:

    /usr/bin/python3 scripts/bench/peer_fenics.py MESH.xdmf OUT.json [--steps 40] ...

The problem is the one of issue 15, written the way a FEniCS user would write it, with
the same discrete model as pfpetsc so that the two agree to solver tolerance:
- plane strain, P1 displacement and damage on the same triangles;
- g(d) = (1 - d)^2 + k integrated exactly (quadrature degree 2; the strain is constant
  per triangle), the hybrid split of Ambati et al. (2015): isotropic momentum balance,
  damage driven by the spectral (Miehe) psi+ in plane strain, and no growth where
  psi+ < psi- (the driving energy is 0 there);
- AT2: (2H + Gc/l) d v + Gc l grad d . grad v = 2H v, H = max(H_accepted, psi_drive(u))
  per triangle (DG0), accepted at the end of each load step;
- u_x = -+delta on the left / right edge (delta = eps L / 2), u_y = 0 at the right-edge
  vertex on y = 0; stress = the x-reaction conjugate to eps over the cell area (the sum
  over both edges of +-L/2 times the nodal reaction, divided by L^2);
- the staggered loop of pfpetsc with acceleration off: u-solve; stop when the last
  damage update changed d by less than tol (L-inf); else d-solve. Iterations = u-solves.
Solvers: MUMPS Cholesky for u (preonly), CG + BoomerAMG for d (rtol 1e-10, from the last d).
"""
import argparse
import json
import time

import dolfin as df
import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mesh")
    ap.add_argument("out")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--inc", type=float, default=2e-4, help="strain increment")
    ap.add_argument("--tol", type=float, default=1e-3)
    ap.add_argument("--max-it", type=int, default=2000)
    ap.add_argument("--E", type=float, default=210e3)
    ap.add_argument("--nu", type=float, default=0.3)
    ap.add_argument("--Gc", type=float, default=2.7)
    ap.add_argument("--ell", type=float, default=0.024)
    ap.add_argument("--k", type=float, default=1e-6)
    ap.add_argument("--half", type=float, default=0.5, help="half side of the square")
    a = ap.parse_args()

    df.set_log_level(df.LogLevel.WARNING)
    df.parameters["form_compiler"]["optimize"] = True
    df.parameters["form_compiler"]["cpp_optimize"] = True
    t_setup = time.perf_counter()
    mesh = df.Mesh()
    with df.XDMFFile(mesh.mpi_comm(), a.mesh) as f:
        f.read(mesh)
    V = df.VectorFunctionSpace(mesh, "CG", 1)
    W = df.FunctionSpace(mesh, "CG", 1)
    Q = df.FunctionSpace(mesh, "DG", 0)
    u, v = df.Function(V), df.TestFunction(V)
    du = df.TrialFunction(V)
    d, w = df.Function(W), df.TestFunction(W)
    dd_ = df.TrialFunction(W)
    H, H_acc = df.Function(Q), df.Function(Q)

    E, nu, Gc, ell, k = a.E, a.nu, a.Gc, a.ell, a.k
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))

    def eps(x):
        return df.sym(df.grad(x))

    def sigma0(x):
        return 2 * mu * eps(x) + lam * df.tr(eps(x)) * df.Identity(2)

    def pos(x):
        return 0.5 * (x + abs(x))

    def neg(x):
        return 0.5 * (x - abs(x))

    def psi_drive(x):
        e = eps(x)
        tr = e[0, 0] + e[1, 1]
        rad = df.sqrt(0.25 * (e[0, 0] - e[1, 1]) ** 2 + e[0, 1] ** 2)
        e1, e2 = 0.5 * tr + rad, 0.5 * tr - rad
        pp = 0.5 * lam * pos(tr) ** 2 + mu * (pos(e1) ** 2 + pos(e2) ** 2)
        pm = 0.5 * lam * neg(tr) ** 2 + mu * (neg(e1) ** 2 + neg(e2) ** 2)
        return df.conditional(df.lt(pp, pm), 0.0, pp)

    g = (1 - d) ** 2 + k
    dx2 = df.dx(metadata={"quadrature_degree": 2})
    a_u = g * df.inner(sigma0(du), eps(v)) * dx2
    L_u = df.inner(df.Constant((0.0, 0.0)), v) * df.dx
    r_u = g * df.inner(sigma0(u), eps(v)) * dx2
    a_d = ((2 * H + Gc / ell) * dd_ * w + Gc * ell * df.inner(df.grad(dd_), df.grad(w))) * df.dx
    L_d = 2 * H * w * df.dx
    # DG0 projection of the driving energy: exact (it is constant per triangle), by the
    # cell-local solver instead of a global mass-matrix solve
    q, qt = df.TestFunction(Q), df.TrialFunction(Q)
    proj = df.LocalSolver(qt * q * df.dx, psi_drive(u) * q * df.dx)
    proj.factorize()

    h = a.half
    tolb = 1e-8 * h
    left = df.CompiledSubDomain("on_boundary && near(x[0], -h, t)", h=h, t=tolb)
    right = df.CompiledSubDomain("on_boundary && near(x[0], h, t)", h=h, t=tolb)
    pin = df.CompiledSubDomain("near(x[0], h, t) && near(x[1], 0.0, t)", h=h, t=tolb)
    delta, mdelta = df.Constant(0.0), df.Constant(0.0)
    bcs = [df.DirichletBC(V.sub(0), mdelta, left), df.DirichletBC(V.sub(0), delta, right),
           df.DirichletBC(V.sub(1), df.Constant(0.0), pin, method="pointwise")]
    # the reaction conjugate to eps: +-L/2 on the x dofs of the right / left edge
    cvec = df.Function(V)
    df.DirichletBC(V.sub(0), df.Constant(h), right).apply(cvec.vector())
    df.DirichletBC(V.sub(0), df.Constant(-h), left).apply(cvec.vector())
    area = (2 * h) ** 2

    df.PETScOptions.set("u_ksp_type", "preonly")
    df.PETScOptions.set("u_pc_type", "cholesky")
    df.PETScOptions.set("u_pc_factor_mat_solver_type", "mumps")
    df.PETScOptions.set("d_ksp_type", "cg")
    df.PETScOptions.set("d_ksp_rtol", 1e-10)
    df.PETScOptions.set("d_pc_type", "hypre")
    df.PETScOptions.set("d_pc_hypre_type", "boomeramg")
    su = df.PETScKrylovSolver()
    su.set_options_prefix("u_")
    su.set_from_options()
    sd = df.PETScKrylovSolver()
    sd.set_options_prefix("d_")
    sd.set_from_options()
    sd.parameters["nonzero_initial_guess"] = True
    Au, bu = df.PETScMatrix(), df.PETScVector()
    Ad, bd = df.PETScMatrix(), df.PETScVector()
    d_old = df.Function(W)
    setup = time.perf_counter() - t_setup

    steps, t_u, t_d, t_asm = [], 0.0, 0.0, 0.0
    t0 = time.perf_counter()
    for n in range(1, a.steps + 1):
        strain = n * a.inc
        delta.assign(strain * h)
        mdelta.assign(-strain * h)
        dd, it = float("inf"), 0
        converged = False
        while it < a.max_it:
            it += 1
            ta = time.perf_counter()
            df.assemble_system(a_u, L_u, bcs, A_tensor=Au, b_tensor=bu)
            tb = time.perf_counter()
            su.set_operator(Au)
            su.solve(u.vector(), bu)
            tc = time.perf_counter()
            t_asm += tb - ta
            t_u += tc - tb
            if dd < a.tol:
                converged = True
                break
            proj.solve_local_rhs(H)
            H.vector().set_local(np.maximum(H.vector().get_local(), H_acc.vector().get_local()))
            H.vector().apply("insert")
            d_old.vector()[:] = d.vector()
            td = time.perf_counter()
            df.assemble_system(a_d, L_d, A_tensor=Ad, b_tensor=bd)
            te = time.perf_counter()
            sd.set_operator(Ad)
            sd.solve(d.vector(), bd)
            t_asm += te - td
            t_d += time.perf_counter() - te
            diff = d.vector() - d_old.vector()
            dd = diff.norm("linf")
        if not converged:
            raise SystemExit(f"peer: step {n} did not converge in {a.max_it} iterations")
        H_acc.assign(H)
        stress = df.assemble(r_u).inner(cvec.vector()) / area
        steps.append({"step": n, "strain": strain, "stress": stress, "staggered": it})
    wall = time.perf_counter() - t0
    total = sum(s["staggered"] for s in steps)
    out = {"code": "fenics", "dolfin": df.__version__, "cells": mesh.num_cells(),
           "unknowns": V.dim() + W.dim(), "u_dofs": V.dim(), "d_dofs": W.dim(),
           "setup_s": setup, "wall_s": wall, "staggered": total,
           "s_per_iteration": wall / total, "u_solve_s": t_u, "d_solve_s": t_d,
           "assembly_s": t_asm, "peak_stress": max(s["stress"] for s in steps),
           "steps": steps}
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    print(f"fenics: {out['unknowns']} unknowns, {total} staggered iterations, "
          f"{wall:.1f} s, peak {out['peak_stress']:.6f} MPa")


if __name__ == "__main__":
    main()
