"""Batched assembly over P1 triangles and cohesive cells into PETSc Mat/Vec.

Everything per cell is precomputed once (areas, strain operators, normals, dof maps);
an assembly is a few numpy array operations, one bincount and one ElementScatter write
(bulk, scatter.py) or `Mat.setValuesLocalRCV` (cohesive) call per matrix, and one `np.bincount` per
residual. No Python loop over cells or points.

Interface integration: nodal (2-point Newton–Cotes/Lobatto) rule on each cohesive cell,
the usual choice for stiff interface elements: the traction at a node depends only on
the gap at that node, so a stiff, intact interface shows no spurious traction
oscillations (a Gauss rule couples neighbouring nodes and oscillates).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..physics import elasticity as el
from ..physics.interface import InterfaceLaw
from .scatter import INT, ElementScatter, add_element_matrices
from . import scatter as scatter_mod


def p1_gradients(x: np.ndarray):
    """(n, 3, 2) vertex coordinates of CCW triangles -> area (n,), dN (n, 3, 2)."""
    x0, x1, x2 = x[:, 0], x[:, 1], x[:, 2]
    det = (x1[:, 0] - x0[:, 0]) * (x2[:, 1] - x0[:, 1]) - (x2[:, 0] - x0[:, 0]) * (x1[:, 1] - x0[:, 1])
    dN = np.empty((len(x), 3, 2))
    dN[:, 0, 0] = x1[:, 1] - x2[:, 1]
    dN[:, 1, 0] = x2[:, 1] - x0[:, 1]
    dN[:, 2, 0] = x0[:, 1] - x1[:, 1]
    dN[:, 0, 1] = x2[:, 0] - x1[:, 0]
    dN[:, 1, 1] = x0[:, 0] - x2[:, 0]
    dN[:, 2, 1] = x1[:, 0] - x0[:, 0]
    dN /= det[:, None, None]
    return 0.5 * det, dN


def mean_square_linear(f: np.ndarray, axis: int = 1) -> np.ndarray:
    """Exact mean over a triangle of f^2 for f linear with vertex values f (the 3 vertices
    along `axis`): (sum f_i^2 + (sum f_i)^2) / 12. Component rows (axis 0, shape (3, n))
    are the fast layout: a quarter of the time of (n, 3) at 65k cells."""
    s = np.sum(f, axis=axis)
    return (np.sum(f * f, axis=axis) + s * s) / 12.0


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Whether two optional arrays (the damage of a kernel cache) are both None or equal."""
    return a is None if b is None else a is not None and np.array_equal(a, b)


