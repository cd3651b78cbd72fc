"""Tests of pfpetsc.physics.elasticity (plane-strain energy splits).

Finite-difference (FD) checks use central differences with step H = 1e-10 on
strains of order 1e-3 (1e-7 relative).  Expected FD errors, relative to the
stress scale (lam + 2 mu) |eps| or the tangent scale lam + 2 mu:
  * truncation: O((H/|eps|)^2) ~ 1e-14 where the response is smooth;
  * round-off:  ~1e-16 |eps| / H ~ 1e-9;
  * psi is only C^1 at a kink (a principal strain or the trace = 0), where the
    central difference of psi has an O(H/|eps|) ~ 1e-7 error.
Hence RTOL = 1e-6 everywhere: ~10x above the worst expected error, far below
what a wrong formula produces (O(1)).

The stress is not differentiable at a kink, so the tangent is FD-checked at
points moved just off it (by ~1e-3 relative, i.e. 1e4 FD steps), and at the
kink itself it is checked to be the one-sided limit from the compressive side
selected by the convention H(0) = 0 for the "+" part.
"""
import numpy as np
import pytest

from pfpetsc.physics import elasticity as el

H = 1e-10  # FD step
RTOL = 1e-6  # FD tolerance (see module docstring)
TIGHT = 1e-12  # identities that hold up to round-off only

E1, NU1 = 72.0e3, 0.22  # glass fibre (MPa)
E2, NU2 = 3.5e3, 0.35  # epoxy matrix
LAM1, MU1 = el.lame(E1, NU1)
LAM2, MU2 = el.lame(E2, NU2)

ALL = el.SPLITS

M = np.array([1.0, 1.0, 0.0])
IS = np.diag([1.0, 1.0, 0.5])


# --------------------------------------------------------------------------
# strain sets
# --------------------------------------------------------------------------
def from_principal(e1, e2, angle):
    """Voigt strain [exx, eyy, gxy] with principal strains e1, e2 at angle."""
    e1, e2, angle = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (e1, e2, angle)))
    c, s = np.cos(angle), np.sin(angle)
    exx = e1 * c * c + e2 * s * s
    eyy = e1 * s * s + e2 * c * c
    exy = (e1 - e2) * s * c
    return np.stack([exx, eyy, 2.0 * exy], axis=-1)


def _rng(seed):
    return np.random.default_rng(seed)


def _mag(rng, n):
    return rng.uniform(0.3e-3, 1.5e-3, n)


def _angles(rng, n):
    return rng.uniform(0.0, np.pi, n)


def smooth_sets():
    """Strains away from every kink (tr != 0, e1 != 0, e2 != 0)."""
    r = _rng(1)
    n = 12
    a = 0.8e-3
    generic = r.normal(size=(400, 3)) * 1e-3
    tr = generic[:, 0] + generic[:, 1]
    rad = np.hypot(0.5 * (generic[:, 0] - generic[:, 1]), 0.5 * generic[:, 2])
    far = np.minimum(np.abs(tr), np.abs(np.abs(0.5 * tr) - rad)) > 0.05 * np.abs(generic).max(axis=1)
    near_rep = np.stack([
        from_principal(s * a * (1 + rel), s * a, ang)
        for s in (1.0, -1.0) for rel in (1e-12, 1e-9, 1e-6) for ang in (0.0, 0.3, 1.1)
    ])
    m = _mag(r, n)
    return {
        "tension": from_principal(_mag(r, n), _mag(r, n), _angles(r, n)),
        "compression": from_principal(-_mag(r, n), -_mag(r, n), _angles(r, n)),
        # mixed sign, |e2| / e1 in (0.1, 0.8) (tr > 0) or (1.25, 3) (tr < 0)
        "mixed": np.concatenate([
            from_principal(m, -m * r.uniform(0.1, 0.8, n), _angles(r, n)),
            from_principal(m, -m * r.uniform(1.25, 3.0, n), _angles(r, n)),
        ]),
        "generic": generic[far][:40],
        "iso": np.array([[a, a, 0.0], [2 * a, 2 * a, 0.0], [-a, -a, 0.0], [-2 * a, -2 * a, 0.0]]),
        "near_repeated": near_rep,
    }


