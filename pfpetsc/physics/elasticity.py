"""Small-strain plane-strain elasticity with phase-field energy splits.

Pure numpy, vectorised over integration points (no PETSc, no per-point loop).

Conventions
-----------
* Strain  ``eps``   (n, 3) = [exx, eyy, gxy] with ENGINEERING shear gxy = 2 exy.
* Stress  ``sigma`` (n, 3) = [sxx, syy, sxy] (tensor components).
* Tangent ``C``     (n, 3, 3), ``C[:, i, j] = d sigma_i / d eps_j`` in the Voigt
  convention above, so ``sigma = C @ eps`` for linear parts and the element
  stiffness is ``B^T C B``.  With engineering shear, ``d psi / d gxy = sxy``.
* Plane strain: eps_zz = 0; the 3D Lame constants are used as they are.
* Energy  psi(eps, d) = g(d) psi_plus(eps) + psi_minus(eps).

Splits (``SPLITS``)
-------------------
none      psi_plus = psi0 = lam/2 tr^2 + mu eps:eps, psi_minus = 0.
spectral  Miehe et al. (2010) on the in-plane principal strains e1 >= e2 (the
          out-of-plane principal strain is 0 and contributes to neither part).
voldev    Amor et al. (2009) with the 3D bulk modulus K = lam + 2 mu / 3 and the
          3D deviator of the plane-strain tensor (dev_zz = -tr/3).  Because
          of that out-of-plane deviator, in-plane equibiaxial compression
          [-a, -a, 0] still has psi_plus = 2/3 mu a^2 > 0 (only the bulk part
          is undegraded).
hybrid    Ambati et al. (2015): the momentum balance is isotropic (g sigma0,
          g C0); psi_plus / psi_minus are the spectral ones (damage driver).
          Ambati's constraint, no damage growth where psi_plus < psi_minus,
          is in `driving_energy`, the energy the damage problem is driven by.

Heaviside convention: H(0) = 0 for the "+" part everywhere (trace and principal
strains), and the "-" part always uses 1 - H, so that the "+" and "-" tangents
sum exactly to the isotropic one.  At a kink (a principal strain or the trace
exactly zero) the returned tangent is therefore the one-sided limit from the
compressive side; at eps = 0 the spectral tangent is C0 whatever g is.

Closed-form principal strains, not a stacked eigensolver: several times faster
(docs/bench/code_decisions.md).
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "SPLITS",
    "lame",
    "degradation",
    "bulk_response",
    "psi_plus",
    "driving_energy",
    "stress_zz",
]

SPLITS = ("none", "spectral", "voldev", "hybrid")

# Relative principal-strain gap under which the divided difference
# (<e1>_+ - <e2>_+)/(e1 - e2) is replaced by its limit H(e).  Any value < 1
# would give the exact result: if e1 - e2 <= tol (|e1| + |e2|) with tol < 1,
# e1 and e2 share their sign (or are both 0), where the ramp is linear and the
# divided difference is exactly 0 or 1.  The mask only has to avoid 0/0.
_REPEATED_TOL = 1e-12


# --------------------------------------------------------------------------
# material helpers
# --------------------------------------------------------------------------
def lame(E, nu):
    """3D Lame constants (lam, mu) from Young's modulus and Poisson's ratio.

    Plane strain uses the 3D constants directly (no plane-stress correction).
    Accepts scalars or arrays (broadcast together).
    """
    E = np.asarray(E, dtype=float)
    nu = np.asarray(nu, dtype=float)
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    return lam, mu


def degradation(d, k):
    """Quadratic degradation g = (1 - d)^2 + k and its first two derivatives.

    ``k`` is the residual stiffness that keeps the fully broken system
    non-singular.  Returns (g, dg/dd, d2g/dd2), broadcast over d and k.
    """
    d = np.asarray(d, dtype=float)
    one_minus = 1.0 - d
    g = one_minus * one_minus + k
    dg = -2.0 * one_minus + np.zeros_like(g)
    ddg = np.full_like(g, 2.0)
    return g, dg, ddg


# --------------------------------------------------------------------------
# internal helpers
# --------------------------------------------------------------------------
def _check_split(split):
    if split not in SPLITS:
        raise ValueError(
            f"unknown energy split {split!r}; allowed splits are {', '.join(SPLITS)}"
        )


def _as_strain(eps):
    eps = np.asarray(eps, dtype=float)
    if eps.ndim != 2 or eps.shape[1] != 3:
        raise ValueError(
            f"eps must have shape (n, 3) = [exx, eyy, gxy], got {eps.shape}"
        )
    return eps


def _as_param(x, n, name):
    """Scalar or per-point (n,) coefficient; anything else is a caller bug."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 0 and x.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {x.shape}")
    return x