def scatter_add(nloc: int, dofs: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.bincount(dofs.ravel(), weights=values.ravel(), minlength=nloc)


def _seam_strains(shift: np.ndarray, dN: np.ndarray):
    """(cells, E): the cells with a lattice shift at some corner and, per such cell, the
    (3, 3) map from the macro strain to its strain: corner a moves by H a_c with
    H = [[eps_xx, 0], [gamma_xy, eps_yy]] (BulkOperator)."""
    seam = np.flatnonzero(np.any(shift != 0.0, axis=(1, 2)))
    sx, sy = shift[seam, :, 0], shift[seam, :, 1]
    gx, gy = dN[seam, :, 0], dN[seam, :, 1]
    E = np.zeros((len(seam), 3, 3))
    E[:, 0, 0] = np.sum(gx * sx, axis=1)              # u_x = eps_xx a_x
    E[:, 1, 1] = np.sum(gy * sy, axis=1)              # u_y = gamma a_x + eps_yy a_y
    E[:, 1, 2] = np.sum(gy * sx, axis=1)
    E[:, 2, 0] = np.sum(gy * sx, axis=1)
    E[:, 2, 1] = np.sum(gx * sy, axis=1)
    E[:, 2, 2] = np.sum(gx * sx, axis=1)
    return seam, E


# splits whose tangent is g(d) C0 (isotropic degradation of the whole stiffness)
ISOTROPIC_SPLITS = ("none", "hybrid")
_CELL_BLOCK = 1 << 15      # cells per block of the element-matrix kernel


class BulkOperator:
    """Plane-strain bimaterial elasticity with a degraded positive energy on P1 triangles.

    lam, mu per triangle (materials); the degradation g(d) = (1-d)^2 + k is integrated
    exactly over each triangle for linear d (strain is constant on a P1 triangle), which
    makes the u-residual the exact derivative of the discrete energy used by the damage
    problem.

    On a periodic cell (mesh/periodic.py) the macro strain eps = (eps_xx, eps_yy, gamma_xy)
    is the displacement gradient H = [[eps_xx, 0], [gamma_xy, eps_yy]] (H_xy = 0 removes the
    rigid rotation; its symmetric part is the strain), and a cell that reaches a vertex
    across the seam by the lattice vector a adds H a to that corner's displacement: a
    constant strain E_e eps on the seam cells only (`macro`, set by the problem).

    Per-cell arrays are component-major ((3, n) shape-function gradients, (6, n) dofs),
    so every operation below works on whole contiguous rows: B is never formed (it is
    mostly zeros), and B^T C B is written out entry by entry over the cells (less than
    half the time of a batched matmul: docs/bench/code_decisions.md).
    """

    def __init__(self, lm, space_u, lam: np.ndarray, mu: np.ndarray, split: str, k: float,
                 space_d=None):
        el._check_split(split)
        self.split = split
        self.k = float(k)
        self.lam = np.asarray(lam, float)
        self.mu = np.asarray(mu, float)
        x = lm.cell_coords(lm.tri)
        self.area, dN = p1_gradients(x)
        self.macro = np.zeros(3)
        self.seam, self.E_seam = _seam_strains(x - lm.coords[lm.tri], dN)
        self.gx = np.ascontiguousarray(dN[:, :, 0].T)     # (3, n) dN_a/dx
        self.gy = np.ascontiguousarray(dN[:, :, 1].T)
        # (6, n): [u0x, u0y, u1x, ...] per cell, component-major; `dofs` is its (n, 6) view
        self.dofsT = np.ascontiguousarray(space_u.cell_dofs(lm.tri).T, dtype=INT)
        self.nloc = space_u.nlocal_dofs
        self.scatter = ElementScatter(self.dofs, self.nloc, symmetric=True)
        # Damage values per triangle vertex; cells of non-cracking materials keep d = 0.
        self.ddofs = None
        self.cracking = np.zeros(len(self.area), dtype=bool)
        if space_d is not None:
            self.ddofs = space_d.vdof[lm.tri][:, :, 0]  # -1 where no damage dofs
            # a material that cannot crack is never degraded (not even by k)
            self.cracking = np.all(self.ddofs >= 0, axis=1) & np.isin(
                lm.tri_material, [i for i, m in enumerate(lm.materials) if m in space_d.materials])
        self._last = None  # (u, d, macro, stress, tangent) of the last residual/Jacobian
        self._K0 = None    # undegraded element matrices (isotropic splits), on first use
        self._g = None     # (d, g(d)) of the last degradation
        self._crack_cells = None   # (cells, (3, n) damage dofs) of the cracking cells

    @property
    def dofs(self) -> np.ndarray:
        """(n, 6) local dofs per cell (a view of `dofsT`)."""
        return self.dofsT.T

    def strains(self, u: np.ndarray) -> np.ndarray:
        """(n, 3) [exx, eyy, gxy] per cell (a view of a component-major array), the seam
        cells' macro strain part included."""
        eps = self._dof_strains(u)
        if len(self.seam) and np.any(self.macro):
            eps[:, self.seam] += np.einsum("nij,j->in", self.E_seam, self.macro)
        return eps.T

    def _dof_strains(self, u: np.ndarray) -> np.ndarray:
        """(3, n) strains of the vertex values alone."""
        ue = u[self.dofsT]                         # (6, n)
        ux, uy = ue[0::2], ue[1::2]
        eps = np.empty((3, len(self.area)))
        np.einsum("an,an->n", self.gx, ux, out=eps[0])
        np.einsum("an,an->n", self.gy, uy, out=eps[1])
        eps[2] = np.einsum("an,an->n", self.gy, ux) + np.einsum("an,an->n", self.gx, uy)
        return eps

    def degradation(self, d: np.ndarray | None) -> np.ndarray:
        """Mean of g(d) = (1-d)^2 + k over each triangle; 1 where the material cannot crack
        (read-only). The last one is kept: the damage is fixed through a u-solve, whose
        residuals and Jacobians all need it (comparing d costs a hundredth of computing g)."""
        last = self._g
        if last is not None and _same(last[0], d):
            return last[1]
        g = np.ones(len(self.area))
        if self._crack_cells is None:
            c = np.flatnonzero(self.cracking)
            self._crack_cells = (c, np.ascontiguousarray(self.ddofs[c].T)) if len(c) else ()
        if self._crack_cells:
            c, dd = self._crack_cells      # dd: (3, n) damage dofs, component rows
            g[c] = mean_square_linear(1.0 - d[dd], axis=0) + self.k
        g.setflags(write=False)
        self._g = (None if d is None else d.copy(), g)
        return g

    def response(self, u, d, energies: bool = True):
        eps = self.strains(u)
        return eps, el.bulk_response(eps, self.lam, self.mu, self.degradation(d), self.split,
                                     energies=energies)

    def _stress_tangent(self, u, d):
        """(sigma, C) at (u, d). SNES evaluates the Jacobian at the point of the residual
        it just computed, so the last pair is kept: the kernel then runs once per Newton
        step (the comparison costs a hundredth of the kernel)."""
        last = self._last
        if (last is not None and np.array_equal(last[0], u) and np.array_equal(last[2], self.macro)
                and _same(last[1], d)):
            return last[3], last[4]
        _, (sig, C, _, _) = self.response(u, d, energies=False)
        self._last = (u.copy(), None if d is None else d.copy(), self.macro.copy(), sig, C)
        return sig, C

    def _element_forces(self, u, d) -> np.ndarray:
        """(6, n) element internal forces, component-major."""
        sig, _ = self._stress_tangent(u, d)
        return self._forces_of(sig.T)

    def _forces_of(self, s: np.ndarray, cells=slice(None)) -> np.ndarray:
        """(6, n) element forces area B^T s of per-cell stresses s (3, n)."""
        gx, gy = self.gx[:, cells], self.gy[:, cells]
        # the area on the stresses (3 rows), not kept on the gradients (48 bytes per cell)
        sa = s * self.area[cells]
        r = np.empty((6, s.shape[1]))
        r[0::2] = gx * sa[0] + gy * sa[2]
        r[1::2] = gy * sa[1] + gx * sa[2]
        return r

    # the macro strain of a periodic cell ----------------------------------------------------
    def stress_integral(self, u, d) -> np.ndarray:
        """(3,) this rank's integral of the stress over its cells (volume average times
        area: the homogenized stress of a periodic cell)."""
        sig, _ = self._stress_tangent(u, d)
        return self.area @ sig

    def macro_sensitivity(self, u, d):
        """(f, t): f (nloc, 3) the derivative of the local residual with respect to each
        macro strain component, and t (3, 3) that of the stress integral, at fixed vertex
        values (the seam cells' constant strains E_e)."""
        f = np.zeros((self.nloc, 3))
        t = np.zeros((3, 3))
        if not len(self.seam):
            return f, t
        _, C = self._stress_tangent(u, d)
        CE = np.einsum("nij,njk->nik", C[self.seam], self.E_seam)        # (ns, 3, 3)
        dofs = self.dofsT[:, self.seam].ravel()
        for k in range(3):
            r = self._forces_of(CE[:, :, k].T, self.seam)
            f[:, k] = np.bincount(dofs, weights=r.ravel(), minlength=self.nloc)
        t = np.einsum("n,nik->ik", self.area[self.seam], CE)
        return f, t

    def stress_integral_rate(self, u, d, du: np.ndarray) -> np.ndarray:
        """(3,) derivative of the stress integral in the direction du of the vertex values."""
        _, C = self._stress_tangent(u, d)
        return np.einsum("n,nij,jn->i", self.area, C, self._dof_strains(du))

    def residual(self, u: np.ndarray, d: np.ndarray | None) -> np.ndarray:
        r = self._element_forces(u, d)
        return np.bincount(self.dofsT.ravel(), weights=r.ravel(), minlength=self.nloc)

    def abs_forces(self, u: np.ndarray, d: np.ndarray | None) -> np.ndarray:
        """Per local dof, the sum of the absolute element contributions to the residual:
        the force scale the residual's round-off is relative to."""
        r = np.abs(self._element_forces(u, d))
        return np.bincount(self.dofsT.ravel(), weights=r.ravel(), minlength=self.nloc)

    def element_matrices(self, C: np.ndarray) -> np.ndarray:
        """Upper triangles of area B^T C B, (21, n) in np.triu_indices(6) order."""
        K = np.empty((21, len(self.area)))
        for cells in self._blocks():
            K[:, cells] = self._element_matrices_of(C, cells)
        return K

    def _blocks(self):
        n = len(self.area)
        return (slice(s, min(n, s + _CELL_BLOCK)) for s in range(0, n, _CELL_BLOCK))

    def _element_matrices_of(self, C: np.ndarray, cells: slice) -> np.ndarray:
        """(21, m) upper triangles of the cells of a block: the (3, 6, m) products C B of a
        whole RVE would be 144 bytes per cell at the Jacobian's peak (docs/rve.md)."""
        c = C[cells].transpose(1, 2, 0)             # (3, 3, m), symmetric
        gx, gy = self.gx[:, cells], self.gy[:, cells]
        area = self.area[cells]
        gxa, gya = gx * area, gy * area             # per block: not kept per cell
        # CB[i][2b] and CB[i][2b+1]: row i of C times the x and y columns of B_b
        cb = np.empty((3, 6, c.shape[2]))
        for i in range(3):
            cb[i, 0::2] = c[i, 0] * gx + c[i, 2] * gy
            cb[i, 1::2] = c[i, 1] * gy + c[i, 2] * gx
        K = np.empty((21, c.shape[2]))
        row = 0
        for p in range(6):
            a, comp = divmod(p, 2)
            # row p of B^T: x dof (dN_a/dx, 0, dN_a/dy), y dof (0, dN_a/dy, dN_a/dx)
            if comp == 0:
                K[row:row + 6 - p] = gxa[a] * cb[0, p:] + gya[a] * cb[2, p:]
            else:
                K[row:row + 6 - p] = gya[a] * cb[1, p:] + gxa[a] * cb[2, p:]
            row += 6 - p
        return K

    def add_jacobian(self, A: PETSc.Mat, u: np.ndarray, d: np.ndarray | None) -> None:
        if self.split in ISOTROPIC_SPLITS:
            # the tangent is g C0 whatever u is: the element matrices g_e K0_e, with K0
            # computed once (168 bytes per cell) instead of B^T C B every time
            K0, g = self._k0(), self.degradation(d)
            if self.scatter.ncells <= scatter_mod.WEIGHTED_CELLS:
                self.scatter.add_weighted(A, K0, g)
            elif not self.scatter.large:         # else summed by blocks (LARGE_CELLS)
                self.scatter.add(A, K0 * g)
            else:
                self.scatter.add_blocks(A, ((c, K0[:, c] * g[c]) for c in self._blocks()))
            return
        _, C = self._stress_tangent(u, d)
        if not self.scatter.large:
            self.scatter.add(A, self.element_matrices(C))
        else:
            self.scatter.add_blocks(A, ((c, self._element_matrices_of(C, c))
                                        for c in self._blocks()))

    def _k0(self) -> np.ndarray:
        """Upper triangles of the undegraded element stiffness matrices, (21, n)."""
        if self._K0 is None:
            lam, mu = self.lam, self.mu
            C0 = np.zeros((len(self.area), 3, 3))
            C0[:, 0, 0] = C0[:, 1, 1] = lam + 2.0 * mu
            C0[:, 0, 1] = C0[:, 1, 0] = lam
            C0[:, 2, 2] = mu
            self._K0 = self.element_matrices(C0)
        return self._K0

    def driving_energy(self, u: np.ndarray) -> np.ndarray:
        """The energy that drives damage per cell (physics.elasticity.driving_energy)."""
        return el.driving_energy(self.strains(u), self.lam, self.mu, self.split)

    def energies(self, u, d):
        """Elastic energy sum over local cells: integral of g psi+ + psi-."""
        eps, (_, _, pp, pm) = self.response(u, d)
        return float(np.sum(self.area * (self.degradation(d) * pp + pm)))

    def degraded_energy(self, u, d) -> np.ndarray:
        """The energy density g multiplies in the stored energy, per cell (psi+; the
        undamaged energy for the hybrid split)."""
        return self.response(u, d)[1][2]


class CohesiveOperator:
    """Cohesive cells [a, b, a', b'] with the PF-CZM law at the two nodal points.

    Point j of a cell sits at vertex pair j (0: a/a', 1: b/b'), weight |ab|/2. The gap is
    u(pair's positive copy) - u(negative vertex); n = (t_y, -t_x)/|t| points from the
    negative (matrix) to the positive (fiber) side, the tangent is t/|t|.
    """

    def __init__(self, lm, space_u, law: InterfaceLaw, space_d=None):
        x = lm.cell_coords(lm.coh)
        t = x[:, 1] - x[:, 0]
        L = np.linalg.norm(t, axis=1)
        self.length = L
        self.weight = np.repeat(0.5 * L[:, None], 2, axis=1)  # (nc, 2)
        tang = t / np.where(L > 0, L, 1.0)[:, None]
        self.normal = np.stack([tang[:, 1], -tang[:, 0]], axis=1)
        self.tangent = tang
        self.R = np.stack([self.normal, self.tangent], axis=1)  # (nc, 2, 2) rows n, t
        self.points = 0.5 * (x[:, :2] + x[:, 2:])               # (nc, 2, 2) point coords
        self.dofs = space_u.cell_dofs(lm.coh).astype(INT)        # (nc, 8)
        self.nloc = space_u.nlocal_dofs
        self.law = law
        self.ddofs = space_d.vdof[lm.coh][:, :, 0] if space_d is not None else None
        self.ncells = len(L)

    @staticmethod
    def point_coords(lm) -> np.ndarray:
        """(nc*2, 2) coordinates of the integration points, in `response` order."""
        return lm.coords[lm.coh[:, :2]].reshape(-1, 2)

    def jumps(self, u: np.ndarray) -> np.ndarray:
        """(nc, 2, 2) global gap vector at each point."""
        ue = u[self.dofs].reshape(-1, 4, 2)
        return ue[:, 2:] - ue[:, :2]

    def gaps(self, u: np.ndarray):
        jump = self.jumps(u)
        gn = np.einsum("ni,npi->np", self.normal, jump)
        gt = np.einsum("ni,npi->np", self.tangent, jump)
        return gn, gt

    def dbar(self, d: np.ndarray | None) -> np.ndarray:
        if d is None or self.ddofs is None:
            return np.zeros((self.ncells, 2))
        dv = np.where(self.ddofs >= 0, d[np.maximum(self.ddofs, 0)], 0.0)  # (nc, 4)
        return 0.5 * (dv[:, :2] + dv[:, 2:])

    def response(self, u, d, broken, closed=None):
        gn, gt = self.gaps(u)
        db = self.dbar(d)
        res = self.law.response(gn.ravel(), gt.ravel(), db.ravel(), broken.ravel(),
                                None if closed is None else closed.ravel())
        return gn, gt, db, res

    def _element_forces(self, u, d, broken, closed) -> np.ndarray:
        *_, res = self.response(u, d, broken, closed)
        T = np.stack([res.tn, res.tt], axis=1).reshape(-1, 2, 2)           # (nc, pt, [n, t])
        tg = np.einsum("npk,nki->npi", T, self.R) * self.weight[:, :, None]  # global traction
        return np.concatenate([-tg, tg], axis=1)                              # (nc, 4, 2)

    def residual(self, u, d, broken, closed=None) -> np.ndarray:
        return scatter_add(self.nloc, self.dofs, self._element_forces(u, d, broken, closed))

    def abs_forces(self, u, d, broken, closed=None) -> np.ndarray:
        """As BulkOperator.abs_forces."""
        return scatter_add(self.nloc, self.dofs,
                           np.abs(self._element_forces(u, d, broken, closed)))

    def add_jacobian(self, A: PETSc.Mat, u, d, broken, closed=None) -> None:
        *_, res = self.response(u, d, broken, closed)
        D = res.D.reshape(-1, 2, 2, 2)                                       # (nc, pt, 2, 2)
        Kp = np.einsum("nki,npkl,nlj->npij", self.R, D, self.R) * self.weight[:, :, None, None]
        K = np.zeros((self.ncells, 4, 2, 4, 2))
        for p in range(2):  # two points: a tiny fixed loop, not over cells
            neg, pos = p, p + 2
            K[:, neg, :, neg, :] += Kp[:, p]
            K[:, pos, :, pos, :] += Kp[:, p]
            K[:, neg, :, pos, :] -= Kp[:, p]
            K[:, pos, :, neg, :] -= Kp[:, p]
        add_element_matrices(A, self.dofs, K)

    def energy(self, u, d, broken, closed=None) -> float:
        *_, res = self.response(u, d, broken, closed)
        return float(np.sum(res.energy * self.weight.ravel()))
