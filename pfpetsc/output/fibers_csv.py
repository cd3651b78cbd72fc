"""fibers.csv of an RVE run: per fiber of the packing and written step, how much of its
interface is broken and where.

A fiber cut by the cell edges has several images in the mesh (`LocalMesh.fiber_ids` maps
each image to its fiber); their points are pooled, with polar angles about each image's
own centre (the same for every image). Columns: step, strain and stress (the load parameter
and its stress: strain_x, stress_x, or under loading.path = "shear" the shear pair), events, fiber,
broken_fraction (of its interface points), arcs (the number of separate debonded arcs),
arcs_deg (each arc as start:end in degrees, counter-clockwise from the load axis x,
separated by ";"; "all" for a fully debonded fiber). Rank 0 writes; every rank calls.
"""
from __future__ import annotations

import numpy as np

from .history import continued_csv, kept_rows

COLUMNS = ["step", "strain", "stress", "events", "fiber", "broken_fraction", "arcs",
           "arcs_deg"]


def debond_arcs(angle: np.ndarray, broken: np.ndarray) -> list:
    """The runs of consecutive broken points around a circle, as (start, end) polar angles
    in degrees (end < start when the arc crosses 180); "all" when every point is broken."""
    if not np.any(broken):
        return []
    if np.all(broken):
        return ["all"]
    order = np.argsort(angle, kind="stable")
    a, b = angle[order], broken[order]
    # rotate so that the sequence starts on an intact point: no run wraps around the end
    k = int(np.flatnonzero(~b)[0])
    a, b = np.roll(a, -k), np.roll(b, -k)
    edges = np.diff(np.concatenate([[0], b.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(a[s]), float(a[e])) for s, e in zip(starts, ends)]


def _fmt(arcs: list) -> str:
    return ";".join(x if isinstance(x, str) else f"{x[0]:.1f}:{x[1]:.1f}" for x in arcs)


class FibersWriter:
    def __init__(self, path, fiber_ids, rank: int, resume_step: int | None = None):
        self.rank = rank
        self.ids = np.asarray(fiber_ids, dtype=np.int64)
        self.n = int(self.ids.max()) + 1 if len(self.ids) else 0
        self.f = None
        if rank != 0:
            return
        kept = kept_rows(path, resume_step, COLUMNS) if resume_step is not None else []
        self.f, self.w = continued_csv(path, COLUMNS, kept)

    def write(self, step: int, load: list, points, events) -> None:
        """`load`: [strain, stress] of the step; `points`: the run's InterfacePoints (every
        point on every rank)."""
        if self.f is None:
            return
        fib = self.ids[points.fiber]
        for i in range(self.n):
            mine = fib == i
            br = points.broken[mine]
            arcs = debond_arcs(points.angle[mine], br)
            self.w.writerow([step, load[0], load[1], ",".join(events), i,
                             float(br.mean()) if br.size else 0.0,
                             len(arcs), _fmt(arcs)])
        self.f.flush()

    def close(self) -> None:
        if self.f is not None:
            self.f.close()