def kink_sets():
    """Strains exactly on a kink of the spectral and / or voldev split."""
    r = _rng(2)
    a = 0.8e-3
    return {
        "zero": np.zeros((1, 3)),
        # tr = 0 (kink of both <tr>_+ terms)
        "pure_shear": np.concatenate([
            np.array([[0.0, 0.0, 2 * a], [0.0, 0.0, -2 * a], [a, -a, 0.0]]),
            from_principal(a, -a, _angles(r, 4)),
        ]),
        # one principal strain exactly 0 (axis aligned: exact), then rotated
        # (0 up to round-off)
        "one_zero": np.concatenate([
            np.array([[a, 0.0, 0.0], [0.0, a, 0.0], [-a, 0.0, 0.0], [0.0, -a, 0.0]]),
            from_principal(a, 0.0, _angles(r, 3)),
            from_principal(0.0, -a, _angles(r, 3)),
        ]),
    }


SMOOTH = smooth_sets()
KINK = kink_sets()
ALL_SETS = {**SMOOTH, **KINK}


def materials(eps, mode):
    """(lam, mu, g): scalars, or per-point arrays alternating two materials."""
    n = len(eps)
    if mode == "scalar":
        return LAM1, MU1, 0.3
    which = np.arange(n) % 2 == 0
    lam = np.where(which, LAM1, LAM2)
    mu = np.where(which, MU1, MU2)
    g = _rng(n).uniform(1e-3, 1.0, n)
    return lam, mu, g


MODES = ("scalar", "per_point")


# --------------------------------------------------------------------------
# references and FD helpers
# --------------------------------------------------------------------------
def sigma0(eps, lam, mu):
    lam, mu = np.broadcast_to(lam, len(eps)), np.broadcast_to(mu, len(eps))
    tr = eps[:, 0] + eps[:, 1]
    tens = np.stack([eps[:, 0], eps[:, 1], 0.5 * eps[:, 2]], axis=-1)
    return lam[:, None] * tr[:, None] * M + 2.0 * mu[:, None] * tens


def c0(n, lam, mu):
    lam, mu = np.broadcast_to(lam, n), np.broadcast_to(mu, n)
    return lam[:, None, None] * np.outer(M, M) + 2.0 * mu[:, None, None] * IS


def psi0(eps, lam, mu):
    exx, eyy, exy = eps[:, 0], eps[:, 1], 0.5 * eps[:, 2]
    tr = exx + eyy
    return 0.5 * lam * tr**2 + mu * (exx**2 + eyy**2 + 2 * exy**2)


def fd(f, eps, h=H):
    """Central FD derivative of f(eps) w.r.t. the 3 Voigt strains (last axis)."""
    cols = []
    for j in range(3):
        d = np.zeros(3)
        d[j] = h
        cols.append((f(eps + d) - f(eps - d)) / (2.0 * h))
    return np.stack(cols, axis=-1)


def stress_scale(eps, lam, mu):
    # floor so that eps = 0 still has a meaningful scale (strains are ~1e-3)
    return (np.asarray(lam) + 2 * np.asarray(mu)) * np.maximum(np.abs(eps).max(axis=1), 1e-4)


def assert_close(actual, expected, scale, rtol, what):
    """max |actual - expected| per point <= rtol * scale (per point)."""
    err = np.abs(actual - expected).reshape(len(actual), -1).max(axis=1)
    bad = err > rtol * np.broadcast_to(scale, err.shape)
    assert not bad.any(), (
        f"{what}: {bad.sum()} points off, worst relative error "
        f"{(err / np.broadcast_to(scale, err.shape)).max():.3e} > {rtol:g}"
    )


def energy(split, lam, mu, g):
    """psi(eps) = g psi_+ + psi_- as the function whose gradient is sigma."""
    def f(e):
        _, _, pp, pm = el.bulk_response(e, lam, mu, g, split)
        return g * pp + pm
    return f


