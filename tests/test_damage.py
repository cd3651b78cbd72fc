"""The phase-field (damage) problem against the homogeneous 1D reference and its own
derivatives.

The reference is a bar in uniaxial strain: [0, 1] x [0, 0.1] mm, u_x = eps x on the left and
right edges, u_y = 0 on every boundary vertex. With a uniform d the discrete problem is
solved exactly by the affine field u = (eps x, 0) (patch test: g(d) is uniform), its P1
strains give psi+ = 1/2 E' eps^2 in every cell, and a uniform d solves the discrete damage
equation exactly (a constant is in the kernel of the gradient term; the consistent mass
matrix acts on it as its row sums). So the FE solution IS the 1D homogeneous solution,
up to solver tolerances, and the closed forms below are checked far tighter than the
requested 1 %; the 1 % assertions are kept as the requested acceptance criteria.

E' = lam + 2 mu = E (1 - nu) / ((1 + nu)(1 - 2 nu)): in uniaxial plane strain (eps_xx = eps,
every other in-plane and the out-of-plane strain zero) sigma_xx = E' eps and
psi = 1/2 E' eps^2. With split "none" psi+ = psi; with "spectral" the principal strains are
(eps, 0), tr eps = eps > 0, so psi+ = lam/2 eps^2 + mu eps^2 = 1/2 E' eps^2 as well.
Residual stiffness k = 0 so that the closed forms hold exactly.

Closed forms, a = Gc / l:
  AT2: d = E' eps^2 / (a + E' eps^2), sigma = E' eps (1 - d)^2, peak at E' eps^2 = a/3,
       i.e. d = 1/4 and sigma = (3 sqrt 3 / 16) sqrt(E' Gc / l).
  AT1: d = 0 up to 1/2 E' eps^2 = 3 Gc / (16 l), i.e. eps_c = sqrt(3 Gc / (8 l E')),
       sigma_c = E' eps_c = sqrt(3 E' Gc / (8 l)); above it d = 1 - (eps_c / eps)^2 and
       sigma = E' eps_c (eps_c / eps)^3 (the peak is the threshold).
"""
from functools import lru_cache

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from pfpetsc.fem.damage_ops import DamageOperator
from pfpetsc.fem.space import FieldSpace
from pfpetsc.mesh.build import distribute_mesh
from pfpetsc.problem.damage import DamageProblem
from pfpetsc.problem.displacement import DisplacementProblem
from pfpetsc.solvers.staggered import AlternateMinimisation
from scenes import UNIAXIAL, mesh_of, params, sets_per_unit_load

E, NU, GC, ELL = 2800.0, 0.3, 0.016, 0.05
EP = E * (1 - NU) / ((1 + NU) * (1 - 2 * NU))        # lam + 2 mu = 3769.23 MPa
A = GC / ELL
EPS_PEAK_AT2 = np.sqrt(A / (3 * EP))                  # 5.32e-3
SIG_PEAK_AT2 = 3 * np.sqrt(3) / 16 * np.sqrt(EP * GC / ELL)  # 11.279 MPa
EPS_C_AT1 = np.sqrt(3 * GC / (8 * ELL * EP))          # 5.64e-3
SIG_C_AT1 = np.sqrt(3 * EP * GC / (8 * ELL))          # 21.268 MPa


def d_at2(eps):
    x = EP * np.asarray(eps) ** 2
    return x / (A + x)


def d_at1(eps):
    return np.maximum(0.0, 1.0 - (EPS_C_AT1 / np.asarray(eps)) ** 2)