def _pos(x):
    return np.maximum(x, 0.0)


def _neg(x):
    return np.minimum(x, 0.0)


def _heaviside(x):
    # strict inequality: H(0) = 0 for the "+" part (see module docstring)
    return (x > 0.0).astype(float)


def _principal(exx, eyy, exy):
    """Closed-form in-plane eigenvalues e1 >= e2 and the trace.

    Also returns a = (exx - eyy)/2 and the radius r of Mohr's circle, which
    give the principal direction (cos 2t, sin 2t) = (a, exy) / r.
    """
    tr = exx + eyy
    m = 0.5 * tr
    a = 0.5 * (exx - eyy)
    r = np.sqrt(a * a + exy * exy)
    return tr, m + r, m - r, a, r


def _set_iso_tangent(C, kL, kI):
    """C = kL m m^T + kI Is, with m = [1, 1, 0], Is = diag(1, 1, 1/2).

    m is the Voigt identity and Is the symmetric 4th-order identity in this
    (tensor-stress / engineering-strain) Voigt convention.
    """
    C[:, 0, 0] = kL + kI
    C[:, 1, 1] = C[:, 0, 0]
    C[:, 0, 1] = kL
    C[:, 1, 0] = kL
    C[:, 2, 2] = 0.5 * kI
    C[:, 0, 2] = 0.0
    C[:, 2, 0] = 0.0
    C[:, 1, 2] = 0.0
    C[:, 2, 1] = 0.0


def _spectral_energies(exx, eyy, exy, lam, mu):
    """(psi_plus, psi_minus) of the spectral split."""
    tr, e1, e2, _, _ = _principal(exx, eyy, exy)
    return _spectral_energies_of(tr, e1, e2, lam, mu)


def _spectral_energies_of(tr, e1, e2, lam, mu):
    tp, tn = _pos(tr), _neg(tr)
    p1, p2, n1, n2 = _pos(e1), _pos(e2), _neg(e1), _neg(e2)
    psi_p = 0.5 * lam * tp * tp + mu * (p1 * p1 + p2 * p2)
    psi_m = 0.5 * lam * tn * tn + mu * (n1 * n1 + n2 * n2)
    return psi_p, psi_m


def _psi0(exx, eyy, exy, lam, mu):
    tr = exx + eyy
    return 0.5 * lam * tr * tr + mu * (exx * exx + eyy * eyy + 2.0 * exy * exy)


def _voldev_parts(exx, eyy, exy, lam, mu):
    """(K, tr, dev_xx, dev_yy, dev_zz) with the 3D bulk modulus and deviator."""
    K = lam + (2.0 / 3.0) * mu
    tr = exx + eyy
    third = tr / 3.0
    return K, tr, exx - third, eyy - third, -third


def _voldev_energies(exx, eyy, exy, lam, mu):
    K, tr, dxx, dyy, dzz = _voldev_parts(exx, eyy, exy, lam, mu)
    tp, tn = _pos(tr), _neg(tr)
    dev2 = dxx * dxx + dyy * dyy + dzz * dzz + 2.0 * exy * exy
    return 0.5 * K * tp * tp + mu * dev2, 0.5 * K * tn * tn