def stress(split, lam, mu, g):
    return lambda e: el.bulk_response(e, lam, mu, g, split)[0]


def principal3(eps, ezz=0.0):
    """3D strain tensors (n,3,3) of the plane state with an extra eps_zz."""
    n = len(eps)
    T = np.zeros((n, 3, 3))
    T[:, 0, 0] = eps[:, 0]
    T[:, 1, 1] = eps[:, 1]
    T[:, 0, 1] = T[:, 1, 0] = 0.5 * eps[:, 2]
    T[:, 2, 2] = ezz
    return T


def ref_energies_3d(eps, lam, mu, split, ezz=0.0):
    """Independent (eigvalsh-based, 3D) psi_+ and psi_- for the given split."""
    T = principal3(eps, ezz)
    tr = np.trace(T, axis1=1, axis2=2)
    pos, neg = np.maximum(tr, 0), np.minimum(tr, 0)
    if split in ("spectral", "hybrid"):
        ev = np.linalg.eigvalsh(T)
        pp = 0.5 * lam * pos**2 + mu * (np.maximum(ev, 0) ** 2).sum(axis=1)
        pm = 0.5 * lam * neg**2 + mu * (np.minimum(ev, 0) ** 2).sum(axis=1)
    elif split == "voldev":
        K = lam + 2 * mu / 3
        dev = T - tr[:, None, None] / 3 * np.eye(3)
        pp = 0.5 * K * pos**2 + mu * (dev**2).sum(axis=(1, 2))
        pm = 0.5 * K * neg**2
    else:
        pp = 0.5 * lam * tr**2 + mu * (T**2).sum(axis=(1, 2))
        pm = np.zeros(len(eps))
    return pp, pm


# --------------------------------------------------------------------------
# lame / degradation
# --------------------------------------------------------------------------
def test_lame_known_values_and_arrays():
    lam, mu = el.lame(1.0, 0.25)
    assert lam == pytest.approx(0.4, rel=1e-15) and mu == pytest.approx(0.4, rel=1e-15)
    E, nu = np.array([E1, E2]), np.array([NU1, NU2])
    lam, mu = el.lame(E, nu)
    assert lam.shape == (2,) and mu.shape == (2,)
    np.testing.assert_allclose(mu, E / (2 * (1 + nu)), rtol=1e-15)
    # plane-strain P-wave modulus: lam + 2 mu = E (1 - nu) / ((1 + nu)(1 - 2 nu))
    np.testing.assert_allclose(lam + 2 * mu, E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)), rtol=1e-14)