# ---------------------------------------------------------------------------------------
# the bar
# ---------------------------------------------------------------------------------------
def bar_meshdata(nx=40, ny=4, Lx=1.0, Ly=0.1, jitter=0.0, seed=0):
    """Structured bar, one material "matrix", no interface; alternating diagonals so the
    mesh has no preferred direction. `jitter` moves interior nodes by up to jitter*h."""
    from pfpetsc.mesh.from_arrays import build_mesh_data
    xs, ys = np.linspace(0.0, Lx, nx + 1), np.linspace(0.0, Ly, ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel()], 1)
    if jitter:
        rng = np.random.default_rng(seed)
        inner = (pts[:, 0] > 0) & (pts[:, 0] < Lx) & (pts[:, 1] > 0) & (pts[:, 1] < Ly)
        h = np.array([Lx / nx, Ly / ny])
        pts[inner] += rng.uniform(-jitter, jitter, size=(inner.sum(), 2)) * h
    idx = lambda i, j: i * (ny + 1) + j  # noqa: E731
    tris = []
    for i in range(nx):
        for j in range(ny):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tris += [[a, b, c], [a, c, d]] if (i + j) % 2 == 0 else [[a, b, d], [b, c, d]]
    bnd = {"left": np.array([[idx(0, k), idx(0, k + 1)] for k in range(ny)]),
           "right": np.array([[idx(nx, k), idx(nx, k + 1)] for k in range(ny)]),
           "bottom": np.array([[idx(k, 0), idx(k + 1, 0)] for k in range(nx)]),
           "top": np.array([[idx(k, ny), idx(k + 1, ny)] for k in range(nx)])}
    return build_mesh_data(pts, np.array(tris), np.zeros(len(tris), int), ["matrix"],
                           np.zeros((0, 2), int), np.zeros(0, int), [], bnd, fibers=[],
                           source="bar")


def uniaxial_strain_sets(lm):
    """u_x = load * x on the left and right edges, u_y = 0 on every boundary vertex: a
    state of uniaxial strain eps_xx = load."""
    ev = lm.edge_vertices
    lr = np.unique(np.concatenate([ev["left"], ev["right"]]))
    every = np.unique(np.concatenate([ev[k] for k in ("left", "right", "bottom", "top")]))
    return sets_per_unit_load([(lr, 0, lm.coords[lr, 0]), (every, 1, 0.0)])


def bar_scene(model, irreversibility, split, check=True):
    sets = {"materials.matrix.E": E, "materials.matrix.nu": NU,
            "materials.matrix.Gc": GC, "materials.matrix.l": ELL,
            "materials.matrix.fracture": True, "model.split": split,
            "model.residual_stiffness": 0.0, "model.damage": model,
            "model.irreversibility": irreversibility}
    if check:
        return params(sets)
    # past the scene's validation (AT1 with history): the numerical layer's own check
    import dataclasses
    p = params(dict(sets, **{"model.damage": "AT2", "model.irreversibility": "history"}))
    return dataclasses.replace(p, model=dataclasses.replace(p.model, damage=model,
                                                            irreversibility=irreversibility))


def bar_problem(model, irreversibility, split="spectral", comm=None):
    comm = comm or PETSc.COMM_WORLD
    md = bar_meshdata() if comm.getRank() == 0 else None
    lm = distribute_mesh(md, comm)
    sc = bar_scene(model, irreversibility, split)
    P = DisplacementProblem(lm, sc, uniaxial_strain_sets(lm), UNIAXIAL, comm)
    D = DamageProblem(P, sc)
    if irreversibility == "bounds":
        # The default d_tao_gatol = 1e-9 is absolute, and the damage gradient scales with
        # the element area (here ~1e-4 per unit change of d): it leaves d non-uniform by
        # ~1e-7 (measured), 4e-5 relative at d = 3e-3. Tighten on this TAO object only
        # (the global options database is untouched): absolute 1e-13 (relative ~1e-9,
        # reached at once when restarting from a converged d) or a 1e-10 reduction.
        D.solver.tao.setTolerances(gatol=1e-13, grtol=0.0, gttol=1e-10)
    S = AlternateMinimisation(P, D, tol=1e-7, max_it=50, acceleration="none", omega=1.0,
                              depth=5)
    return P, D, S


def damage_stats(D):
    """(min, max, mean over owned vertices) of d, global (collective)."""
    lm = D.lm
    mc = lm.comm
    m = D.D.vertex_mask & lm.vertex_owned
    dv = D.D.vertex_values(D.dloc.getArray())[m, 0]
    lo = mc.allreduce(float(dv.min()) if dv.size else np.inf, op=MPI.MIN)
    hi = mc.allreduce(float(dv.max()) if dv.size else -np.inf, op=MPI.MAX)
    s = mc.allreduce(float(dv.sum()))
    n = mc.allreduce(int(dv.size))
    return lo, hi, s / n