# --------------------------------------------------------------------------
# per-split kernels on one block of points; they fill sigma, C, psi_p, psi_m
# --------------------------------------------------------------------------
def _isotropic_stress(exx, eyy, exy, lam, mu, g, sigma, C):
    tr = exx + eyy
    gl, g2m = g * lam, 2.0 * g * mu
    sigma[:, 0] = gl * tr + g2m * exx
    sigma[:, 1] = gl * tr + g2m * eyy
    sigma[:, 2] = g2m * exy
    _set_iso_tangent(C, gl, g2m)


# The kernels get psi_p = psi_m = None when the caller needs no energies (the residual
# and the Jacobian of the u-problem): that saves about a fifth of the spectral kernel.
def _kernel_none(exx, eyy, exy, lam, mu, g, sigma, C, psi_p, psi_m):
    _isotropic_stress(exx, eyy, exy, lam, mu, g, sigma, C)
    if psi_p is not None:
        psi_p[:] = _psi0(exx, eyy, exy, lam, mu)
        psi_m[:] = 0.0


def _kernel_hybrid(exx, eyy, exy, lam, mu, g, sigma, C, psi_p, psi_m):
    _isotropic_stress(exx, eyy, exy, lam, mu, g, sigma, C)
    if psi_p is not None:
        psi_p[:], psi_m[:] = _spectral_energies(exx, eyy, exy, lam, mu)


def _kernel_spectral(exx, eyy, exy, lam, mu, g, sigma, C, psi_p, psi_m):
    tr, e1, e2, a, r = _principal(exx, eyy, exy)

    # theta = divided difference of the ramp <.>_+ between e1 and e2; for a
    # repeated pair it is replaced by its limit H(e) (exact, see _REPEATED_TOL).
    gap = e1 - e2
    repeated = gap <= _REPEATED_TOL * (np.abs(e1) + np.abs(e2))  # also eps = 0
    H1, H2, Ht = _heaviside(e1), _heaviside(e2), _heaviside(tr)
    theta = np.where(
        repeated,
        _heaviside(e1 + e2),
        (_pos(e1) - _pos(e2)) / np.where(repeated, 1.0, gap),
    )

    # Every 2x2 isotropic tensor function is f(eps) = theta eps + alpha I.
    # Writing eps_+ that way (rather than sum <e_i>_+ n_i x n_i) needs no
    # eigenvectors, so it stays exact when e1 ~ e2 and the directions are
    # ill-defined.  alpha is exactly 0 in the repeated case.
    alpha = _pos(e2) - theta * e2

    # sigma = g sigma_+ + sigma_-  with sigma_- = sigma0 - sigma_+, i.e. every
    # "+" quantity q enters with the weight w(q) = 1 + (g - 1) H(q).  Using
    # 1 - H for the "-" part makes C_+ + C_- = C0 hold exactly.
    gm1 = g - 1.0
    w_th = 1.0 + gm1 * theta
    two_mu = 2.0 * mu
    lam_tr = lam * (tr + gm1 * _pos(tr))
    shift = two_mu * gm1 * alpha
    sigma[:, 0] = lam_tr + two_mu * w_th * exx + shift
    sigma[:, 1] = lam_tr + two_mu * w_th * eyy + shift
    sigma[:, 2] = two_mu * w_th * exy

    # Tangent of the projection (Miehe's closed form for 2x2):
    #   D = sum_i f'(e_i) P_i x P_i + theta (Is - P_1 x P_1 - P_2 x P_2).
    # Weighted: C = lam w_tr m m^T + 2 mu [w_th Is + (w1 - w_th) p1 p1^T
    #                                              + (w2 - w_th) p2 p2^T],
    # p_i = Voigt (tensor components) of n_i x n_i.  In the repeated case
    # w1 = w2 = w_th exactly, so the (arbitrary) eigenvectors drop out; in
    # the mixed-sign case r >= |tr|/2 so the directions are well conditioned.
    has_dir = r > 0.0
    r_safe = np.where(has_dir, r, 1.0)
    c2 = np.where(has_dir, a / r_safe, 1.0)  # cos 2t, t = angle of n_1
    q = 0.5 * exy / r_safe  # (sin 2t)/2 = n_x n_y (0 when r == 0)
    px = 0.5 * (1.0 + c2)  # p1 = [px, py, q], p2 = [py, px, -q]
    py = 0.5 * (1.0 - c2)
    k1 = two_mu * gm1 * (H1 - theta)  # 2 mu (w1 - w_th)
    k2 = two_mu * gm1 * (H2 - theta)
    kL = lam * (1.0 + gm1 * Ht)
    kI = two_mu * w_th
    k12 = k1 + k2
    C[:, 0, 0] = kL + kI + k1 * px * px + k2 * py * py
    C[:, 1, 1] = kL + kI + k1 * py * py + k2 * px * px
    C[:, 2, 2] = 0.5 * kI + k12 * q * q
    C[:, 0, 1] = kL + k12 * px * py
    C[:, 1, 0] = C[:, 0, 1]
    C[:, 0, 2] = (k1 * px - k2 * py) * q
    C[:, 2, 0] = C[:, 0, 2]
    C[:, 1, 2] = (k1 * py - k2 * px) * q
    C[:, 2, 1] = C[:, 1, 2]

    if psi_p is not None:
        psi_p[:], psi_m[:] = _spectral_energies_of(tr, e1, e2, lam, mu)


