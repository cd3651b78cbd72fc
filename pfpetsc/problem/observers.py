"""The outputs of a run, each an observer the driver notifies.

Hooks (all optional; `run` is the driver: params, sim, state, out_dir, rank, restart):
- `on_start(run)`: before the first step (after a restart: with the restored state);
- `on_step(run, rec, events)`: every accepted step, with the names of the events of that
  step known at once (onset, kink);
- `on_event(run, rec, events)`: events of an earlier step known only later (the peak, when
  the stress has come down from it) or at the end (end, and the peak if it is the last
  step); `rec` is the record of the step they belong to;
- `on_end(run)`: after the last step, in the order of the observer list (the checkpoint
  before the summary, the summary before the plots that read it).

Adding an output is one new Observer in the list `run_scene` is given; the driver stays as
it is. `rec` (StepRecord) holds the history row, the interface points and the local field
arrays of its step.
"""
from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass


from ..output.history import HistoryWriter
from ..output.interface_csv import InterfaceWriter
from ..solvers.profiling import phase
from .events import InterfacePoints
from .loading import LOAD_COLUMNS


@dataclass
class StepRecord:
    step: int
    row: dict                   # the history.csv row
    points: InterfacePoints     # every interface point (all ranks)
    fiber_damage: object        # largest bulk damage around each fiber, or None
    payload: dict               # this rank's field arrays for the field outputs


def field_payload(sim) -> dict:
    """Local copies of what a field write needs, taken when the step is accepted (a write
    may come one step later, for the peak)."""
    d = sim.disp
    vf = {"displacement": d.V.vertex_values(d.u)}
    if sim.dmg is not None:
        vf["damage"] = sim.dmg.D.vertex_values(d.d)
    gn, gt, db, res = d.coh.response(d.u, d.d, d.broken, d.closed)
    nc = len(d.broken)
    ang, fib = sim.point_angles()
    points = {"x": d.coh.points[..., 0], "y": d.coh.points[..., 1],
              "angle_deg": ang.reshape(nc, 2),
              "gn": gn, "gt": gt, "tn": res.tn.reshape(nc, 2), "tt": res.tt.reshape(nc, 2),
              "dbar": db, "criterion": res.crit.reshape(nc, 2), "broken": d.broken.copy(),
              "closed": d.closed.copy(), "fiber": fib.reshape(nc, 2)[:, 0]}
    # per cohesive cell, scalars for ParaView (an (n, 2) array would show as a vector):
    # the broken fraction of its two points (0, 0.5, 1) and the means of the others
    iface = {"broken": d.broken.mean(axis=1), "tn": points["tn"].mean(axis=1),
             "tt": points["tt"].mean(axis=1), "gn": gn.mean(axis=1), "gt": gt.mean(axis=1)}
    return {"vertex": vf, "interface": iface, "points": points, "macro": d.macro_strain()}


def _open_writer(run, make):
    """A rank-0 CSV writer made by `make()`; its error (a damaged file of a restart, no
    permission) raised as OutputError on every rank."""
    from ..output.xdmf import OutputError
    w, err = None, ""
    with phase("output"):
        try:
            w = make()
        except (ValueError, OSError) as e:
            err = str(e)
    err = run.comm.tompi4py().bcast(err, root=0)
    if err:
        raise OutputError(err)
    return w


class Observer:
    def on_start(self, run) -> None:
        pass

    def on_step(self, run, rec: StepRecord, events: list) -> None:
        pass

    def on_event(self, run, rec: StepRecord, events: list) -> None:
        pass

    def on_end(self, run) -> None:
        pass


class HistoryObserver(Observer):
    """history.csv: one row per accepted step (rank 0)."""

    def on_start(self, run):
        self.w = _open_writer(run, lambda: HistoryWriter(
            os.path.join(run.out_dir, "history.csv"), run.rank,
            resume_step=run.state.step if run.restart else None))

    def on_step(self, run, rec, events):
        row = dict(rec.row)
        if "onset" not in events:       # the onset columns belong to the onset row
            row["onset_strain"] = row["onset_located"] = None
        with phase("output"):
            self.w(row)

    def on_end(self, run):
        self.w.close()