def owned_damage(D):
    m = D.D.vertex_mask & D.lm.vertex_owned
    return D.D.vertex_values(D.dloc.getArray())[m, 0].copy()


def drive(P, D, S, eps_path, on_step=None):
    """Accepted steps along `eps_path`: rows (eps, sigma_x from reactions, dmin, dmax,
    dmean, staggered iterations)."""
    rows = []
    for e in eps_path:
        P.set_load(float(e))
        st = S.solve()
        D.commit()
        sx, _ = P.average_stresses()
        lo, hi, mean = damage_stats(D)
        rows.append((float(e), sx, lo, hi, mean, st.staggered))
        if on_step is not None:
            on_step(D)
    return np.array(rows)


@lru_cache(maxsize=None)
def at2_curve(irreversibility, split):
    """Loading to 1.2 x the peak strain, 1 % steps around the peak (cached: shared by the
    peak and the uniformity tests; every rank runs the same tests in the same order)."""
    # offset by 0.3 %: no step lands exactly on the peak, which must be found by sampling
    f = np.concatenate([np.arange(0.1, 0.9, 0.1), np.arange(0.903, 1.1, 0.01), [1.15, 1.2]])
    return drive(*bar_problem("AT2", irreversibility, split), f * EPS_PEAK_AT2)


AT1_F = np.array([0.2, 0.4, 0.6, 0.8, 0.9, 0.95, 0.99, 0.995, 1.005, 1.02, 1.05])


@lru_cache(maxsize=None)
def at1_curve():
    return drive(*bar_problem("AT1", "bounds", "spectral"), AT1_F * EPS_C_AT1)


def report(msg):
    if PETSc.COMM_WORLD.getRank() == 0:
        print(msg)


AT2_CASES = [("history", "none"), ("history", "spectral"), ("bounds", "spectral")]


# ---------------------------------------------------------------------------------------
# 1. peak stress of AT2, threshold of AT1
# ---------------------------------------------------------------------------------------
@pytest.mark.mpi
@pytest.mark.parametrize("irreversibility,split", AT2_CASES)
def test_bar_at2_peak_stress_and_damage_at_peak(irreversibility, split):
    rows = at2_curve(irreversibility, split)
    eps, sx, lo, hi, dm, its = rows.T
    # the reactions agree with sigma = E' eps g(d) at the (uniform) d: the spread of d
    # is < 1e-8 relative (test below), g changes by 2 dd / (1 - d), so 1e-7
    assert np.allclose(sx, EP * eps * (1 - dm) ** 2, rtol=1e-7, atol=0), \
        np.abs(sx / (EP * eps * (1 - dm) ** 2) - 1).max()
    # the discrete solution is the homogeneous 1D one (see the module doc): d to the
    # solver tolerances (KSP rtol 1e-10; TAO tightened above), measured ~1e-10
    assert np.abs(dm - d_at2(eps)).max() < 1e-8, np.abs(dm - d_at2(eps)).max()
    # AT2 damages from the first step (no elastic stage)
    assert lo[0] > 0
    i = int(np.argmax(sx))
    report(f"AT2 {irreversibility}/{split}: peak sigma {sx[i]:.6f} MPa vs closed form "
           f"{SIG_PEAK_AT2:.6f} (rel {sx[i] / SIG_PEAK_AT2 - 1:.2e}), at eps/eps_peak = "
           f"{eps[i] / EPS_PEAK_AT2:.3f}, d = {dm[i]:.6f}; staggered its {int(its.max())} max")
    assert abs(sx[i] / SIG_PEAK_AT2 - 1) < 0.01, (sx[i], SIG_PEAK_AT2)
    # steps of 1 % in strain around the peak (none on it): d = 1/4 + 0.375 (eps/eps_p - 1)
    # there, so the sampled maximum is within 0.375 x 1 % of d = 1/4
    assert abs(dm[i] - 0.25) < 0.01, dm[i]
    assert abs(eps[i] / EPS_PEAK_AT2 - 1) < 0.01
    # a genuine interior maximum: stress rises before and falls after
    assert 0 < i < len(sx) - 1 and sx[-1] < sx[i] and sx[0] < sx[i]
    # displacement control and uniform d: u does not change when d does, so the loop
    # converges at its second iteration
    assert its.max() <= 3, its