def _kernel_voldev(exx, eyy, exy, lam, mu, g, sigma, C, psi_p, psi_m):
    K, tr, dxx, dyy, _ = _voldev_parts(exx, eyy, exy, lam, mu)
    K_tr = K * (tr + (g - 1.0) * _pos(tr))  # K (g <tr>_+ + <tr>_-)
    g2m = 2.0 * g * mu
    sigma[:, 0] = K_tr + g2m * dxx
    sigma[:, 1] = K_tr + g2m * dyy
    sigma[:, 2] = g2m * exy
    # K w_tr m m^T + 2 g mu (Is - m m^T / 3): the 3D deviatoric projector
    # restricted to the plane, written in the kL m m^T + kI Is form.
    kL = K * (1.0 + (g - 1.0) * _heaviside(tr)) - g2m / 3.0
    _set_iso_tangent(C, kL, g2m)
    if psi_p is not None:
        psi_p[:], psi_m[:] = _voldev_energies(exx, eyy, exy, lam, mu)


_KERNELS = {
    "none": _kernel_none,
    "spectral": _kernel_spectral,
    "voldev": _kernel_voldev,
    "hybrid": _kernel_hybrid,
}

# Points are processed in blocks of this size so that the ~30 temporaries stay in
# cache; whole-array evaluation was ~2x slower at n = 1e6. This is a loop over blocks,
# not over points.
_BLOCK = 8192


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------
def bulk_response(eps, lam, mu, g, split, energies: bool = True):
    """Stress, consistent tangent and energy parts at n integration points.

    Parameters
    ----------
    eps : (n, 3) array, [exx, eyy, gxy] (engineering shear).
    lam, mu : scalars or (n,) arrays (one value per point: several materials).
    g : scalar or (n,) array, degradation g(d) at the points.
    split : one of SPLITS.
    energies : False skips psi_plus / psi_minus (returned as None).

    Returns
    -------
    sigma : (n, 3), g sigma_+ + sigma_-   (hybrid: g sigma0)
    C : (n, 3, 3), g C_+ + C_-             (hybrid: g C0); symmetric
    psi_plus : (n,), damage-driving energy (undegraded)
    psi_minus : (n,), energy not degraded by g

    sigma and C are stored component-major: ``sigma.T`` (3, n) and
    ``C.transpose(1, 2, 0)`` (3, 3, n) are contiguous. The kernels write whole
    component rows that way, and the element assembly reads them the same way.
    """
    _check_split(split)
    eps = _as_strain(eps)
    n = eps.shape[0]
    params = [_as_param(x, n, name) for x, name in ((lam, "lam"), (mu, "mu"), (g, "g"))]
    kernel = _KERNELS[split]

    sigma = np.empty((3, n)).T
    C = np.empty((3, 3, n)).transpose(2, 0, 1)
    psi_p = np.empty(n) if energies else None
    psi_m = np.empty(n) if energies else None
    for start in range(0, n, _BLOCK):
        b = slice(start, start + _BLOCK)
        e = eps[b]
        lam_b, mu_b, g_b = (x if x.ndim == 0 else x[b] for x in params)
        kernel(e[:, 0], e[:, 1], 0.5 * e[:, 2], lam_b, mu_b, g_b, sigma[b], C[b],
               None if psi_p is None else psi_p[b], None if psi_m is None else psi_m[b])
    return sigma, C, psi_p, psi_m


