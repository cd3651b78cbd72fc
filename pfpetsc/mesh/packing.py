"""Random periodic fiber packings for multi-fiber RVEs (pure numpy).

The cell is the square ``[0, L]^2``, periodic in x and y.  A `Packing` holds
the fibers' centres, each once and in ``[0, L)^2`` (the canonical copy), and
their radii.  A fiber whose disk crosses a cell edge is one fiber: `images`
lists every translate of it by a lattice vector ``(kL, mL)`` that meets the
cell (up to 4 copies near a corner).

Rules every packing satisfies (checked by `check`, enforced by `pack`,
validated by `from_list`)
------------------------------------------------------------------------

* radii ``r > 0`` and no fiber touches its own periodic image:
  ``2 r + min_gap <= L``;
* **minimum gap**: for every pair of fibers ``i != j`` and every lattice
  vector (periodic images included), the distance between the surfaces
  ``|c_i - c_j - (kL, mL)| - r_i - r_j >= min_gap``.  Default
  ``min_gap = 0.1 R``: centre distance ``>= 2.1 R = 1.05 (r_i + r_j)`` for
  equal fibers, the lower end of the "minimum centre distance 1.05--1.1
  (r_i + r_j)" rule of the project's design notes.  RVE generators such as
  Melro et al. (2008, Compos Sci Technol 68) and Vaughan & McCarthy (2010,
  Compos Sci Technol 70, NNA) impose a minimum inter-fibre distance for the
  same reason: a matrix ligament the mesher can resolve;
* **edge rule** (meshability of the cell boundary), with
  ``c = edge_clearance`` (default ``0.1 R``; the mesher wants it at least of
  the order of the fine mesh size h):

  - for every edge line ``x = 0, x = L, y = 0, y = L`` and every fiber,
    ``|d - r| >= c`` where d is the distance from the centre to the line.
    Either the fiber stays at least ``c`` inside (``d >= r + c``, or it lies
    entirely outside, which a canonical copy never does), or it crosses the
    line with its centre at most ``r - c`` from it, so the arc meets the
    edge at an angle of at least ``arccos(1 - c/r)`` (25.8 deg for
    ``c = 0.1 r``) -- never a near-tangent sliver, from inside or outside;
  - for every corner ``(0, 0), (L, 0), (0, L), (L, L)`` and every fiber,
    ``|distance(centre, corner) - r| >= c``: no fiber surface passes within
    ``c`` of a corner (a corner is either well inside a fiber or well in
    the matrix).

  By periodicity, applying the rule to the canonical copy against the four
  lines and four corners is the same as applying it to every image.  Two
  fibers crossing the same edge are automatically at least ``min_gap`` apart
  along it (the segment between their chords joins the two surfaces).

Algorithm of `pack` (all lengths in the caller's unit, e.g. mm)
---------------------------------------------------------------

1. Radii: ``normal(radius, radius_std)`` truncated at +-3 sigma (redraw),
   by Box--Muller from uniforms of the PCG64 bit generator that
   ``numpy.random.default_rng(seed)`` wraps.  Only the bit generator's raw
   64-bit stream is used (the part of numpy.random with the strongest
   version-to-version guarantee); ``Generator.normal`` (ziggurat) may change
   between numpy versions.  The normal deviates are rounded to 2^-32 so a
   last-bit difference of log/cos between machines cannot leak in.  All
   later floating-point work uses only + - * / sqrt and ordered
   accumulations (np.bincount), which are IEEE-exact and order-fixed.
2. Cell size: from ``(n_fibers, vf)``: ``L = sqrt(sum(pi r_i^2) / vf)`` of
   the *drawn* radii, so vf is met exactly (the expected-area formula
   ``sqrt(n pi E[r^2] / vf)`` would miss it by the sampling noise of the
   radii, ~ 2 sigma / (R sqrt(n)) relative).  From ``(vf, cell)``:
   ``n = round(vf L^2 / (pi E[r^2]))`` (E[r^2] of the truncated normal),
   then all radii are scaled by one factor (recorded as
   ``info["radius_scale"]``, refused beyond +-5 %) so vf is met exactly.
   From ``(n_fibers, cell)``: vf follows.
3. Random sequential adsorption (RSA) of the centres at reduced size (pair
   distances scaled so the inflated area fraction is ~0.35, well below the
   RSA jamming limit 0.547), candidates drawn in vectorised batches and
   already outside the edge-rule bands.
4. Lubachevsky--Stillinger-like growth: the pair target distances grow
   linearly back to ``r_i + r_j + min_gap (+ margin)`` while the overlaps
   and edge-band violations are relaxed by gradient descent on the soft
   potential ``1/2 sum overlap^2`` (periodic images through a Verlet list
   with explicit image shifts; cell list for the neighbour search); then
   relaxation until every overlap is gone (below the jamming point the
   zero-energy set has an interior, so this terminates).  A relaxation
   that stops making progress (a fiber wedged between its neighbours and an
   edge band) gets a random kick of every fiber.
5. Stirring, in the spirit of the stirring step of Melro et al. 2008:
   ``stir_sweeps`` (default 200) hard-constraint Monte Carlo sweeps; every
   fiber proposes a random move (adaptive step, acceptance ~0.4), moves that
   keep the gap and edge rules against all neighbours (old and new
   positions) are kept.  This removes most of the exact near-contacts left
   by the relaxation (at vf = 0.6: 94 % of the fibers within 5 % of min_gap
   of a neighbour before, ~8 % after) and randomises the nearest-neighbour
   distances.  Moves are at most 0.15 R per axis: with the default
   c = 0.1 R a centre cannot jump across an edge band (width 2c), so the
   stirring does not change which fibers cross an edge.
6. Exact check of all rules (no tolerance); failure raises `PackingError`.

Limits: the inflated area fraction ``vf_eff = sum pi (r + min_gap/2)^2 / L^2``
must stay below the hexagonal maximum ``pi / (2 sqrt 3) = 0.9069`` (for equal
fibers ``vf <= 0.9069 (R / (R + gap/2))^2``, 0.8226 for gap = 0.1 R), and
below ``RANDOM_VF_EFF_MAX`` (0.74, measured: 20--500 fibers converge
within the default budget, and the mean local bond order |psi_6| stays
~0.6, amorphous, up to 0.76; equilibrium hard disks would order near
0.70--0.72 but the stirring is far too short to get there); vf = 0.60 with
gap 0.1 R is vf_eff = 0.6615, the limit is vf = 0.671.  Cells with few
fibers (n < ~10-20) are more constrained by periodicity and the edge rule
and may fail below that (3 fibers cannot reach vf = 0.6).

``Packing.info`` records the run: seed, iterations, rsa_scale,
rsa_fallbacks, relax_rebuilds, relax_kicks, stir_acceptance, stir_step,
time_s (and radius_scale, tiled, shift when they apply).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .packing_kernels import ALL_SHIFTS, disk_rect_area, pairs, wrap  # noqa: F401

__all__ = ["PackingError", "Packing", "pack", "from_list", "images", "tile", "shift",
           "stats", "ripley_k", "check", "rule_violations", "disk_rect_area",
           "HEX_MAX", "RANDOM_VF_EFF_MAX", "DEFAULT_RADIUS"]

DEFAULT_RADIUS = 0.0035      # carbon fiber, mm (7 um diameter)
DEFAULT_GAP_FACTOR = 0.1     # min_gap = 0.1 R  (centre distance 1.05 (r_i + r_j))
DEFAULT_EDGE_FACTOR = 0.1    # edge_clearance = 0.1 R
HEX_MAX = math.pi / (2.0 * math.sqrt(3.0))   # densest disk packing, 0.9069
RANDOM_VF_EFF_MAX = 0.74     # inflated area fraction this generator reaches (measured)




class PackingError(ValueError):
    """A packing that violates a rule, or a request that cannot be met."""


@dataclass(frozen=True)
class Packing:
    """Fibers in the periodic square cell ``[0, cell]^2``.

    centers: (n, 2) canonical centres in ``[0, cell)^2``; radii: (n,);
    fiber ids are the row indices.  Arrays are read-only.
    """
    centers: np.ndarray
    radii: np.ndarray
    cell: float
    min_gap: float
    edge_clearance: float
    seed: Optional[int] = None
    info: Dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        c = np.array(self.centers, dtype=float).reshape(-1, 2)
        r = np.array(self.radii, dtype=float).reshape(-1)
        c.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "centers", c)
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "cell", float(self.cell))

    @property
    def n(self) -> int:
        return int(self.radii.size)

    @property
    def vf(self) -> float:
        """Fiber area fraction: sum of the disk areas / L^2 (exact: the disks
        do not overlap and the periodic images of each disk tile its area
        into the cell exactly once)."""
        return float(math.pi * np.sum(self.radii ** 2) / self.cell ** 2)

    def __repr__(self) -> str:
        return (f"Packing(n={self.n}, cell={self.cell:.6g}, vf={self.vf:.4f}, "
                f"min_gap={self.min_gap:.6g}, edge_clearance={self.edge_clearance:.6g}, "
                f"seed={self.seed})")

    def as_list(self) -> List[List[float]]:
        """``[[x, y, r], ...]``, the input of `from_list`."""
        return [[float(x), float(y), float(r)] for (x, y), r in zip(self.centers, self.radii)]


def rule_violations(centers, radii, cell: float, min_gap: float, edge_clearance: float,
                    tol: float = 0.0) -> List[Tuple[str, float, str]]:
    """Every broken rule, worst first within each kind, as
    ``(kind, value, one-line message)``; kind in
    {"radius", "self", "gap", "edge", "corner"}.  ``tol`` loosens each
    inequality by that length (for user input given to rounding)."""
    x = np.asarray(centers, dtype=float).reshape(-1, 2)
    r = np.asarray(radii, dtype=float).reshape(-1)
    L = float(cell)
    out: List[Tuple[str, float, str]] = []
    bad = np.flatnonzero(~(r > 0) | ~np.isfinite(r))
    if bad.size:
        i = int(bad[0])
        out.append(("radius", float(r[i]),
                    f"fiber {_ids(bad)} has radius {r[i]:.6g}; allowed: radius > 0 (finite)"))
        return out
    if not np.all(np.isfinite(x)):
        i = int(np.flatnonzero(~np.all(np.isfinite(x), axis=1))[0])
        out.append(("radius", float("nan"), f"fiber {i} has a non-finite centre {tuple(x[i])}"))
        return out
    x = wrap(x, L)
    self_gap = L - 2 * r
    bad = np.flatnonzero(self_gap < min_gap - tol)
    if bad.size:
        i = int(bad[np.argmin(self_gap[bad])])
        out.append(("self", float(self_gap[i]),
                    f"fiber {_ids(bad)} of radius {r[i]:.6g} touches its own periodic image: "
                    f"gap L - 2r = {self_gap[i]:.6g} < min_gap = {min_gap:.6g}; allowed: "
                    f"2 r + min_gap <= L = {L:.6g}"))
        return out
    # gaps, all periodic images
    cutoff = min(L, 2 * float(r.max()) + min_gap + 1e-12 * L)
    I, J, S = pairs(x, L, cutoff)
    if I.size:
        d = x[J] + S * L - x[I]
        gap = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) - r[I] - r[J]
        badp = np.flatnonzero(gap < min_gap - tol)
        if badp.size:
            badp = badp[np.argsort(gap[badp], kind="stable")]
            k = int(badp[0])
            what = "overlap" if gap[k] < 0 else "are too close"
            img = "" if not S[k].any() else f" (image of {int(J[k])} shifted by {tuple(int(s) for s in S[k])} L)"
            more = ""
            if badp.size > 1:
                others = ", ".join(f"({int(I[q])}, {int(J[q])})" for q in badp[1:6])
                more = f"; {badp.size - 1} more pair(s): {others}{' ...' if badp.size > 6 else ''}"
            out.append(("gap", float(gap[k]),
                        f"fibers {int(I[k])} and {int(J[k])} {what}{img}: surface gap "
                        f"{gap[k]:.6g} < min_gap = {min_gap:.6g}; allowed: gap >= min_gap "
                        f"(periodic images included){more}"))
    out.extend(edge_violations(x, r, L, edge_clearance, tol))
    return out


def edge_violations(x, r, L, c, tol):
    out = []
    names = ("x = 0", "x = L", "y = 0", "y = L")
    dl = np.stack([x[:, 0], L - x[:, 0], x[:, 1], L - x[:, 1]], axis=1)
    ul = np.abs(dl - r[:, None])
    bad = np.argwhere(ul < c - tol)
    if bad.size:
        order = np.argsort(ul[bad[:, 0], bad[:, 1]], kind="stable")
        bad = bad[order]
        i, e = int(bad[0, 0]), int(bad[0, 1])
        side = "inside" if dl[i, e] >= r[i] else "outside"
        fibers = sorted(set(int(q) for q in bad[:, 0]))
        out.append(("edge", float(ul[i, e]),
                    f"fiber {i} (x={x[i, 0]:.6g}, y={x[i, 1]:.6g}, r={r[i]:.6g}) is nearly tangent "
                    f"to the edge {names[e]} from {side}: |distance - r| = {ul[i, e]:.6g} < "
                    f"edge_clearance = {c:.6g}; allowed: surface >= edge_clearance inside, or "
                    f"crossing with the centre <= r - edge_clearance from the edge"
                    + (f"; offending fibers: {_ids(np.array(fibers))}" if len(fibers) > 1 else "")))
    corners = np.array([[0.0, 0.0], [L, 0.0], [0.0, L], [L, L]])
    d = x[:, None, :] - corners[None, :, :]
    dc = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])
    uc = np.abs(dc - r[:, None])
    bad = np.argwhere(uc < c - tol)
    if bad.size:
        order = np.argsort(uc[bad[:, 0], bad[:, 1]], kind="stable")
        bad = bad[order]
        i, k = int(bad[0, 0]), int(bad[0, 1])
        fibers = sorted(set(int(q) for q in bad[:, 0]))
        out.append(("corner", float(uc[i, k]),
                    f"fiber {i} (x={x[i, 0]:.6g}, y={x[i, 1]:.6g}, r={r[i]:.6g}) passes near the "
                    f"corner {tuple(float(v) for v in corners[k])}: |distance - r| = {uc[i, k]:.6g} "
                    f"< edge_clearance = {c:.6g}; allowed: >= edge_clearance"
                    + (f"; offending fibers: {_ids(np.array(fibers))}" if len(fibers) > 1 else "")))
    return out


def _ids(idx) -> str:
    idx = [int(i) for i in np.asarray(idx).reshape(-1)]
    s = ", ".join(str(i) for i in idx[:8])
    return s + (f" ... ({len(idx)} fibers)" if len(idx) > 8 else "")


def check(packing: Packing, tol: float = 0.0) -> None:
    """Raise `PackingError` (the worst violation, one line) unless every rule
    holds: radii, self-image, minimum gap, edge and corner rule."""
    v = rule_violations(packing.centers, packing.radii, packing.cell, packing.min_gap,
                        packing.edge_clearance, tol)
    if v:
        raise PackingError(v[0][2])


def from_list(fibers: Sequence[Sequence[float]], cell: float, min_gap: Optional[float] = None,
              edge_clearance: Optional[float] = None) -> Packing:
    """Packing from ``[[x, y, R], ...]`` in the periodic cell ``[0, cell]^2``.

    Centres outside ``[0, cell)`` are taken modulo the cell (same fiber).
    ``min_gap`` / ``edge_clearance`` default to 0.1 x the mean radius.  All
    rules are checked with a rounding tolerance of 1e-9 x the mean radius;
    a violation raises `PackingError` naming the fibers, the value and what
    is allowed."""
    L = positive_length(cell, "cell")
    try:
        a = np.array(fibers, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PackingError(f"fibers must be a list of [x, y, R] triples of numbers ({exc})") from None
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] == 0:
        raise PackingError(f"fibers must be a non-empty list of [x, y, R] triples, got shape {a.shape}")
    r = a[:, 2]
    bad = np.flatnonzero(~(r > 0) | ~np.isfinite(r))
    if bad.size:
        raise PackingError(f"fiber {_ids(bad)} has radius {r[bad[0]]:.6g}; allowed: radius > 0 (finite)")
    rmean = float(r.mean())
    g = DEFAULT_GAP_FACTOR * rmean if min_gap is None else nonneg(min_gap, "min_gap")
    c = DEFAULT_EDGE_FACTOR * rmean if edge_clearance is None else nonneg(edge_clearance, "edge_clearance")
    p = Packing(wrap(a[:, :2], L), r, L, g, c, None, {"source": "list"})
    check(p, tol=1e-9 * rmean)
    return p


def _length(v, name, zero_allowed: bool) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise PackingError(f"{name} must be a number, got {v!r}") from None
    if not ((v >= 0 if zero_allowed else v > 0) and math.isfinite(v)):
        raise PackingError(f"{name} = {v!r}; allowed: a finite length "
                           f"{'>= 0' if zero_allowed else '> 0'}")
    return v


def positive_length(v, name) -> float:
    return _length(v, name, zero_allowed=False)


def nonneg(v, name) -> float:
    return _length(v, name, zero_allowed=True)


def images(packing: Packing) -> List[Tuple[float, float, float, int]]:
    """Every copy of every fiber that meets the open cell ``(0, L)^2``, as
    ``(x, y, r, fiber_id)``: the canonical copy first, then its translates by
    ``(kL, mL)``, k, m in {-1, 0, 1}, ordered by (k, m).  A copy meets the cell
    iff the distance from its centre to the square is < r."""
    L = packing.cell
    out = []
    for i, ((x, y), r) in enumerate(zip(packing.centers, packing.radii)):
        out.append((float(x), float(y), float(r), i))
        for k, m in ALL_SHIFTS:
            if k == 0 and m == 0:
                continue
            cx, cy = x + k * L, y + m * L
            dx = max(0.0 - cx, 0.0, cx - L)
            dy = max(0.0 - cy, 0.0, cy - L)
            if dx * dx + dy * dy < r * r:
                out.append((float(cx), float(cy), float(r), i))
    return out


def tile(packing: Packing, k: int) -> Packing:
    """k x k repetition in the cell ``[0, kL]^2``: fiber ``i`` of tile
    ``(a, b)`` (a along x) gets id ``(a k + b) n + i``.  Same vf; gaps and the
    edge rule are preserved."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise PackingError(f"tile factor k = {k!r}; allowed: an integer >= 1")
    L = packing.cell
    blocks = [packing.centers + np.array([a * L, b * L]) for a in range(k) for b in range(k)]
    info = dict(packing.info)
    info["tiled"] = (int(k), packing.n)
    return Packing(np.concatenate(blocks), np.tile(packing.radii, k * k), k * L,
                   packing.min_gap, packing.edge_clearance, packing.seed, info)