@pytest.mark.mpi
def test_bar_at1_elastic_until_threshold_then_damage():
    rows = at1_curve()
    eps, sx, lo, hi, dm, its = rows.T
    below = AT1_F < 1.0
    # d = 0 exactly below the threshold: the lower bound 0 is active and TAO projects
    # onto it (measured: exactly 0.0)
    assert np.abs(hi[below]).max() <= 1e-12 and np.abs(lo[below]).max() <= 1e-12, hi[below]
    assert np.allclose(sx[below], EP * eps[below], rtol=1e-9, atol=0)
    # just above it (0.5 % in strain) damage appears, with the homogeneous value
    above = ~below
    assert lo[above].min() > 0.0
    assert np.abs(dm[above] - d_at1(eps[above])).max() < 1e-8, dm[above] - d_at1(eps[above])
    assert np.allclose(sx[above], EP * EPS_C_AT1 * (EPS_C_AT1 / eps[above]) ** 3, rtol=1e-7)
    i = int(np.argmax(sx))
    report(f"AT1 bounds: peak sigma {sx[i]:.6f} MPa at eps/eps_c = {AT1_F[i]:.3f} vs "
           f"sigma_c {SIG_C_AT1:.6f} (rel {sx[i] / SIG_C_AT1 - 1:.2e}); first d > 0 at "
           f"eps/eps_c = {AT1_F[above][0]:.3f}: d = {dm[above][0]:.6f} "
           f"(closed form {float(d_at1(eps[above][0])):.6f})")
    assert AT1_F[i] == 0.995          # the last elastic step carries the peak
    assert abs(sx[i] / SIG_C_AT1 - 1) < 0.01, (sx[i], SIG_C_AT1)


# ---------------------------------------------------------------------------------------
# 2. uniform damage
# ---------------------------------------------------------------------------------------
@pytest.mark.mpi
@pytest.mark.parametrize("irreversibility,split", AT2_CASES)
def test_bar_damage_stays_uniform_at2(irreversibility, split):
    eps, sx, lo, hi, dm, its = at2_curve(irreversibility, split).T
    rel = (hi - lo) / dm
    report(f"AT2 {irreversibility}/{split}: max (dmax - dmin)/d = {rel.max():.2e}")
    assert rel.max() < 1e-8, rel


@pytest.mark.mpi
def test_bar_damage_stays_uniform_at1():
    eps, sx, lo, hi, dm, its = at1_curve().T
    damaged = dm > 0
    assert damaged.sum() == np.sum(AT1_F > 1.0), dm
    rel = (hi[damaged] - lo[damaged]) / dm[damaged]
    report(f"AT1 bounds: max (dmax - dmin)/d = {rel.max():.2e}")
    assert rel.max() < 1e-8, rel


# ---------------------------------------------------------------------------------------
# 3. irreversibility
# ---------------------------------------------------------------------------------------
@pytest.mark.mpi
@pytest.mark.parametrize("model,irreversibility", [("AT2", "history"), ("AT2", "bounds"),
                                                   ("AT1", "bounds")])