def psi_plus(eps, lam, mu, split):
    """Damage-driving energy psi_plus (n,) only; no stress or tangent."""
    _check_split(split)
    eps = _as_strain(eps)
    n = eps.shape[0]
    lam = _as_param(lam, n, "lam")
    mu = _as_param(mu, n, "mu")
    exx, eyy = eps[:, 0], eps[:, 1]
    exy = 0.5 * eps[:, 2]
    if split == "none":
        return _psi0(exx, eyy, exy, lam, mu)
    if split in ("spectral", "hybrid"):
        return _spectral_energies(exx, eyy, exy, lam, mu)[0]
    return _voldev_energies(exx, eyy, exy, lam, mu)[0]


def driving_energy(eps, lam, mu, split):
    """The energy that drives damage (n,): psi_plus, except for the hybrid split, where
    Ambati et al. (2015) allow no damage growth where psi_plus < psi_minus: the driving
    energy is 0 there (with a history field, the history then does not grow)."""
    _check_split(split)
    eps = _as_strain(eps)
    n = eps.shape[0]
    lam = _as_param(lam, n, "lam")
    mu = _as_param(mu, n, "mu")
    out = np.empty(n)
    # in blocks, as bulk_response: the kernels' temporaries stay in cache, not per cell
    for start in range(0, n, _BLOCK):
        b = slice(start, start + _BLOCK)
        lam_b, mu_b = (x if x.ndim == 0 else x[b] for x in (lam, mu))
        if split != "hybrid":
            out[b] = psi_plus(eps[b], lam_b, mu_b, split)
        else:
            e = eps[b]
            pp, pm = _spectral_energies(e[:, 0], e[:, 1], 0.5 * e[:, 2], lam_b, mu_b)
            out[b] = np.where(pp < pm, 0.0, pp)
    return out


def stress_zz(eps, lam, mu, g, split):
    """Out-of-plane stress sigma_zz (n,) of the plane-strain state, for output.

    It is d psi / d eps_zz at eps_zz = 0 with the same split and degradation:
    none/hybrid g lam tr; spectral g lam <tr>_+ + lam <tr>_- (the zero
    principal strain adds nothing); voldev g (K <tr>_+ + 2 mu dev_zz) + K <tr>_-.
    """
    _check_split(split)
    eps = _as_strain(eps)
    n = eps.shape[0]
    lam = _as_param(lam, n, "lam")
    mu = _as_param(mu, n, "mu")
    g = _as_param(g, n, "g")
    exx, eyy = eps[:, 0], eps[:, 1]
    tr = exx + eyy
    if split in ("none", "hybrid"):
        return g * lam * tr
    if split == "spectral":
        return lam * (tr + (g - 1.0) * _pos(tr))
    K, tr, _, _, dzz = _voldev_parts(exx, eyy, 0.5 * eps[:, 2], lam, mu)
    return K * (tr + (g - 1.0) * _pos(tr)) + 2.0 * g * mu * dzz