def test_degradation_values_and_derivatives():
    d = np.linspace(0.0, 1.0, 11)
    k = 1e-6
    g, dg, ddg = el.degradation(d, k)
    np.testing.assert_allclose(g, (1 - d) ** 2 + k, rtol=1e-15)
    assert g[-1] == pytest.approx(k) and g[0] == pytest.approx(1 + k)
    h = 1e-6
    np.testing.assert_allclose(dg, (el.degradation(d + h, k)[0] - el.degradation(d - h, k)[0]) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(ddg, (el.degradation(d + h, k)[1] - el.degradation(d - h, k)[1]) / (2 * h), atol=1e-9)
    assert ddg.shape == d.shape


# --------------------------------------------------------------------------
# (1) sigma = d psi / d eps ; hybrid: sigma = g sigma0
# --------------------------------------------------------------------------
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("set_name", list(ALL_SETS))
@pytest.mark.parametrize("split", ALL)
def test_stress_is_energy_gradient(split, set_name, mode):
    eps = ALL_SETS[set_name]
    lam, mu, g = materials(eps, mode)
    sig = el.bulk_response(eps, lam, mu, g, split)[0]
    scale = stress_scale(eps, lam, mu)
    if split == "hybrid":
        # isotropic momentum balance: gradient of g psi0, not of g psi_+ + psi_-
        assert_close(sig, np.asarray(g).reshape(-1, 1) * sigma0(eps, lam, mu), scale, TIGHT, "hybrid g sigma0")
        assert_close(sig, fd(lambda e: g * psi0(e, lam, mu), eps), scale, RTOL, "hybrid FD")
    else:
        assert_close(sig, fd(energy(split, lam, mu, g), eps), scale, RTOL, f"{split} FD of psi")


# --------------------------------------------------------------------------
# (2) C = d sigma / d eps
# --------------------------------------------------------------------------
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("set_name", list(SMOOTH))
@pytest.mark.parametrize("split", ALL)
def test_tangent_is_stress_derivative_smooth(split, set_name, mode):
    eps = SMOOTH[set_name]
    lam, mu, g = materials(eps, mode)
    C = el.bulk_response(eps, lam, mu, g, split)[1]
    assert_close(C, fd(stress(split, lam, mu, g), eps), np.asarray(lam) + 2 * np.asarray(mu), RTOL, f"{split} FD of sigma")


def _distance_to_kinks(eps):
    """min(|tr|, |e1|, |e2|) per point (test-side eigenvalues)."""
    T = principal3(eps)[:, :2, :2]
    ev = np.linalg.eigvalsh(T)
    return np.minimum(np.abs(ev).min(axis=1), np.abs(ev.sum(axis=1)))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("set_name", list(KINK))
@pytest.mark.parametrize("split", ALL)
def test_tangent_is_stress_derivative_just_off_kink(split, set_name, mode):
    # The stress has a kink exactly on these points; move them off by ~1e-6
    # (1e-3 relative, 1e4 FD steps) in a random direction, in both senses,
    # so that the FD stencil stays on one smooth side.
    base = KINK[set_name]
    delta = _rng(3).normal(size=base.shape)
    delta *= 1e-6 / np.abs(delta).max(axis=1, keepdims=True)
    eps = np.concatenate([base + delta, base - delta])
    assert _distance_to_kinks(eps).min() > 100 * H, "perturbation too close to a kink"
    lam, mu, g = materials(eps, mode)
    C = el.bulk_response(eps, lam, mu, g, split)[1]
    assert_close(C, fd(stress(split, lam, mu, g), eps), np.asarray(lam) + 2 * np.asarray(mu), RTOL, f"{split} FD off kink")


@pytest.mark.parametrize("split", ALL)
def test_tangent_at_kink_is_compressive_side_limit(split):
    # H(0) = 0 for the "+" part: at an exact kink the tangent must be the
    # limit from the side where the vanishing quantity is negative.
    a, t = 0.8e-3, 0.8e-3 * 1e-9
    on = np.array([
        [0.0, 0.0, 0.0],  # everything zero
        [a, 0.0, 0.0],  # e2 = 0
        [0.0, -a, 0.0],  # e1 = 0
        [0.0, 0.0, 2 * a],  # tr = 0
        [a, -a, 0.0],  # tr = 0
    ])
    compressive_side = on + np.array([
        [-t, -t, 0.0],
        [0.0, -t, 0.0],
        [-t, 0.0, 0.0],
        [-t, -t, 0.0],
        [-t, -t, 0.0],
    ])
    lam, mu, g = LAM1, MU1, 0.2
    C_on = el.bulk_response(on, lam, mu, g, split)[1]
    C_side = el.bulk_response(compressive_side, lam, mu, g, split)[1]
    assert_close(C_on, C_side, lam + 2 * mu, 1e-8, f"{split} one-sided limit")
    if split == "spectral":
        # the convention matters: at eps = 0 the tangent is the undamaged C0
        np.testing.assert_allclose(C_on[0], c0(1, lam, mu)[0], rtol=1e-15)


# --------------------------------------------------------------------------
# (3) psi_+ + psi_- = psi0, and independent (eigvalsh) energies
# --------------------------------------------------------------------------
@pytest.mark.parametrize("set_name", list(ALL_SETS))
@pytest.mark.parametrize("split", ALL)
def test_energy_parts_sum_to_psi0_and_match_reference(split, set_name):
    eps = ALL_SETS[set_name]
    lam, mu, g = materials(eps, "per_point")
    _, _, pp, pm = el.bulk_response(eps, lam, mu, g, split)
    escale = stress_scale(eps, lam, mu) * np.maximum(np.abs(eps).max(axis=1), 1e-4)
    assert_close(pp + pm, psi0(eps, lam, mu), escale, TIGHT, "psi_+ + psi_-")
    ref_p, ref_m = ref_energies_3d(eps, lam, mu, split)
    assert_close(pp, ref_p, escale, 1e-10, "psi_+ vs eigvalsh reference")
    assert_close(pm, ref_m, escale, 1e-10, "psi_- vs eigvalsh reference")
    assert (pp >= 0).all() and (pm >= 0).all()
    np.testing.assert_array_equal(el.psi_plus(eps, lam, mu, split), pp)


# --------------------------------------------------------------------------
# (4) closed forms
# --------------------------------------------------------------------------
def test_closed_forms():
    lam, mu = LAM1, MU1
    K = lam + 2 * mu / 3
    a = 1e-3

    def parts(eps, split):
        return el.bulk_response(np.atleast_2d(eps), lam, mu, 0.3, split)[2:]

    # uniaxial plane-strain tension / compression
    pp, pm = parts([a, 0, 0], "spectral")
    assert pp[0] == pytest.approx((lam / 2 + mu) * a**2, rel=1e-14) and pm[0] == 0.0
    pp, pm = parts([-a, 0, 0], "spectral")
    assert pp[0] == 0.0 and pm[0] == pytest.approx((lam / 2 + mu) * a**2, rel=1e-14)
    # voldev uniaxial: dev = a [2/3, -1/3, -1/3] -> dev:dev = 2/3 a^2
    pp, pm = parts([a, 0, 0], "voldev")
    assert pp[0] == pytest.approx(K / 2 * a**2 + 2 / 3 * mu * a**2, rel=1e-14) and pm[0] == 0.0

    # pure shear gxy = 2a: e1 = a, e2 = -a, tr = 0
    pp, pm = parts([0, 0, 2 * a], "spectral")
    assert pp[0] == pytest.approx(mu * a**2, rel=1e-14) and pm[0] == pytest.approx(mu * a**2, rel=1e-14)
    pp, pm = parts([0, 0, 2 * a], "voldev")  # purely deviatoric: all degraded
    assert pp[0] == pytest.approx(2 * mu * a**2, rel=1e-14) and pm[0] == 0.0

    # in-plane equibiaxial ("hydrostatic" in the plane) compression
    pp, pm = parts([-a, -a, 0], "spectral")
    assert pp[0] == 0.0 and pm[0] == pytest.approx(2 * (lam + mu) * a**2, rel=1e-14)
    # voldev: the 3D deviator of the plane-strain state is NOT zero
    # (dev_zz = 2a/3), so psi_+ = mu dev:dev = 2/3 mu a^2 > 0; only the bulk
    # part goes to psi_-.
    pp, pm = parts([-a, -a, 0], "voldev")
    assert pp[0] == pytest.approx(2 / 3 * mu * a**2, rel=1e-14)
    assert pm[0] == pytest.approx(2 * K * a**2, rel=1e-14)
    # equibiaxial tension: everything is degraded for spectral
    pp, pm = parts([a, a, 0], "spectral")
    assert pp[0] == pytest.approx(2 * (lam + mu) * a**2, rel=1e-14) and pm[0] == 0.0


@pytest.mark.parametrize("mode", MODES)
def test_spectral_pure_compression_is_undegraded(mode):
    eps = SMOOTH["compression"]
    lam, mu, g = materials(eps, mode)
    sig, C, pp, pm = el.bulk_response(eps, lam, mu, g, "spectral")
    np.testing.assert_array_equal(pp, 0.0)
    assert_close(pm, psi0(eps, lam, mu), stress_scale(eps, lam, mu) * 1.5e-3, TIGHT, "psi_-")
    assert_close(sig, sigma0(eps, lam, mu), stress_scale(eps, lam, mu), TIGHT, "sigma")
    assert_close(C, c0(len(eps), lam, mu), np.asarray(lam) + 2 * np.asarray(mu), TIGHT, "C")


# --------------------------------------------------------------------------
# (5) symmetry, (6) g = 1, (7) vectorised = per point
# --------------------------------------------------------------------------
@pytest.mark.parametrize("set_name", list(ALL_SETS))
@pytest.mark.parametrize("split", ALL)
def test_tangent_symmetric(split, set_name):
    eps = ALL_SETS[set_name]
    lam, mu, g = materials(eps, "per_point")
    C = el.bulk_response(eps, lam, mu, g, split)[1]
    np.testing.assert_allclose(C, np.swapaxes(C, 1, 2), rtol=0, atol=1e-14 * (LAM1 + 2 * MU1))


@pytest.mark.parametrize("set_name", list(ALL_SETS))
@pytest.mark.parametrize("split", ALL)
def test_undamaged_recovers_isotropic(split, set_name):
    eps = ALL_SETS[set_name]
    lam, mu, _ = materials(eps, "per_point")
    sig, C, _, _ = el.bulk_response(eps, lam, mu, 1.0, split)
    assert_close(sig, sigma0(eps, lam, mu), stress_scale(eps, lam, mu), TIGHT, "sigma0")
    assert_close(C, c0(len(eps), lam, mu), lam + 2 * mu, TIGHT, "C0")
    np.testing.assert_allclose(el.stress_zz(eps, lam, mu, 1.0, split), lam * (eps[:, 0] + eps[:, 1]),
                               rtol=0, atol=TIGHT * stress_scale(eps, lam, mu).max())


@pytest.mark.parametrize("split", ALL)
def test_vectorised_equals_per_point(split):
    eps = np.concatenate(list(ALL_SETS.values()))
    lam, mu, g = materials(eps, "per_point")
    vec = el.bulk_response(eps, lam, mu, g, split)
    for i in range(len(eps)):
        one = el.bulk_response(eps[i:i + 1], lam[i], mu[i], g[i], split)
        for v, o in zip(vec, one):
            np.testing.assert_allclose(v[i:i + 1], o, rtol=1e-14, atol=1e-300)


@pytest.mark.parametrize("split", ALL)
def test_without_energies_stress_and_tangent_are_unchanged(split):
    """energies=False (the u-assembly's call) skips psi+/psi- and nothing else; the
    arrays are component-major views (the assembly reads sigma.T and C.transpose(1, 2, 0))."""
    eps = np.concatenate(list(ALL_SETS.values()))
    lam, mu, g = materials(eps, "per_point")
    full = el.bulk_response(eps, lam, mu, g, split)
    sig, C, pp, pm = el.bulk_response(eps, lam, mu, g, split, energies=False)
    assert pp is None and pm is None
    assert np.array_equal(sig, full[0]) and np.array_equal(C, full[1])
    assert sig.T.flags.c_contiguous and C.transpose(1, 2, 0).flags.c_contiguous


@pytest.mark.parametrize("split", ALL)
def test_large_n_is_split_invariant(split):
    # results must not depend on how the points are batched (the module
    # processes blocks internally; per-point parameters must follow).
    r = _rng(4)
    n = 3 * 8192 + 123
    eps = r.normal(size=(n, 3)) * 1e-3
    lam, mu, g = materials(eps, "per_point")
    whole = el.bulk_response(eps, lam, mu, g, split)
    k = 5000
    head = el.bulk_response(eps[:k], lam[:k], mu[:k], g[:k], split)
    tail = el.bulk_response(eps[k:], lam[k:], mu[k:], g[k:], split)
    for w, a, b in zip(whole, head, tail):
        np.testing.assert_allclose(w, np.concatenate([a, b]), rtol=1e-14, atol=1e-300)
    assert whole[0].shape == (n, 3) and whole[1].shape == (n, 3, 3)
    assert whole[2].shape == (n,) and whole[3].shape == (n,)


# --------------------------------------------------------------------------
# hybrid specifics, psi_plus, stress_zz
# --------------------------------------------------------------------------
@pytest.mark.parametrize("set_name", list(ALL_SETS))
def test_hybrid_energies_are_spectral_without_constraint(set_name):
    eps = ALL_SETS[set_name]
    lam, mu, g = materials(eps, "per_point")
    hyb = el.bulk_response(eps, lam, mu, g, "hybrid")
    spe = el.bulk_response(eps, lam, mu, g, "spectral")
    iso = el.bulk_response(eps, lam, mu, g, "none")
    np.testing.assert_array_equal(hyb[2], spe[2])
    np.testing.assert_array_equal(hyb[3], spe[3])
    np.testing.assert_array_equal(hyb[0], iso[0])
    np.testing.assert_array_equal(hyb[1], iso[1])
    np.testing.assert_array_equal(el.psi_plus(eps, lam, mu, "hybrid"), spe[2])


def test_hybrid_constraint_not_applied():
    # compression-dominated mixed state: 0 < psi_+ < psi_-; the driver is
    # still returned (no zeroing where psi_+ < psi_-).
    eps = from_principal(0.3e-3, -1.0e-3, 0.4)[None, :]
    _, _, pp, pm = el.bulk_response(eps, LAM1, MU1, 0.5, "hybrid")
    assert 0 < pp[0] < pm[0]
    assert pp[0] == pytest.approx(MU1 * 0.3e-3**2, rel=1e-12)  # tr < 0: only mu <e1>_+^2


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("set_name", list(ALL_SETS))
@pytest.mark.parametrize("split", ALL)
def test_stress_zz_is_dpsi_deps_zz(split, set_name, mode):
    # independent 3D reference: sigma_zz = d psi / d eps_zz at eps_zz = 0
    eps = ALL_SETS[set_name]
    lam, mu, g = materials(eps, mode)

    def psi3(ezz):
        if split in ("none", "hybrid"):
            return g * ref_energies_3d(eps, lam, mu, "none", ezz)[0]
        pp, pm = ref_energies_3d(eps, lam, mu, split, ezz)
        return g * pp + pm

    ref = (psi3(H) - psi3(-H)) / (2 * H)
    szz = el.stress_zz(eps, lam, mu, g, split)
    assert szz.shape == (len(eps),)
    assert_close(szz[:, None], ref[:, None], stress_scale(eps, lam, mu), RTOL, f"{split} sigma_zz")


# --------------------------------------------------------------------------
# (8) argument checking
# --------------------------------------------------------------------------
def test_unknown_split_raises():
    eps = np.zeros((2, 3))
    for call in (
        lambda: el.bulk_response(eps, LAM1, MU1, 1.0, "miehe"),
        lambda: el.psi_plus(eps, LAM1, MU1, "miehe"),
        lambda: el.stress_zz(eps, LAM1, MU1, 1.0, "miehe"),
    ):
        with pytest.raises(ValueError) as exc:
            call()
        msg = str(exc.value)
        assert "miehe" in msg and all(s in msg for s in el.SPLITS)


def test_bad_shapes_raise():
    with pytest.raises(ValueError):
        el.bulk_response(np.zeros((4, 2)), LAM1, MU1, 1.0, "spectral")
    with pytest.raises(ValueError):
        el.bulk_response(np.zeros(3), LAM1, MU1, 1.0, "spectral")
    with pytest.raises(ValueError):
        el.bulk_response(np.zeros((4, 3)), np.ones(3), MU1, 1.0, "spectral")
    with pytest.raises(ValueError):
        el.psi_plus(np.zeros((4, 3)), LAM1, np.ones(5), "voldev")


def test_empty_input():
    sig, C, pp, pm = el.bulk_response(np.zeros((0, 3)), LAM1, MU1, 1.0, "spectral")
    assert sig.shape == (0, 3) and C.shape == (0, 3, 3) and pp.shape == (0,) and pm.shape == (0,)