class SnapshotObserver(Observer):
    """An output written every `output.every` steps and at every event, once per step
    (an event of a step already written is added to it: `tag`)."""

    def on_start(self, run):
        self.every = run.params.output.every
        self.written: dict = {}         # step -> its event names

    def on_step(self, run, rec, events):
        if rec.step % self.every == 0 or events:
            self._once(run, rec, events)

    def on_event(self, run, rec, events):
        self._once(run, rec, events)

    def _once(self, run, rec, events):
        with phase("output"):
            if rec.step in self.written:
                if events:
                    self.written[rec.step] = self.written[rec.step] + list(events)
                    self.tag(run, rec, self.written[rec.step])
                return
            self.written[rec.step] = list(events)
            self.write(run, rec, list(events))

    def write(self, run, rec, events) -> None:
        raise NotImplementedError

    def tag(self, run, rec, events) -> None:
        pass


class InterfaceObserver(SnapshotObserver):
    """interface.csv: the state of every interface point at the written steps."""

    def on_start(self, run):
        super().on_start(run)
        with phase("output"):
            self.w = InterfaceWriter(run.sim.lm, os.path.join(run.out_dir, "interface.csv"),
                                     resume_step=run.state.step if run.restart else None)
        self.written = {s: [] for s in self.w.steps}

    def write(self, run, rec, events):
        self.w.write(rec.step, rec.row["strain_x"], rec.payload["points"])

    def on_end(self, run):
        self.w.close()


class FibersObserver(SnapshotObserver):
    """fibers.csv of an RVE (a packing's fibers, their images pooled): broken fraction and
    debonded arcs of every fiber at the written steps (output/fibers_csv.py)."""

    def on_start(self, run):
        super().on_start(run)
        from ..output.fibers_csv import FibersWriter
        ids = run.sim.lm.fiber_ids
        self.w = None if ids is None else _open_writer(run, lambda: FibersWriter(
            os.path.join(run.out_dir, "fibers.csv"), ids, run.rank,
            resume_step=run.state.step if run.restart else None))

    def write(self, run, rec, events):
        if self.w is not None:
            self.w.write(rec.step, [rec.row[c] for c in LOAD_COLUMNS[run.params.loading.path]],
                         rec.points, events)

    def on_end(self, run):
        if self.w is not None:
            self.w.close()


class FieldsObserver(SnapshotObserver):
    """mesh.xdmf/h5 (materials and regions, once) and, with output.fields, the field series
    fields.xdmf, fields_interface.xdmf, fields.h5 (each step carries step, stress_x and
    its event names)."""

    def on_start(self, run):
        super().on_start(run)
        from ..output.xdmf import FieldWriter, write_mesh
        self.fw = None
        prefix = os.path.join(run.out_dir, "fields")
        with phase("output"):
            if not run.restart:
                write_mesh(run.sim.lm, os.path.join(run.out_dir, "mesh"))
            if not run.params.output.fields:
                return
            kept = FieldWriter.written_through(run.sim.lm, prefix, run.state.step) \
                if run.restart else []
            self.fw = FieldWriter(run.sim.lm, prefix, resume=len(kept) if run.restart else None)
        self.index = {}
        for i, (st, ev) in enumerate(kept):
            self.index[st] = i
            self.written[st] = [e for e in ev.split(",") if e]

    def write(self, run, rec, events):
        if self.fw is None:
            return
        p = rec.payload
        self.index[rec.step] = self.fw.n_steps
        # the time of a step is its load parameter (strain_x, or gamma_xy under shear)
        self.fw.write(rec.row[LOAD_COLUMNS[run.params.loading.path][0]],
                      vertex_fields=p["vertex"],
                      interface_fields=p["interface"] if self.fw.has_interface else None,
                      attrs={"step": rec.step, "stress_x": rec.row["stress_x"],
                             "events": ",".join(events)}, macro=p["macro"])

    def tag(self, run, rec, events):
        if self.fw is not None:
            self.fw.tag(self.index[rec.step], {"events": ",".join(events)})

    def on_end(self, run):
        if self.fw is not None:
            self.fw.close()


class CheckpointObserver(Observer):
    """checkpoint/state.h5 every `output.checkpoint_every` steps and at the end."""

    def on_step(self, run, rec, events):
        if rec.step % run.params.output.checkpoint_every == 0:
            run.checkpoint()

    def on_end(self, run):
        run.checkpoint()


