"""The displacement sub-problem: given damage and interface state, find u (SNES `u_`).

Holds the displacement and damage fields as local arrays (boundary values included), the
interface state per integration point, and the operators; PETSc objects are built once.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..fem.assembly import ISOTROPIC_SPLITS, BulkOperator, CohesiveOperator
from ..fem.constraints import AffineConstraints, by_component
from ..fem.fields import make_spaces
from ..mesh.meshdata import MeshError
from ..physics.elasticity import lame
from ..physics.interface import InterfaceLaw
from ..solvers.newton import NewtonSolver, forcing_term
from ..solvers.petsc_opts import SolverError
from ..solvers.profiling import phase


def material_arrays(lm, materials):
    """lam, mu per local triangle from the scene's materials (name -> MaterialParams)."""
    lam = np.empty(len(lm.tri))
    mu = np.empty(len(lm.tri))
    for i, name in enumerate(lm.materials):
        sel = lm.tri_material == i
        if name not in materials:
            raise MeshError(f"materials.{name}: the mesh has material '{name}' but the scene "
                            f"does not define it (scene materials: {', '.join(materials)})")
        lam[sel], mu[sel] = lame(materials[name].E, materials[name].nu)
    return lam, mu


def interface_law(lm, ip, points: np.ndarray) -> InterfaceLaw:
    """Per-point interface parameters (`ip`: InterfaceParams), about each point's fiber
    centre: the tough side (that half of each fiber's interface) has its toughnesses
    multiplied by tough_factor and its strengths by tough_strength_factor (the paper's
    one-debond perturbation); the weak spot (the arc |polar angle| <= weak_spot_deg about
    each fiber's right pole) has its strengths multiplied by weak_spot_factor."""
    n = len(points)
    tough, strength = np.ones(n), np.ones(n)
    if len(lm.fibers):
        fib = np.repeat(np.clip(lm.coh_fiber, 0, len(lm.fibers) - 1), 2)
        c = np.array([f[:2] for f in lm.fibers])[fib]
        rel = lm.min_image(np.asarray(points, dtype=float).reshape(n, 2) - c)
        if ip.tough_side != "none":
            sel = {"left": rel[:, 0] < 0, "right": rel[:, 0] > 0,
                   "bottom": rel[:, 1] < 0, "top": rel[:, 1] > 0}[ip.tough_side]
            tough[sel] = ip.tough_factor
            strength[sel] = ip.tough_strength_factor
        if ip.weak_spot_deg > 0:
            polar = np.degrees(np.abs(np.arctan2(rel[:, 1], rel[:, 0])))
            # a point meant to lie on the arc's end is not lost to round-off
            strength[polar <= ip.weak_spot_deg * (1 + 1e-12) + 1e-9] *= ip.weak_spot_factor
    GI, GII = ip.G_Ic * tough, ip.G_IIc * tough
    sig, tau = _scaled(ip.sigma_c, strength), _scaled(ip.tau_c, strength)
    law0 = InterfaceLaw(sig, GI, tau, GII)
    return InterfaceLaw(sig, GI, tau, GII,
                        gnc1=np.asarray(law0.gnc0) * ip.gnc1_ratio * np.ones(n),
                        gtc1=np.asarray(law0.gtc0) * ip.gtc1_ratio * np.ones(n))


def _scaled(value: float, factor: np.ndarray):
    """value * factor per point, or the scalar value itself where every factor is 1 (the
    scenes without a strength perturbation keep exactly their scalar strengths)."""
    return value if np.all(factor == 1.0) else value * factor


# free macro strain components of a periodic cell (DisplacementProblem._solve_mixed)
MACRO_RTOL = 1e-8
MACRO_MAX_PASSES = 20
# An intermediate solve's macro passes update the contact set once each; after this many
# without reaching their target the remaining passes iterate it to a fixed point, as an
# exact solve's do (a set that changes between passes can keep Sigma_f from settling)
MACRO_LOOSE_CONTACT_PASSES = 5