def test_bar_damage_never_decreases_load_unload_reload(model, irreversibility):
    """Load to d = 0.3, unload to eps = 0, reload past the previous maximum: d never
    decreases at any vertex between accepted states; while unloaded it stays put (and
    the bar unloads along the damaged secant); past the previous maximum it grows again."""
    P, D, S = bar_problem(model, irreversibility)
    mc = P.comm.tompi4py()
    # strain at which the homogeneous d = 0.3
    emax = (np.sqrt(3.0 / 7.0) * np.sqrt(A / EP) if model == "AT2"
            else EPS_C_AT1 / np.sqrt(0.7))
    load = np.linspace(0.0, emax, 9)[1:]
    unload = np.linspace(emax, 0.0, 5)[1:]
    reload = np.linspace(0.0, 1.1 * emax, 7)[1:]
    path = np.concatenate([load, unload, reload])
    states = []
    rows = drive(P, D, S, path, on_step=lambda dd: states.append(owned_damage(dd)))
    eps, sx, lo, hi, dm, its = rows.T
    drops = [float((b - a).min()) if a.size else np.inf for a, b in zip(states, states[1:])]
    worst = mc.allreduce(min(drops), op=MPI.MIN)
    report(f"{model} {irreversibility}: d at the turning point {dm[len(load) - 1]:.6f}, "
           f"min over vertices and steps of d_new - d_old: {worst:.2e}")
    # bounds: TAO keeps d >= lb exactly; history: H frozen, the same linear solve
    assert worst >= -1e-12, worst
    n1 = len(load)
    dturn = dm[n1 - 1]
    assert abs(dturn - 0.3) < 1e-6, dturn
    # unloaded and reloaded up to the old maximum: d stays at its value at the turn
    frozen = slice(n1, n1 + len(unload) + np.searchsorted(reload, emax * (1 - 1e-12)))
    assert np.abs(hi[frozen] - dturn).max() < 1e-9 and np.abs(lo[frozen] - dturn).max() < 1e-9
    # secant unloading: sigma = E' eps g(d_turn), zero at eps = 0
    assert np.allclose(sx[frozen], EP * eps[frozen] * (1 - dturn) ** 2, rtol=1e-7, atol=1e-9)
    # past the old maximum, damage grows again along the monotonic curve
    ref = d_at2 if model == "AT2" else d_at1
    assert dm[-1] > dturn + 0.02 and abs(dm[-1] - ref(eps[-1])) < 1e-8, (dm[-1], ref(eps[-1]))


# ---------------------------------------------------------------------------------------
# 4. DamageOperator: derivatives and closed-form integrals
# ---------------------------------------------------------------------------------------
def small_operator(model, seed=3):
    """A jittered 8 x 4 bar on one rank, all cells cracking, random Gc and l per cell."""
    md = bar_meshdata(nx=8, ny=4, Lx=1.0, Ly=0.5, jitter=0.25, seed=seed)
    lm = distribute_mesh(md, PETSc.COMM_SELF)
    space = FieldSpace(lm, "damage", 1)
    rng = np.random.default_rng(seed)
    nt = len(lm.tri)
    Gc = rng.uniform(0.5, 2.0, nt) * GC
    ell = rng.uniform(0.5, 2.0, nt) * 0.1
    op = DamageOperator(lm, space, np.arange(nt), Gc, ell, model)
    return lm, space, op, rng


def total_energy(op, d, psi, k):
    el, fr = op.energy(d, psi, k)
    return el + fr


def dense_hessian(space, op, psi):
    """The Hessian assembled twice: the second time in place, as a run does (on a small
    operator: through the weighted sum of its two fixed terms, ElementScatter.add_weighted)."""
    H = space.matrix()
    for _ in range(2):
        H.zeroEntries()
        op.add_hessian(H, psi)
        H.assemble()
    assert op.scatter._mat_order(H).weighted is not None
    n = H.getSize()[0]
    Hg = H.getValues(range(n), range(n))
    l2g = space.lgmap.getIndices()[: space.nlocal_dofs]  # serial, no constraints: all free
    return Hg[np.ix_(l2g, l2g)]                             # in local numbering


@pytest.mark.parametrize("model", ["AT2", "AT1"])
def test_damage_operator_gradient_and_hessian_match_finite_differences(model):
    """The energy is quadratic in d, so central differences are exact up to round-off:
    errors are ~1e-16 |E| / h, and the tolerances (1e-8) leave margin for that only."""
    lm, space, op, rng = small_operator(model)
    n = space.nlocal_dofs
    nt = len(lm.tri)
    psi = rng.uniform(0.0, 0.5, nt)
    d = rng.uniform(0.0, 1.0, n)
    k = 1e-3
    h = 1e-4
    g = op.gradient(d, psi)
    I = np.eye(n)
    fd = np.array([(total_energy(op, d + h * I[i], psi, k) - total_energy(op, d - h * I[i], psi, k))
                   / (2 * h) for i in range(n)])
    err = np.abs(fd - g).max() / np.abs(g).max()
    assert err < 1e-8, err
    # Hessian: symmetric, H v = FD of the gradient along random directions
    Hd = dense_hessian(space, op, psi)
    assert np.abs(Hd - Hd.T).max() <= 1e-14 * np.abs(Hd).max()
    for _ in range(3):
        v = rng.normal(size=n)
        fdv = (op.gradient(d + h * v, psi) - op.gradient(d - h * v, psi)) / (2 * h)
        Hv = Hd @ v
        assert np.abs(Hv - fdv).max() < 1e-8 * np.abs(Hv).max(), np.abs(Hv - fdv).max()
    # convex in d (psi >= 0): the Hessian is positive definite
    assert np.linalg.eigvalsh(Hd).min() > 0
    # the history right-hand side is minus the gradient at d = 0
    assert np.allclose(op.rhs_history(psi), -op.gradient(np.zeros(n), psi), rtol=0,
                       atol=1e-15 * np.abs(g).max())
    # the degraded energy's own gradient (the drive's excess, DamageProblem.drive_excess)
    gd = op.degradation_gradient(d, psi)
    fd = np.array([(op.energy(d + h * I[i], psi, k)[0] - op.energy(d - h * I[i], psi, k)[0])
                   / (2 * h) for i in range(n)])
    assert np.abs(fd - gd).max() < 1e-8 * np.abs(gd).max()