class SummaryObserver(Observer):
    """scene.toml (the scene as run, every key; a restart writes the values it continues
    with) at the start; summary.json at the end."""

    def on_start(self, run):
        if run.rank == 0:
            with open(os.path.join(run.out_dir, "scene.toml"), "w") as f:
                f.write(run.params.toml)
            # a restarted run's report.md is of the part before: pfpetsc report remakes it
            report = os.path.join(run.out_dir, "report.md")
            if run.restart and os.path.isfile(report):
                os.remove(report)

    def on_end(self, run):
        summary = run.summary()
        if run.rank == 0:
            with open(os.path.join(run.out_dir, "summary.json"), "w") as f:
                json.dump(summary, f, indent=2, default=float)


class ProgressObserver(Observer):
    """What the run prints (rank 0): the mesh, a line per accepted step, the final line;
    a stop before the end always, also in quiet mode."""

    def __init__(self, verbosity: int = 1):
        self.verbosity = verbosity

    def _say(self, run, text):
        if run.rank == 0 and self.verbosity > 0:
            print(text, flush=True)

    def on_start(self, run):
        if run.restart:
            self._say(run, f"pfpetsc run: restarting from step {run.state.step} (strain "
                           f"{run.state.load:.6g}) of {run.out_dir}")
        m = run.mesh_summary
        self._say(run, f"pfpetsc: {m['vertices']} vertices, {sum(m['cells'].values())} "
                       f"triangles, {m['cohesive_cells']} cohesive cells, dofs {m['dofs']}, "
                       f"{m['ranks']} rank(s)")

    def on_step(self, run, rec, events):
        r = rec.row
        wall = r["wall_time_s"]
        left = wall / max(run.state.load, 1e-300) * (run.params.loading.max_strain -
                                                     run.state.load)
        ex, sx = (r[c] for c in LOAD_COLUMNS[run.params.loading.path])
        self._say(run, f"step {rec.step:4d}  strain {ex:.4e}  stress "
                       f"{sx:9.4f}  stag {r['staggered']:4d}  broken "
                       f"{r['broken_fraction']:6.1%}  dmax {r['max_damage']:.3f}  t "
                       f"{wall:7.1f}s  left ~{left:6.0f}s"
                       + (f"  [{', '.join(events)}]" if events else ""))

    def on_end(self, run):
        s = run.summary()
        if run.rank == 0 and not s["completed"]:
            print(f"pfpetsc run: stopped: {run.stop_message}", file=sys.stderr, flush=True)
        on = s["onset_stress"]
        peak = s["peak_stress"]
        self._say(run, f"pfpetsc run: {s['steps']} steps, onset stress "
                       f"{'-' if on is None else f'{on:.4g} MPa'}, peak "
                       f"{'-' if peak is None else f'{peak:.4g}'} MPa at strain "
                       f"{s['peak_strain']:.4g}, debond {_deg(s['debond_angle_deg'])}, kink "
                       f"{_deg(s['kink_angle_deg'])}; {s['wall_time_s']:.1f} s; results in "
                       f"{run.out_dir}")


class OptionsObserver(Observer):
    """A warning (rank 0) naming every PETSc option that no solver has read, with the
    closest option that was read: after the first step (by then every solver has set
    itself up) and, for what is left, at the end."""

    def __init__(self, verbosity: int = 1):
        self.warned = set()
        self.verbosity = verbosity

    def _warn(self, run):
        from ..solvers.petsc_opts import unused_options
        left = [(n, near) for n, near in unused_options() if n not in self.warned]
        self.warned.update(n for n, _ in left)
        if run.rank == 0 and self.verbosity > 0:
            for n, near in left:
                hint = f" (did you mean -{near}?)" if near else ""
                print(f"pfpetsc: warning: PETSc option -{n} was not used by any solver{hint}",
                      file=sys.stderr, flush=True)

    def on_step(self, run, rec, events):
        if rec.step == run.first_step:
            self._warn(run)

    def on_end(self, run):
        self._warn(run)


def _deg(a):
    return "-" if a is None else f"{a:.1f} deg"


def standard_observers(verbosity: int = 1) -> list:
    """The outputs of every run, in the order they must end."""
    return [HistoryObserver(), InterfaceObserver(), FibersObserver(), FieldsObserver(),
            CheckpointObserver(), SummaryObserver(), ProgressObserver(verbosity),
            OptionsObserver(verbosity)]
