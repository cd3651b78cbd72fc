"""Key events of a run and the results derived from them, in one place: the run feeds its
accepted steps to `EventDetector` as they come, and `pfpetsc report` feeds the rows of a
history.csv to the same detector. Pure numpy, no PETSc.

Events (each the step it happened in):
- onset: the first step in which an interface point broke (under a path control whose load
  is an outcome the unstable growth is traced: it ends where the path reaches its lowest
  load before the kink, and the debond angle is the debond there). Its strain is the located
  onset load when the path control located it (the step to it, or else the step that
  crossed it), and the onset stress is the intact-branch stress there: the last intact
  step's secant (the response is linear before the first failure) times that strain.
- kink: the first step in which the bulk damage reached KINK_DAMAGE somewhere: the crack
  has left the interface. The kink angle is the polar angle of the interface point whose
  matrix side is most damaged then.
- peak: the step of the largest stress_x; it is known only once the stress has come down
  from it (reported for that earlier step then) or at the end.
- end: the last step.

Per fiber (`fibers` of the results): its own onset (the first step with a broken point on
it) with its debond angle at the end of that step, and its own kink (the first step in
which the bulk damage in the matrix nearer to it than to any other fiber reached
KINK_DAMAGE) with the angle of its most damaged interface point; besides these folded
angles, where on the fiber they are: the polar angle of the debond arc's middle and the
unfolded polar angle of the kink point (debond_centre_deg, kink_polar_deg; a neighbour
fiber breaks the symmetry that folding assumes). With one fiber the folded angles are the
top-level values.

Angles are measured about each point's fiber centre from the load axis x, in (-180, 180].
The debond angle of a fiber is the semi-angle of its largest debond: half the angular
length of the longest contiguous arc of its interface along which every point is broken,
on the whole fiber (a fiber cut by a symmetry line of a quarter or half cell is completed
by its mirror images first, so a symmetric debond of semi-angle theta reads theta in every
cell, and a fully debonded fiber reads 180). An angle counts as broken only if every
interface point at it is.

The peak is the largest stress_x, or the onset stress when that is larger (the intact
branch reaches it within the onset step, which already ends below it): the peak event is
then the onset step.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import List, Optional

import numpy as np

KINK_DAMAGE = 0.95


@dataclass
class InterfacePoints:
    """Every interface integration point of the mesh (all ranks), in natural order."""

    angle: np.ndarray    # polar angle (degrees) about the point's fiber centre, from x
    broken: np.ndarray   # bool
    fiber: np.ndarray    # fiber index
    damage: np.ndarray   # bulk damage on the matrix side
    # per fiber, whether its interface continues mirrored about the horizontal and about
    # the vertical line through its centre (a symmetry line of the cell): (n_fibers, 2)
    mirror: Optional[np.ndarray] = None


def debond_arc(p: InterfacePoints, fiber: int = 0) -> Optional[tuple]:
    """(semi-angle, centre) in degrees of the fiber's largest debond (module docstring):
    the centre is the polar angle of the arc's middle, in (-180, 180]; a fully debonded
    fiber is (180, 0). None when nothing is broken."""
    mine = p.fiber == fiber
    ang, br = p.angle[mine], p.broken[mine]
    if ang.size == 0:
        return None
    if p.mirror is not None and fiber < len(p.mirror):
        about_x, about_y = p.mirror[fiber]
        if about_x:                      # y -> -y
            ang, br = np.concatenate([ang, -ang]), np.concatenate([br, br])
        if about_y:                      # x -> -x
            ang, br = np.concatenate([ang, 180.0 - ang]), np.concatenate([br, br])
    # one entry per distinct angle, broken only if every point there is
    ang = ang % 360.0
    key = np.round(ang, 9) % 360.0
    uniq, inv = np.unique(key, return_inverse=True)
    whole = np.ones(len(uniq), bool)
    np.logical_and.at(whole, inv, br)
    uniq[inv] = ang                      # the angles themselves, not their rounded keys
    if not whole.any():
        return None
    if whole.all():
        return 180.0, 0.0
    # runs of broken angles on the circle, rotated to start at an intact one (no run wraps)
    start = int(np.flatnonzero(~whole)[0])
    a, w = np.roll(uniq, -start), np.roll(whole, -start)
    first = np.flatnonzero(w & ~np.roll(w, 1))
    last = np.flatnonzero(w & ~np.roll(w, -1))
    span = (a[last] - a[first]) % 360.0
    i = int(np.argmax(span))
    return 0.5 * float(span[i]), _polar(a[first[i]] + 0.5 * span[i])


def _polar(deg: float) -> float:
    """An angle in (-180, 180]."""
    r = float(deg) % 360.0
    return r - 360.0 if r > 180.0 else r


def debond_angle(p: InterfacePoints, fiber: int = 0) -> Optional[float]:
    arc = debond_arc(p, fiber)
    return None if arc is None else arc[0]


def _most_damaged(p: InterfacePoints, fiber: Optional[int]) -> Optional[float]:
    """Polar angle of the interface point with the most damaged matrix side (of `fiber`,
    or of all fibers); ties go to the larger |angle|."""
    sel = np.ones(len(p.angle), bool) if fiber is None else p.fiber == fiber
    if not np.any(sel):
        return None
    db, a = p.damage[sel], p.angle[sel]
    top = np.flatnonzero(db == db.max())
    return float(a[top[np.argmax(np.abs(a[top]))]])


def kink_angle(p: InterfacePoints, fiber: Optional[int] = None) -> Optional[float]:
    """Polar angle (folded into [0, 90]) of the interface point with the most damaged
    matrix side (of `fiber`, or of all fibers); ties go to the larger angle."""
    a = _most_damaged(p, fiber)
    if a is None:
        return None
    a = abs(a)
    return 180.0 - a if a > 90.0 else a


@dataclass
class FiberResult:
    onset_step: Optional[int] = None
    debond_angle_deg: Optional[float] = None
    kink_step: Optional[int] = None
    kink_angle_deg: Optional[float] = None
    # unfolded, in (-180, 180]: where on the fiber the debond and the kink are
    debond_centre_deg: Optional[float] = None
    kink_polar_deg: Optional[float] = None


@dataclass
class Results:
    """What the events have established so far (part of the run state)."""

    onset: Optional[dict] = None       # step, strain, crossed_at, stress_drop_to, located
    last_intact: Optional[list] = None  # [strain, stress] of the last step before the onset
    peak: list = field(default_factory=lambda: [0.0, 0.0, 0])   # [stress, strain, step]
    theta_d: Optional[float] = None
    theta_k: Optional[float] = None
    # a traced path (the load an outcome): the onset's unstable growth runs down to the
    # lowest load the path reaches before the kink, and theta_d is the debond there
    snap_min: Optional[float] = None
    events: dict = field(default_factory=dict)
    fibers: List[FiberResult] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Results":
        d = dict(d)
        d["fibers"] = [FiberResult(**f) for f in d.get("fibers", [])]
        return cls(**d)

    def onset_stress(self) -> Optional[float]:
        """The intact-branch stress at the onset strain: the last intact step's secant."""
        on, li = self.onset, self.last_intact
        if on is None or li is None or li[0] <= 0:
            return None
        return li[1] / li[0] * on["strain"]

    def peak_of(self) -> tuple:
        """(stress, strain) of the peak: the largest accepted stress_x, or the onset stress
        at the onset strain when larger (the intact branch reaches it at the failure load;
        the step that breaks the interface already ends below it)."""
        peak = (self.peak[0], self.peak[1])
        s = self.onset_stress()
        if s is not None and s > peak[0]:
            peak = (s, self.onset["strain"])
        return peak


