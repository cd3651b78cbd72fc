"""interface.csv: the state of every interface integration point at each written step.

One row per point and written step, in the natural numbering (cohesive cell of the
serial mesh, point 0/1 at its vertex pair a/a' or b/b'). Columns: step, strain_x, cell,
point, fiber, x, y, angle_deg (polar angle about the fiber centre from the load axis x),
gn, gt (normal and tangential gap, mm), tn, tt (tractions, MPa), dbar (mean bulk damage
of the two sides), criterion ((G_I/G_Ic)^2 + (G_II/G_IIc)^2), broken, closed.
"""
from __future__ import annotations

import numpy as np

from .gather import gather_cohesive_field
from .history import continued_csv, kept_rows

COLUMNS = ["step", "strain_x", "cell", "point", "fiber", "x", "y", "angle_deg", "gn", "gt",
           "tn", "tt", "dbar", "criterion", "broken", "closed"]
_PER_POINT = COLUMNS[5:]


class InterfaceWriter:
    def __init__(self, lm, path, resume_step: int | None = None):
        self.lm = lm
        self.rank = lm.comm.Get_rank()
        self.f = None
        self.active = lm.comm.allreduce(len(lm.coh)) > 0
        kept, err = [], ""
        if self.rank == 0 and self.active and resume_step is not None:
            try:
                kept = kept_rows(path, resume_step, COLUMNS)
            except ValueError as e:
                err = str(e)
        # the steps already in the file, on every rank (a restart's observers need them)
        err, steps = lm.comm.bcast((err, sorted({int(r["step"]) for r in kept})), root=0)
        if err:
            from .xdmf import OutputError
            raise OutputError(err)
        self.steps = steps
        if self.rank != 0 or not self.active:
            return
        self.f, self.w = continued_csv(path, COLUMNS, kept)

    def write(self, step: int, strain_x: float, point_fields: dict) -> None:
        """Collective. `point_fields[name]`: (nc, 2) local arrays for the names x, y,
        angle_deg, gn, gt, tn, tt, dbar, criterion, broken, closed; fiber (nc,)."""
        if not self.active:
            return
        stack = np.stack([np.asarray(point_fields[c], dtype=float).reshape(-1, 2)
                          for c in _PER_POINT], axis=1)        # (nc, ncol, 2)
        nc = stack.shape[0]
        fib = np.asarray(point_fields["fiber"], dtype=float).reshape(nc, 1)
        g = gather_cohesive_field(self.lm, np.concatenate([fib, stack.reshape(nc, 2 * len(_PER_POINT))],
                                                           axis=1))
        if self.f is None or g is None:
            return
        K = g.shape[0]
        vals = g[:, 1:].reshape(K, len(_PER_POINT), 2)
        for p in range(2):
            block = np.column_stack([np.full(K, step), np.full(K, strain_x), np.arange(K),
                                     np.full(K, p), g[:, 0], vals[:, :, p]])
            for row in block:
                self.w.writerow([int(row[0]), repr(float(row[1])), int(row[2]), int(row[3]),
                                 int(row[4])] + [f"{v:.10g}" for v in row[5:-2]]
                                + [int(row[-2]), int(row[-1])])
        self.f.flush()

    def close(self) -> None:
        if self.f:
            self.f.close()
            self.f = None