@pytest.mark.parametrize("model", ["AT2", "AT1"])
def test_damage_operator_energy_closed_forms(model):
    """Energy of a uniform d and of a linear d against the integrals written out by hand,
    and the degraded energy against the u-problem's own integral of g (the two problems
    must use the same g integral for the staggered scheme to minimise one energy)."""
    from pfpetsc.fem.assembly import BulkOperator, mean_square_linear
    lm, space, op, rng = small_operator(model)
    n = space.nlocal_dofs
    nt = len(lm.tri)
    area = op.area
    cw, w_lin = (2.0, False) if model == "AT2" else (8.0 / 3.0, True)
    psi = rng.uniform(0.0, 0.5, nt)
    k = 1e-3
    c = 0.37
    el, fr = op.energy(np.full(n, c), psi, k)
    assert np.isclose(el, np.sum(psi * area) * ((1 - c) ** 2 + k), rtol=1e-13)
    w = c if w_lin else c * c
    assert np.isclose(fr, np.sum(op.Gc / cw * w / op.ell * area), rtol=1e-13)
    # linear d = 0.2 + 0.5 x - 0.3 y (within [0, 1] on the mesh): |grad d|^2 = 0.34
    dv = np.empty(n)
    dv[space.vdof[:, 0]] = 0.2 + 0.5 * lm.coords[:, 0] - 0.3 * lm.coords[:, 1]
    assert dv.min() >= 0 and dv.max() <= 1
    de = dv[op.dofs]
    wint = de.mean(axis=1) * area if w_lin else mean_square_linear(de) * area
    frac = np.sum(op.Gc / cw * (wint / op.ell + op.ell * 0.34 * area))
    el, fr = op.energy(dv, psi, k)
    assert np.isclose(fr, frac, rtol=1e-12), (fr, frac)
    # the u-problem's degradation integral of the same d
    space.materials = ["matrix"]
    V = FieldSpace(lm, "displacement", 2)
    bulk = BulkOperator(lm, V, np.ones(nt), np.ones(nt), "none", k, space)
    assert np.isclose(el, np.sum(area * psi * bulk.degradation(dv)), rtol=1e-12)


def test_the_u_problems_degradation_is_the_exact_mean_of_g_over_each_triangle():
    """g = (1 - d)^2 + k of a random vertex damage, averaged over each triangle by the
    edge-midpoint rule (exact for quadratics), against BulkOperator.degradation; the cells
    of a material that cannot crack keep g = 1."""
    from pfpetsc.fem.assembly import BulkOperator
    lm, space, op, rng = small_operator("AT2")
    nt = len(lm.tri)
    k = 1e-3
    space.materials = ["matrix"]
    V = FieldSpace(lm, "displacement", 2)
    bulk = BulkOperator(lm, V, np.ones(nt), np.ones(nt), "hybrid", k, space)
    dv = rng.uniform(0.0, 1.0, space.nlocal_dofs)
    de = dv[space.vdof[lm.tri][:, :, 0]]
    mid = 0.5 * (de + np.roll(de, -1, axis=1))
    ref = np.mean((1.0 - mid) ** 2, axis=1) + k
    g = bulk.degradation(dv)
    assert bulk.cracking.all()
    np.testing.assert_allclose(g, ref, rtol=1e-14, atol=0)
    bulk.cracking[::2] = False
    bulk._crack_cells = bulk._g = None
    g = bulk.degradation(dv)
    assert np.all(g[::2] == 1.0)
    np.testing.assert_allclose(g[1::2], ref[1::2], rtol=1e-14, atol=0)


