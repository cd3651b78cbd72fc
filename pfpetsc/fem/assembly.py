"""Batched assembly over P1 triangles and cohesive cells into PETSc Mat/Vec.

Everything per cell is precomputed once (areas, strain operators, normals, dof maps);
an assembly is a few numpy array operations, one `Mat.setValuesLocalRCV` call per cell
kind, and one `np.bincount` per residual. No Python loop over cells or points.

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

ADD = PETSc.InsertMode.ADD_VALUES
INT = PETSc.IntType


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


def strain_operator(dN: np.ndarray) -> np.ndarray:
    """(n, 3, 6) Voigt B: [exx, eyy, gxy] = B @ [u0x, u0y, u1x, u1y, u2x, u2y]."""
    B = np.zeros((len(dN), 3, 6))
    B[:, 0, 0::2] = dN[:, :, 0]
    B[:, 1, 1::2] = dN[:, :, 1]
    B[:, 2, 0::2] = dN[:, :, 1]
    B[:, 2, 1::2] = dN[:, :, 0]
    return B


def mean_square_linear(f: np.ndarray) -> np.ndarray:
    """Exact mean over a triangle of f^2 for f linear with vertex values f (n, 3)."""
    return (np.einsum("ni,ni->n", f, f) + f[:, 0] * f[:, 1] + f[:, 0] * f[:, 2]
            + f[:, 1] * f[:, 2]) / 6.0


def add_element_matrices(A: PETSc.Mat, dofs: np.ndarray, K: np.ndarray) -> None:
    """One batched call; petsc4py 3.18 divides by the batch size, so skip empty batches."""
    if len(dofs):
        A.setValuesLocalRCV(dofs, dofs, K.reshape(len(dofs), -1), addv=ADD)


class ElementScatter:
    """Adds element matrices into a Mat through a local CSR pattern computed once.

    The element entries are summed per (row, column) with one bincount and handed to
    PETSc row by row (MatSetValuesLocal per row, in C): about half the time of one
    MatSetValuesLocal per element (measured 22 against 40 ms for 64k triangles).
    Entries on negative (constrained) dofs are dropped, as MatSetValuesLocal does.
    """

    def __init__(self, dofs: np.ndarray, nloc: int):
        dofs = np.asarray(dofs, dtype=np.int64)
        n, m = dofs.shape
        rows = np.repeat(dofs, m, axis=1).ravel()
        cols = np.tile(dofs, (1, m)).ravel()
        ok = (rows >= 0) & (cols >= 0)
        # None: every entry is kept (the usual case), so `add` needs no gather
        self.keep = None if ok.all() else np.flatnonzero(ok)
        stride = max(nloc, 1)
        key = rows[ok] * stride + cols[ok]
        uniq, self.inv = np.unique(key, return_inverse=True)
        self.nnz = len(uniq)
        r = uniq // stride
        self.cols = (uniq % stride).astype(INT)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=nloc))]).astype(INT)
        self.shape = (n, m * m)

    def add(self, A: PETSc.Mat, K: np.ndarray) -> None:
        if self.nnz == 0:
            return
        w = K.reshape(self.shape).ravel()
        v = np.bincount(self.inv, weights=w if self.keep is None else w[self.keep],
                        minlength=self.nnz)
        A.setValuesLocalCSR(self.indptr, self.cols, v, addv=ADD)


def scatter_add(nloc: int, dofs: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.bincount(dofs.ravel(), weights=values.ravel(), minlength=nloc)


class BulkOperator:
    """Plane-strain bimaterial elasticity with a degraded positive energy on P1 triangles.

    lam, mu per triangle (materials); the degradation g(d) = (1-d)^2 + k is integrated
    exactly over each triangle for linear d (strain is constant on a P1 triangle), which
    makes the u-residual the exact derivative of the discrete energy used by the damage
    problem.
    """

    def __init__(self, lm, space_u, lam: np.ndarray, mu: np.ndarray, split: str, k: float,
                 space_d=None):
        el._check_split(split)
        self.split = split
        self.k = float(k)
        self.lam = np.asarray(lam, float)
        self.mu = np.asarray(mu, float)
        self.area, self.dN = p1_gradients(lm.coords[lm.tri])
        self.B = strain_operator(self.dN)
        self.Bt = np.ascontiguousarray(self.B.transpose(0, 2, 1))
        self.dofs = space_u.cell_dofs(lm.tri).astype(INT)
        self.nloc = space_u.nlocal_dofs
        self.scatter = ElementScatter(self.dofs, self.nloc)
        # Damage values per triangle vertex; cells of non-cracking materials keep d = 0.
        self.ddofs = None
        self.cracking = np.zeros(len(self.area), dtype=bool)
        if space_d is not None:
            self.ddofs = space_d.vdof[lm.tri][:, :, 0]  # -1 where no damage dofs
            # a material that cannot crack is never degraded (not even by k)
            self.cracking = np.all(self.ddofs >= 0, axis=1) & np.isin(
                lm.tri_material, [i for i, m in enumerate(lm.materials) if m in space_d.materials])

    def strains(self, u: np.ndarray) -> np.ndarray:
        return np.einsum("nij,nj->ni", self.B, u[self.dofs])

    def vertex_damage(self, d: np.ndarray | None) -> np.ndarray:
        if d is None or self.ddofs is None:
            return np.zeros((len(self.area), 3))
        return np.where(self.ddofs >= 0, d[np.maximum(self.ddofs, 0)], 0.0)

    def degradation(self, d: np.ndarray | None) -> np.ndarray:
        """Mean of g(d) = (1-d)^2 + k over each triangle; 1 where the material cannot crack."""
        g = np.ones(len(self.area))
        c = self.cracking
        if np.any(c):
            g[c] = mean_square_linear(1.0 - self.vertex_damage(d)[c]) + self.k
        return g

    def response(self, u, d):
        eps = self.strains(u)
        return eps, el.bulk_response(eps, self.lam, self.mu, self.degradation(d), self.split)

    def residual(self, u: np.ndarray, d: np.ndarray | None) -> np.ndarray:
        _, (sig, _, _, _) = self.response(u, d)
        r = np.einsum("nji,nj->ni", self.B, sig) * self.area[:, None]
        return scatter_add(self.nloc, self.dofs, r)

    def add_jacobian(self, A: PETSc.Mat, u: np.ndarray, d: np.ndarray | None) -> None:
        _, (_, C, _, _) = self.response(u, d)
        K = np.matmul(np.matmul(self.Bt, C), self.B) * self.area[:, None, None]
        self.scatter.add(A, K)

    def psi_plus(self, u: np.ndarray) -> np.ndarray:
        return el.psi_plus(self.strains(u), self.lam, self.mu, self.split)

    def energies(self, u, d):
        """Elastic energy sum over local cells: integral of g psi+ + psi-."""
        eps, (_, _, pp, pm) = self.response(u, d)
        return float(np.sum(self.area * (self.degradation(d) * pp + pm)))


class CohesiveOperator:
    """Cohesive cells [a, b, a', b'] with the PF-CZM law at the two nodal points.

    Point j of a cell sits at vertex pair j (0: a/a', 1: b/b'), weight |ab|/2. The gap is
    u(pair's positive copy) - u(negative vertex); n = (t_y, -t_x)/|t| points from the
    negative (matrix) to the positive (fiber) side, the tangent is t/|t|.
    """

    def __init__(self, lm, space_u, law: InterfaceLaw, space_d=None):
        x = lm.coords[lm.coh]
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
        g = self.jumps(u)
        gn = np.einsum("ni,npi->np", self.normal, g)
        gt = np.einsum("ni,npi->np", self.tangent, g)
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

    def residual(self, u, d, broken, closed=None) -> np.ndarray:
        *_, res = self.response(u, d, broken, closed)
        T = np.stack([res.tn, res.tt], axis=1).reshape(-1, 2, 2)           # (nc, pt, [n, t])
        tg = np.einsum("npk,nki->npi", T, self.R) * self.weight[:, :, None]  # global traction
        r = np.concatenate([-tg, tg], axis=1)                                 # (nc, 4, 2)
        return scatter_add(self.nloc, self.dofs, r)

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