class DisplacementProblem:
    def __init__(self, lm, params, sets, loading, comm=None):
        """`sets`: the displacement constraint sets resolved on `lm`
        (fem/constraints.py); `loading`: the macro strain path (problem/loading.py)."""
        self.lm = lm
        self.comm = comm if comm is not None else lm.dm.comm
        self.loading = loading
        self.spaces = make_spaces(lm, params.fracturing(), by_component(sets))
        self.V = self.spaces["displacement"]
        self.D = self.spaces.get("damage")
        xmin, xmax, ymin, ymax = lm.bounds
        self.constraints = AffineConstraints(self.V, sets, (xmax - xmin) * (ymax - ymin))
        lam, mu = material_arrays(lm, params.materials)
        model = params.model
        self.bulk = BulkOperator(lm, self.V, lam, mu, model.split, model.residual_stiffness,
                                 self.D)
        law = interface_law(lm, params.interface, CohesiveOperator.point_coords(lm))
        self.coh = CohesiveOperator(lm, self.V, law, self.D)
        self.breakable = params.interface.breakable
        self.broken = np.zeros((len(lm.coh), 2), dtype=bool)
        # Contact branch per interface point, frozen within a Newton solve and updated by
        # the outer passes of solve_with_failure (active set): Newton then sees a smooth
        # problem; unfrozen, it cycled at the debond of the paper-sized mesh.
        self.closed = np.zeros((len(lm.coh), 2), dtype=bool)
        self.max_contact_passes = 100
        # Energy released by interface points when they break (local part, in N/mm per mm
        # of thickness): their cohesive stored energy G_I + G_II at the moment of failure.
        self.dissipated = 0.0
        self.constrained = self.constraints.dofs
        self.uloc = self.V.local_vec()
        self.u = self.uloc.getArray()  # view: boundary values + solution, local numbering
        self.d = np.zeros(self.D.nlocal_dofs) if self.D is not None else None
        self._rloc = self.V.local_vec()
        self.x = self.V.global_vec()
        self.A = self.V.matrix()
        self.load = 0.0
        # periodic cell: the macro strain components the loading leaves free are unknowns
        # with zero homogenized stress (`_solve_mixed`); their current values
        self.periodic = lm.period is not None
        self.free = ~loading.controlled if self.periodic else np.zeros(3, dtype=bool)
        self.free_strain = np.zeros(3)
        self.macro_passes = 0
        self._tangent_vecs = None
        self._scale = self.V.global_vec()
        # At a frozen state the residual is affine in u where the bulk tangent is g C0 and
        # there is no cohesive cell anywhere (their law is piecewise): F(x - y) = F(x) - J y
        # with J the assembled Jacobian, one MatMult instead of an assembly (newton.py)
        ncoh = self.comm.tompi4py().allreduce(len(lm.coh))
        self.affine = model.split in ISOTROPIC_SPLITS and ncoh == 0
        self.solver = NewtonSolver(comm, self, self.A, prefix="u_",
                                   near_null=self._rigid_modes())
        self.passes = []

    # SNES callbacks -----------------------------------------------------------------------
    def _to_local(self, x):
        self.V.to_local(x, self.uloc)

    def residual(self, x, f):
        self._assemble_forces(x, f, "residual")

    def force_scale(self, x) -> float:
        """2-norm of the summed absolute element forces at x (free dofs): the scale of the
        stopping tests (solvers/newton.py, ATOL_REL)."""
        self._assemble_forces(x, self._scale, "abs_forces")
        return self._scale.norm()

    def _assemble_forces(self, x, f, kind: str) -> None:
        """f = the global assembly at x of the operators' `kind` ("residual": the internal
        forces; "abs_forces": their summed absolute element contributions)."""
        self._to_local(x)
        with phase("assembly-bulk"):
            r = getattr(self.bulk, kind)(self.u, self.d)
        with phase("assembly-cohesive"):
            r += getattr(self.coh, kind)(self.u, self.d, self.broken, self.closed)
        self._rloc.setArray(r)
        f.zeroEntries()
        self.V.dm.localToGlobal(self._rloc, f, addv=PETSc.InsertMode.ADD_VALUES)

    def jacobian(self, x, A):
        self._to_local(x)
        A.zeroEntries()
        with phase("assembly-bulk"):
            self.bulk.add_jacobian(A, self.u, self.d)
        with phase("assembly-cohesive"):
            self.coh.add_jacobian(A, self.u, self.d, self.broken, self.closed)
        A.assemble()

    # loading and solving ----------------------------------------------------------------------
    def set_load(self, load: float) -> None:
        """Boundary values of the macro strain at `load`."""
        self.load = float(load)
        self._apply_macro()

    def macro_strain(self) -> np.ndarray:
        """(eps_xx, eps_yy, gamma_xy) now: the loading's, and on a periodic cell the current
        values of the free components."""
        e = self.loading.macro_strain(self.load)
        return np.where(self.free, self.free_strain, e)

    def _apply_macro(self) -> None:
        eps = self.macro_strain()
        self.bulk.macro[:] = eps
        self.constraints.apply(self.u, eps)

    def solve(self, change: float = 0.0) -> int:
        """u-solve at the current load, damage and interface state (SolverError if it does
        not converge); on a periodic cell with free macro strain components, also those.
        `change` > 0: an intermediate solve of the staggered loop, to the looser tolerances
        of NewtonSolver.solve (and of `_solve_mixed`)."""
        if np.any(self.free):
            return self._solve_mixed(change)
        return self._solve_contact(change)

    def _solve_mixed(self, change: float = 0.0) -> int:
        """Newton on the free macro strain components e_f of a periodic cell, the condensed
        form of the bordered system [K, K_ue; K_eu, K_ee]: each pass solves u at fixed e_f,
        then e_f -= S^-1 Sigma_f with the exact condensed tangent S = dSigma_f/de_f at that
        u (two more solves with the u-tangent). Linear elastic states take one correction;
        the loop ends when Sigma_f <= MACRO_RTOL |Sigma|. An intermediate solve (`change`
        > 0) ends once Sigma_f has also fallen by the forcing term eta of its u-solves
        (newton.FORCING), relative to Sigma_f after its first u-solve: its u only feeds the
        next damage update, as for the u-solves themselves. A relative reduction, for the
        reason given at newton.FORCING."""
        its = self._solve_contact(change)
        free = np.flatnonzero(self.free)
        eta = forcing_term(self.solver.forcing, change)
        sf0 = None
        for k in range(MACRO_MAX_PASSES):
            s = self.homogenized_stress()
            sf = float(np.linalg.norm(s[free]))
            sf0 = sf if sf0 is None else sf0
            if sf <= max(MACRO_RTOL * float(np.linalg.norm(s)), eta * sf0):
                return its
            self.macro_passes += 1
            S = self._condensed_tangent()[np.ix_(free, free)]
            self.free_strain[free] -= np.linalg.solve(S, s[free])
            self._apply_macro()
            its += self._solve_contact(change, fixed_point=k >= MACRO_LOOSE_CONTACT_PASSES)
        raise SolverError("macro strain (free components of a periodic cell)", "max passes",
                          f"{MACRO_MAX_PASSES} passes, homogenized stress on the free "
                          f"components {self.homogenized_stress()[free]}")

    def _condensed_tangent(self) -> np.ndarray:
        """(3, 3) dSigma/de along the equilibrium path: (t + dSigma/du du/de) / area with
        K du/de = -f (f, t: BulkOperator.macro_sensitivity at the current u)."""
        f, t = self.bulk.macro_sensitivity(self.u, self.d)
        mc = self.comm.tompi4py()
        t = mc.allreduce(t)
        if self._tangent_vecs is None:      # built once, on the first free-strain pass
            self._tangent_vecs = (self.V.local_vec(), self.V.global_vec(), self.V.global_vec())
        du, b, y = self._tangent_vecs
        out = np.zeros((3, 3))
        for k in np.flatnonzero(self.free):
            self._rloc.setArray(f[:, k])
            b.zeroEntries()
            self.V.dm.localToGlobal(self._rloc, b, addv=PETSc.InsertMode.ADD_VALUES)
            b.scale(-1.0)
            self.solver.tangent_solve(self.x, b, y)
            du.zeroEntries()
            self.V.to_local(y, du)
            rate = mc.allreduce(self.bulk.stress_integral_rate(self.u, self.d, du.getArray()))
            out[:, k] = t[:, k] + rate
        return out / self.constraints.area

    def homogenized_stress(self) -> np.ndarray:
        """(sxx, syy, sxy) of a periodic cell: the volume average of the stress (equal to
        the quantity conjugate to the macro strain at equilibrium)."""
        part = self.bulk.stress_integral(self.u, self.d)
        return self.comm.tompi4py().allreduce(part) / self.constraints.area

    def _solve_contact(self, change: float = 0.0, fixed_point: bool = False) -> int:
        """u-solve iterating the contact active set to a fixed point; an intermediate solve
        (`change` > 0, unless `fixed_point`) solves once and leaves the set its gaps give
        for the next solve: like its u, the set is only input to the next damage update,
        and each pass is a whole Newton solve (measured on rve-tension: 839 -> 500
        u-solves, docs/solvers.md). The exact solve after the last damage update iterates
        to the fixed point."""
        its = 0
        mc = self.comm.tompi4py()
        # -u_forcing 0: exact
        once = not fixed_point and forcing_term(self.solver.forcing, change) > 0.0
        for _ in range(self.max_contact_passes):
            with phase("u-solve"):
                its += self.solver.solve(self.x, change)
            self._to_local(self.x)
            gn, _ = self.coh.gaps(self.u)
            closed = gn < 0.0
            changed = mc.allreduce(int(np.count_nonzero(closed != self.closed)))
            self.closed = closed
            if changed == 0 or once:
                return its
        raise SolverError("contact active set", "max passes",
                          f"{self.max_contact_passes} passes without a fixed point")

    def criterion(self) -> np.ndarray:
        gn, gt = self.coh.gaps(self.u)
        db = self.coh.dbar(self.d)
        return self.coh.law.criterion(gn.ravel(), gt.ravel(), db.ravel()).reshape(gn.shape)

    def update_interface(self) -> int:
        """Break every intact point whose criterion is reached; global count of new breaks."""
        with phase("interface-update"):
            return self._update_interface()

    def _update_interface(self) -> int:
        if not self.breakable or len(self.broken) == 0:
            return self.comm.tompi4py().allreduce(0)
        return self.break_points((~self.broken) & (self.criterion() >= 1.0))

    def break_points(self, new: np.ndarray) -> int:
        """Break the local points `new` (nc, 2), booking the energy they release; the
        global count (collective)."""
        new = new & ~self.broken
        if np.any(new):
            *_, res = self.coh.response(self.u, self.d, self.broken, self.closed)
            e = (res.GI + res.GII).reshape(new.shape) * self.coh.weight
            self.dissipated += float(e[new].sum())
        self.broken |= new
        return self.comm.tompi4py().allreduce(int(new.sum()))

    def solve_with_failure(self, max_passes: int = 10000) -> list:
        """Solve, break, re-solve at the same load until no new point breaks.

        Returns the number of points broken in each pass (unstable debond growth happens
        here, inside one load step)."""
        passes = []
        self.solve()
        while len(passes) < max_passes:
            nb = self.update_interface()
            if nb == 0:
                break
            passes.append(nb)
            self.solve()
        self.passes = passes
        return passes

    # results ------------------------------------------------------------------------------
    def average_stress(self) -> np.ndarray:
        """(sxx, syy, sxy): the average stress conjugate to the macro strain, from the
        reactions at the constrained dofs (zero on the components the loading leaves free);
        on a periodic cell the volume average (free components: zero to MACRO_RTOL)."""
        if self.periodic:
            return self.homogenized_stress()
        part = self.constraints.conjugate(self.internal_forces())
        return self.loading.conjugate_stress(self.comm.tompi4py().allreduce(part))

    def average_stresses(self) -> tuple[float, float]:
        """(sigma_x, sigma_y) of `average_stress`."""
        s = self.average_stress()
        return float(s[0]), float(s[1])

    def internal_forces(self) -> np.ndarray:
        """Local internal force vector (every local dof, constrained ones included)."""
        return self.bulk.residual(self.u, self.d) + self.coh.residual(self.u, self.d, self.broken,
                                                                      self.closed)

    def boundary_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(reactions, displacements) at the local constrained dofs; local reactions hold
        each local cell once, so sum over ranks of reaction * displacement increments is
        the external work increment. A periodic cell: (this rank's stress integral, the
        macro strain), whose product is the work area Sigma : de."""
        if self.periodic:
            return self.bulk.stress_integral(self.u, self.d), self.macro_strain()
        c = self.constrained
        return self.internal_forces()[c], self.u[c].copy()

    def broken_fraction(self) -> float:
        mc = self.comm.tompi4py()
        tot = mc.allreduce(self.broken.size)
        return mc.allreduce(int(self.broken.sum())) / tot if tot else 0.0

    def _rigid_modes(self):
        """Near-null space for GAMG: two translations and the in-plane rotation, on the
        free dofs (constrained dofs are not in the global vector).

        The rotation is kept on a periodic cell too: it is no mode of the periodic problem,
        but AMG builds its coarse spaces from the near-null space restricted to small
        aggregates, where the rotation is as good a near-kernel as anywhere (only the
        aggregates on the seam see its jump). Without it GAMG needed 135 instead of 101 CG
        iterations on the intact 50-fiber RVE and 262 instead of 134 with a crack through
        the cell (scripts/bench/iterations.py, 1 rank, 2026-12-17)."""
        vecs = []
        x = self.lm.coords
        for mode in range(3):
            loc = self.V.local_vec()
            a = loc.getArray()
            m = self.V.vertex_mask
            vd = self.V.vdof[m]
            if mode == 0:
                a[vd[:, 0]] = 1.0
            elif mode == 1:
                a[vd[:, 1]] = 1.0
            else:
                a[vd[:, 0]] = -x[m, 1]
                a[vd[:, 1]] = x[m, 0]
            gv = self.V.global_vec()
            self.V.dm.localToGlobal(loc, gv, addv=PETSc.InsertMode.INSERT_VALUES)
            vecs.append(gv)
        # Orthonormalise (MatNullSpace requires it).
        out = []
        for v in vecs:
            for w in out:
                v.axpy(-v.dot(w), w)
            nrm = v.norm()
            if nrm > 0:
                v.scale(1.0 / nrm)
                out.append(v)
        return PETSc.NullSpace().create(vectors=out, comm=self.comm)