class EventDetector:
    """Feed it every accepted step in order (`update`), then `finish`. A step is a history
    row (a dict with step, strain_x, stress_x, broken_new, max_damage and, on the onset
    row, onset_strain and onset_located) plus, where known, its `InterfacePoints` and the
    largest bulk damage in each fiber's part of the matrix."""

    def __init__(self, n_fibers: int, results: Optional[Results] = None,
                 columns=("strain_x", "stress_x")):
        """`columns`: the row's load parameter and its stress (loading.LOAD_COLUMNS)."""
        self.r = results if results is not None else Results()
        self.columns = tuple(columns)
        if not self.r.fibers:
            self.r.fibers = [FiberResult() for _ in range(n_fibers)]

    def _mark(self, name: str, step: int) -> None:
        self.r.events.setdefault(name, step)

    def update(self, row: dict, points: Optional[InterfacePoints] = None,
               fiber_damage=None) -> list:
        """The events this step establishes: [(name, step it refers to)], the peak of the
        step before first (it is known only now)."""
        r, step = self.r, int(row["step"])
        ex, sx = row[self.columns[0]], row[self.columns[1]]
        out = []
        pk = r.peak
        above_onset = r.onset is None or pk[0] > r.onset_stress()
        if sx < pk[0] and pk[2] == step - 1 and above_onset:
            out.append(("peak", step - 1))
        if row["broken_new"] and r.onset is None:
            if row.get("onset_intact") is not None:
                # the path control solved the intact branch at the onset itself
                r.last_intact = [float(v) for v in row["onset_intact"]]
            located = row.get("onset_strain")
            r.onset = {"step": step, "strain": ex if located is None else located,
                       "crossed_at": ex, "stress_drop_to": sx,
                       "located": bool(row.get("onset_located") or False)}
            r.theta_d = debond_angle(points) if points is not None else None
            self._mark("onset", step)
            out.append(("onset", step))
            if r.last_intact is not None and r.onset_stress() > pk[0]:
                # the intact branch peaks within this step: the peak is here, not before
                out = [e for e in out if e[0] != "peak"] + [("peak", step)]
        if r.onset is None:
            r.last_intact = [ex, sx]
        elif step == r.onset["step"]:
            r.snap_min = ex
        elif r.theta_k is None and points is not None and r.snap_min is not None \
                and ex < r.snap_min:
            # below every load since the onset: the traced unstable debond goes on
            r.snap_min = ex
            r.theta_d = debond_angle(points)
        if r.theta_k is None and row["max_damage"] >= KINK_DAMAGE and points is not None:
            r.theta_k = kink_angle(points)
            if r.theta_k is not None:
                self._mark("kink", step)
                out.append(("kink", step))
        if sx > pk[0]:
            r.peak = [sx, ex, step]
        else:
            r.events["peak"] = self._peak_step()
        self._fibers(step, points, fiber_damage)
        return out

    def _peak_step(self) -> int:
        r = self.r
        s = r.onset_stress()
        return r.onset["step"] if s is not None and s > r.peak[0] else r.peak[2]

    def _fibers(self, step, points, fiber_damage) -> None:
        if points is None:
            return
        for i, f in enumerate(self.r.fibers):
            mine = points.fiber == i
            if f.onset_step is None and np.any(points.broken[mine]):
                f.onset_step = step
                arc = debond_arc(points, i)
                if arc is None:
                    # broken points only where a neighbour at the same node is intact: no
                    # whole angle is debonded yet, an arc of zero width at the first of them
                    arc = (0.0, _polar(points.angle[mine][points.broken[mine]][0]))
                f.debond_angle_deg, f.debond_centre_deg = arc
            if f.kink_step is None and fiber_damage is not None and \
                    fiber_damage[i] >= KINK_DAMAGE:
                f.kink_step, f.kink_angle_deg = step, kink_angle(points, i)
                f.kink_polar_deg = _most_damaged(points, i)

    def finish(self, last_step: int) -> list:
        """The events the end establishes: the end, and the peak if it is the last step."""
        peak = self._peak_step()
        self.r.events["peak"] = peak
        self.r.events["end"] = last_step
        return ["end"] + (["peak"] if peak == last_step else [])
