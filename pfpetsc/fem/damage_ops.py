"""P1 operators of the phase-field (damage) problem on the triangles that can crack.

Energy (per unit thickness), with psi+ constant per triangle (P1 strains) and d linear:
  E(d) = sum_T [ psi+_T int_T g(d) + Gc/c_w int_T (w(d)/l + l |grad d|^2) ]
  AT2: w = d^2, c_w = 2;  AT1: w = d, c_w = 8/3;  g(d) = (1-d)^2 + k.
All integrals are exact for P1 (consistent mass), so gradient and Hessian below are the
exact derivatives of the discrete energy. No Python loop over cells.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from .assembly import p1_gradients, scatter_add
from . import scatter as scatter_mod
from .scatter import INT, ElementScatter

_MASS = (np.ones((3, 3)) + np.eye(3)) / 12.0  # int N_i N_j / area


class DamageOperator:
    def __init__(self, lm, space_d, cells: np.ndarray, Gc: np.ndarray, ell: np.ndarray,
                 model: str = "AT2"):
        """cells: indices of the local triangles that can crack; Gc, ell per such cell."""
        self.cells = np.asarray(cells, dtype=np.int64)
        self.model = model
        x = lm.cell_coords(lm.tri[self.cells])
        self.area, dN = p1_gradients(x)
        self.Kg = np.einsum("nia,nja->nij", dN, dN) * self.area[:, None, None]  # int grad.grad
        self.Mrow = self.area / 3.0                                                 # int N_i
        self.dofs = space_d.cell_dofs(lm.tri[self.cells]).astype(INT)
        self.nloc = space_d.nlocal_dofs
        self.scatter = ElementScatter(self.dofs, self.nloc)
        self.Gc = np.asarray(Gc, float)
        self.ell = np.asarray(ell, float)
        if model == "AT2":
            self.cw, self.w_lin = 2.0, False
        elif model == "AT1":
            self.cw, self.w_lin = 8.0 / 3.0, True
        else:
            raise ValueError(f"model.damage = {model!r}: must be AT2 or AT1")

    @property
    def M(self) -> np.ndarray:
        """(n, 3, 3) int N_i N_j per cell; the kernels use area x _MASS instead (72 bytes
        per cell less)."""
        return self.area[:, None, None] * _MASS

    def _mass(self, v: np.ndarray) -> np.ndarray:
        """(n, 3) int N_i N_j v_j per cell."""
        return (v @ _MASS) * self.area[:, None]

    def _coef(self):
        """Per-cell coefficients: mass (from w), gradient, constant source."""
        gl = self.Gc / self.cw
        grad = 2.0 * gl * self.ell          # d/dd of gl*l*|grad d|^2 -> 2 gl l grad d
        if self.w_lin:
            return np.zeros_like(gl), grad, gl / self.ell
        return 2.0 * gl / self.ell, grad, np.zeros_like(gl)

    def energy(self, d: np.ndarray, psi: np.ndarray, k: float) -> tuple[float, float]:
        """(degraded positive elastic energy, fracture energy) of the local cells."""
        de = d[self.dofs]
        one = 1.0 - de
        gint = (np.einsum("ni,ni->n", one @ _MASS, one) + k) * self.area
        el = float(np.sum(psi * gint))
        gl = self.Gc / self.cw
        if self.w_lin:
            wint = np.einsum("ni,n->n", de, self.Mrow)
        else:
            wint = np.einsum("ni,ni->n", de @ _MASS, de) * self.area
        grad2 = np.einsum("ni,nij,nj->n", de, self.Kg, de)
        frac = float(np.sum(gl * (wint / self.ell + self.ell * grad2)))
        return el, frac

    def gradient(self, d: np.ndarray, psi: np.ndarray) -> np.ndarray:
        de = d[self.dofs]
        cm, cg, c0 = self._coef()
        grad = (-2.0 * psi[:, None] * self._mass(1.0 - de)
             + cm[:, None] * self._mass(de)
             + cg[:, None] * np.einsum("nij,nj->ni", self.Kg, de)
             + c0[:, None] * self.Mrow[:, None])
        return scatter_add(self.nloc, self.dofs, grad)

    def degradation_gradient(self, d: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """The gradient of sum_T psi_T int_T g(d) (local dofs)."""
        de = d[self.dofs]
        return scatter_add(self.nloc, self.dofs,
                           -2.0 * psi[:, None] * self._mass(1.0 - de))

    def add_hessian(self, A: PETSc.Mat, psi: np.ndarray) -> None:
        cm, cg, _ = self._coef()
        if self.scatter.ncells <= scatter_mod.WEIGHTED_CELLS:
            # two fixed terms, int grad N_i . grad N_j and int N_i N_j, weighted by cg
            # and 2 psi + cm: their values live in the product, built once
            self.scatter.add_weighted(A, lambda: (self.Kg, self.M), (cg, 2.0 * psi + cm),
                                      key=self)
            return
        hess = self.Kg * cg[:, None, None]
        hess += ((2.0 * psi + cm) * self.area)[:, None, None] * _MASS
        self.scatter.add(A, hess)

    def rhs_history(self, psi: np.ndarray) -> np.ndarray:
        """Right-hand side of the linear AT2 equation: the gradient at d = 0, negated:
        per cell (2 psi - c0) int N_i, with int N_i = area / 3 (the mass's row sums)."""
        _, _, c0 = self._coef()
        return scatter_add(self.nloc, self.dofs,
                           np.repeat((2.0 * psi - c0) * self.Mrow, 3))