def test_at1_with_history_is_refused():
    P, _, _ = bar_problem("AT2", "history", comm=PETSc.COMM_SELF)
    with pytest.raises(ValueError, match="bounds"):
        DamageProblem(P, bar_scene("AT1", "history", "spectral", check=False))


# ---------------------------------------------------------------------------------------
# 5. damage dofs only where the material can crack (a scene models only what can happen in it)
# ---------------------------------------------------------------------------------------
@pytest.mark.mpi
def test_damage_space_only_on_matrix_vertices():
    from pfpetsc.fem.fields import make_spaces
    comm = PETSc.COMM_WORLD
    mc = comm.tompi4py()
    sc = params(**{"mesh.h_fine": 0.004, "mesh.h_coarse": 0.02})
    lm = mesh_of(sc, comm)
    spaces = make_spaces(lm, sc.fracturing())
    V, D = spaces["displacement"], spaces["damage"]
    imat = lm.materials.index("matrix")
    # distinct vertices of matrix triangles, over all ranks (by serial vertex number)
    loc = np.unique(lm.vertex_source[lm.tri[lm.tri_material == imat].ravel()])
    matrix_verts = np.unique(np.concatenate(mc.allgather(loc)))
    # and independently from the serial split mesh on rank 0
    ref = None
    if comm.getRank() == 0:
        sm = lm.serial
        ref = int(np.unique(sm.triangles[sm.cell_material == imat].ravel()).size)
    ref = mc.bcast(ref, root=0)
    n_d = D.global_size
    n_u = V.global_size // 2           # no constraints here: every vertex has 2 free dofs
    n_vert = mc.allreduce(int(lm.vertex_owned.sum()))
    report(f"damage dofs {n_d} on {n_vert} vertices ({n_u} displacement vertices): "
           f"{n_vert - n_d} fiber vertices carry none, saving {100 * (1 - n_d / n_u):.1f} % "
           f"of the damage unknowns")
    assert n_d == matrix_verts.size == ref, (n_d, matrix_verts.size, ref)
    assert n_u == n_vert
    assert n_d < n_u
    # locally: the mask is exactly "a vertex of some matrix triangle, on any rank"
    assert np.array_equal(D.vertex_mask, np.isin(lm.vertex_source, matrix_verts))
    # and each owned damage dof is counted once
    assert mc.allreduce(int(D.owned_size)) == n_d


# ---------------------------------------------------------------------------------------
# 4. a fully formed crack across a strip dissipates G_c per unit length (mesh-corrected)
# ---------------------------------------------------------------------------------------
def discrete_crack_energy_1d(model, h, ell, gc=GC, half_length=1.0):
    """Surface energy per unit crack length of the P1 minimiser on a uniform 1D grid
    (consistent mass, as in DamageOperator) with d = 1 at the crack node and d >= 0: the
    exact discrete reference of the mesh correction. Two half-lines, solved by an active
    set (AT1's profile has compact support). For AT2 it equals Gc sqrt(1 + h^2/(12 l^2))
    to round-off (checked below)."""
    n = int(round(half_length / h))
    K = np.zeros((n + 1, n + 1))
    M = np.zeros((n + 1, n + 1))
    for e in range(n):
        i = [e, e + 1]
        K[np.ix_(i, i)] += np.array([[1.0, -1.0], [-1.0, 1.0]]) / h
        M[np.ix_(i, i)] += np.array([[2.0, 1.0], [1.0, 2.0]]) * h / 6.0
    if model == "AT2":
        Q, c = gc / 2 * (M / ell + ell * K), np.zeros(n + 1)   # E = d.Q.d + c.d
    else:
        Q, c = 3 * gc / 8 * ell * K, 3 * gc / (8 * ell) * M.sum(axis=1)
    free = np.arange(1, n + 1)
    d = np.zeros(n + 1)
    d[0] = 1.0
    active = np.zeros(n + 1, bool)
    for _ in range(200):
        f = free[~active[free]]
        rhs = -(Q[np.ix_(f, [0])][:, 0] * 2 + c[f]) / 2.0
        d[:] = 0.0
        d[0] = 1.0
        d[f] = np.linalg.solve(Q[np.ix_(f, f)], rhs)
        grad = 2 * Q @ d + c
        new = active.copy()
        # free nodes below zero join the active set; active ones leave it when the
        # energy would decrease by raising them
        new[free] = np.where(active[free], grad[free] >= 0.0, d[free] <= 0.0)
        d[new] = 0.0
        if np.array_equal(new, active):
            break
        active = new
    return 2.0 * float(d @ Q @ d + c @ d)