def shift(packing: Packing, dx: float, dy: float, check_edges: bool = True) -> Packing:
    """The same periodic microstructure translated by (dx, dy) (equivalently,
    seen through the window moved by (-dx, -dy)): centres become
    ``(x + dx, y + dy) mod L``, ids and radii unchanged.  Gaps are unchanged;
    the edge rule may break (fibers do not move to repair it): with
    ``check_edges`` a violation raises `PackingError` naming the fiber and
    the edge; without it the shifted packing is returned as is (inspect
    `rule_violations`)."""
    L = packing.cell
    x = wrap(packing.centers + np.array([float(dx), float(dy)]), L)
    info = dict(packing.info)
    info["shift"] = (float(dx), float(dy))
    p = Packing(x, packing.radii, L, packing.min_gap, packing.edge_clearance, packing.seed, info)
    if check_edges:
        v = edge_violations(p.centers, p.radii, L, p.edge_clearance, 0.0)
        if v:
            raise PackingError(f"shift by ({dx:.6g}, {dy:.6g}) breaks the edge rule (fibers "
                               f"are not moved to repair it): {v[0][2]}")
    return p


# the generator and the statistics, after what they import from here
from .packing_generator import pack  # noqa: E402
from .packing_stats import ripley_k, stats  # noqa: E402