def test_discrete_crack_reference_is_the_known_closed_form_for_at2():
    for r in (0.5, 0.25, 0.1):
        e = discrete_crack_energy_1d("AT2", r * ELL, ELL)
        assert e == pytest.approx(GC * np.sqrt(1 + r * r / 12), rel=1e-9)
    # and tends to Gc for both models (AT1 from above, like AT2)
    for model in ("AT2", "AT1"):
        e = discrete_crack_energy_1d(model, ELL / 50, ELL)
        assert e == pytest.approx(GC, rel=3e-3)


@pytest.mark.mpi
@pytest.mark.parametrize("model", ["AT2", "AT1"])
def test_fully_formed_crack_across_the_strip_dissipates_gc_per_length(model):
    """The strip [0,1] x [0,0.1] (h = l/2) cut by a crack: d = 1 held on the vertical mesh
    line x = 0.5 (lower bound 1), unloaded; the bounded damage solve gives the crack's
    profile. Its fracture energy is bracketed: not below Gc H (the continuum minimum over
    all of H1, which contains the P1 space; the strip's half-length 10 l truncates
    nothing measurable) and not above H times the discrete 1D minimum (profiles
    depending on x only are P1 functions of this mesh, so the 2D minimum can only be
    lower). At h = l/2 the bracket is [1, 1.0104] Gc H for AT2 and [1, 1 + c] for AT1."""
    P, D, _ = bar_problem(model, "bounds", "spectral")
    assert D.solver.tao.getType() == "tron"  # the default bounded solver (BNLS stalled)
    lm = D.lm
    xv = lm.coords[:, 0]
    line = D.D.vertex_mask & (np.abs(xv - 0.5) < 1e-12)
    lb = D.dloc.getArray()
    lb[:] = 0.0
    lb[D.D.vdof[line, 0]] = 1.0
    D.D.to_global(D.dloc, D.lb, add=False)
    D.lb.copy(D.x)
    D._local(D.x)
    P.set_load(0.0)
    P.solve()
    D.solve()
    H, h = 0.1, 1.0 / 40
    ref = H * discrete_crack_energy_1d(model, h, ELL, half_length=0.5)
    got = D.fracture_energy()
    report(f"{model}: crack energy {got:.6e}, discrete 1D reference {ref:.6e}, Gc H "
           f"{GC * H:.6e}")
    assert GC * H * (1 - 1e-9) <= got <= ref * (1 + 1e-9)
    # the 2D minimiser is not x-only on this mesh (alternating diagonals), but close to it
    assert got >= GC * H + 0.3 * (ref - GC * H)


def test_a_bounded_solve_that_fails_names_its_reason():
    """TAO stopped after one iteration: a SolverError naming TAO's reason (the name of that
    enum changed between petsc4py versions; a failure must still read clearly)."""
    from pfpetsc.solvers.petsc_opts import SolverError
    P, D, _ = bar_problem("AT1", "bounds", "spectral", comm=PETSc.COMM_SELF)
    D.solver.tao.setMaximumIterations(1)
    D.solver.tao.setTolerances(gatol=1e-30, grtol=0.0, gttol=1e-30)
    P.set_load(3 * EPS_C_AT1)
    P.solve()
    with pytest.raises(SolverError, match="damage \\(TAO d_\\) did not converge \\(reason "
                                          "DIVERGED_MAXITS\\)"):
        D.solve()
