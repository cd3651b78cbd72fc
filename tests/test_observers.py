"""The run's outputs are observers: each one against what the run saw, a counting observer
added with no change to the driver, and the checkpoint's format version."""
import csv
import json
import os
import shutil
from collections import Counter

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

from pfpetsc.output.history import COLUMNS, read_history
from pfpetsc.post.report import PlotsObserver
from pfpetsc.problem.observers import (CheckpointObserver, HistoryObserver, Observer,
                                       ProgressObserver, standard_observers)
from pfpetsc.problem.run import run_scene
from pfpetsc.problem.state import CHECKPOINT_VERSION, RunState
from pfpetsc.scene import load_scene
from pfpetsc.scene.params import Params

# coarse: the whole sequence (onset, peak, kink) in a few seconds on one rank
COARSE = ["mesh.h_fine=0.004", "mesh.h_coarse=0.02", "output.every=4",
          "output.checkpoint_every=3"]
SELF = PETSc.COMM_SELF


def params(*extra):
    return Params.from_scene(load_scene(None, COARSE + list(extra)))


class Counting(Observer):
    """Counts every notification and keeps what it was shown."""

    def __init__(self):
        self.calls = Counter()
        self.rows, self.events = [], []

    def on_start(self, run):
        self.calls["start"] += 1
        self.restart = run.restart

    def on_step(self, run, rec, events):
        self.calls["step"] += 1
        self.rows.append(dict(rec.row))
        self.events += [(e, rec.step) for e in events]

    def on_event(self, run, rec, events):
        self.calls["event"] += 1
        self.events += [(e, rec.step) for e in events]

    def on_end(self, run):
        self.calls["end"] += 1


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("obs") / "run")
    counting = Counting()
    rc = run_scene(params(), out, verbosity=0, comm=SELF,
                   extra_observers=[PlotsObserver(), counting])
    assert rc == 0
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    return out, counting, summary


def written_steps(summary, counting, every=4):
    """The steps every snapshot output holds: every `every` steps and every step an event
    was reported for (a peak is reported whenever the stress comes down from a maximum,
    so earlier, lower peaks are written too)."""
    steps = summary["steps"]
    return sorted({s for s in range(1, steps + 1) if s % every == 0}
                  | {step for _, step in counting.events})


def test_a_counting_observer_sees_every_step_and_every_event(run):
    out, c, s = run
    assert c.calls["start"] == c.calls["end"] == 1 and not c.restart
    assert [int(r["step"]) for r in c.rows] == list(range(1, s["steps"] + 1))
    seen = {}
    for name, step in c.events:
        seen[name] = step               # the last report of each: a peak may move on
    assert seen == s["events"]
    assert set(s["events"]) == {"onset", "peak", "kink", "end"}


def test_history_observer_writes_every_row_it_was_given(run):
    out, c, s = run
    rows = read_history(os.path.join(out, "history.csv"))
    with open(os.path.join(out, "history.csv"), newline="") as f:
        assert next(csv.reader(f)) == COLUMNS
    assert len(rows) == len(c.rows) == s["steps"]
    for r, seen in zip(rows, c.rows):
        for k in ("strain_x", "stress_x", "external_work", "max_damage", "staggered"):
            assert r[k] == float(seen[k]), k
    # the reported maximum damage is clipped at its bound (the AT2 solve overshoots 1)
    assert max(r["max_damage"] for r in rows) <= 1.0
    # the peak event is the step that holds the peak strain
    k = s["events"]["peak"]
    assert rows[k - 2]["strain_x"] < s["peak_strain"] <= rows[k - 1]["strain_x"] * (1 + 1e-12)
    onset = s["events"]["onset"]
    # the onset columns are filled on the onset row only
    assert [r["step"] for r in rows if r["onset_strain"] is not None] == [onset]
    assert rows[onset - 1]["onset_strain"] == s["onset_strain"]
    assert rows[onset - 1]["onset_located"] == float(s["onset_located"])


def test_interface_observer_writes_the_snapshot_steps(run):
    out, c, s = run
    with open(os.path.join(out, "interface.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    steps = sorted({int(r["step"]) for r in rows})
    assert steps == written_steps(s, c)
    assert len(rows) == 2 * s["mesh"]["cohesive_cells"] * len(steps)


def test_fields_observer_writes_the_snapshot_steps_with_their_events(run):
    out, c, s = run
    with h5py.File(os.path.join(out, "fields.h5"), "r") as h5:
        st = h5["steps"]
        attrs = [(int(st[k].attrs["step"]), str(st[k].attrs["events"])) for k in
                 sorted(st, key=int)]
    assert sorted(a for a, _ in attrs) == written_steps(s, c)
    assert len({a for a, _ in attrs}) == len(attrs)            # each step once
    tagged = {}
    for step, ev in sorted(attrs):
        for e in filter(None, ev.split(",")):
            tagged[e] = step            # the last write of each event is its step
    assert tagged == s["events"]
    # interface fields are scalars per cohesive cell (ParaView shows them as such)
    with h5py.File(os.path.join(out, "fields.h5"), "r") as h5:
        last = h5["steps"][str(len(attrs) - 1)]["interface"]
        assert all(last[n].ndim == 1 for n in last)
        assert set(np.unique(last["broken"][...])) <= {0.0, 0.5, 1.0}
    for name in ("mesh.xdmf", "mesh.h5", "fields.xdmf", "fields_interface.xdmf"):
        assert os.path.isfile(os.path.join(out, name)), name


def test_checkpoint_observer_writes_the_final_run_state(run):
    out, _, s = run
    with h5py.File(os.path.join(out, "checkpoint", "state.h5"), "r") as h5:
        state = RunState.from_json(h5.attrs["run_state"])
        assert set(h5["arrays"]) == {"u", "d", "d_prev", "history", "broken", "closed",
                                     "free_strain"}
    assert state.step == s["steps"]
    assert state.results.events == s["events"]
    assert state.results.theta_d == s["debond_angle_deg"]
    assert json.loads(h5py.File(os.path.join(out, "checkpoint", "state.h5"), "r")
                      .attrs["run_state"])["version"] == CHECKPOINT_VERSION


def test_summary_observer_writes_scene_toml_and_the_per_fiber_results(run):
    out, _, s = run
    p = params()
    assert open(os.path.join(out, "scene.toml")).read() == p.toml
    assert s["scene"] == p.echo()
    (f0,) = s["fibers"]
    assert (f0["onset_step"], f0["debond_angle_deg"]) == (s["events"]["onset"],
                                                          s["debond_angle_deg"])
    assert (f0["kink_step"], f0["kink_angle_deg"]) == (s["events"]["kink"],
                                                       s["kink_angle_deg"])
    assert (f0["x"], f0["y"], f0["radius"]) == (0.0, 0.0, 0.0125)


def test_plots_observer_makes_the_plots(run):
    out, _, s = run
    for name in ["stress_strain.png"] + [f"damage_{e}.png" for e in s["events"]]:
        assert os.path.getsize(os.path.join(out, name)) > 10_000, name


def test_progress_observer_alone_prints_and_writes_nothing(tmp_path, capsys):
    """A run with the progress observer only: a line per step between the mesh line and
    the final line, and no file at all (every output is an observer)."""
    out = tmp_path / "p"
    assert run_scene(params("loading.max_strain=0.004"), out, comm=SELF,
                     observers=[ProgressObserver(1)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("pfpetsc: ") and "cohesive cells" in lines[0]
    assert all(ln.startswith("step ") for ln in lines[1:-1]) and len(lines) > 4
    assert lines[-1].startswith("pfpetsc run: ") and "steps" in lines[-1]
    assert os.listdir(out) == []


def test_a_checkpoint_of_another_format_version_is_refused(run, tmp_path, capsys):
    out, _, _ = run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    path = copy / "checkpoint" / "state.h5"
    with h5py.File(path, "a") as h5:
        doc = json.loads(h5.attrs["run_state"])
        doc["version"] = CHECKPOINT_VERSION + 1
        h5.attrs["run_state"] = json.dumps(doc)
    before = sorted(os.listdir(copy))
    rc = run_scene(params("loading.max_strain=0.04"), copy, restart=True, comm=SELF)
    assert rc == 2
    err = capsys.readouterr().err
    assert "cannot restart" in err and f"version {CHECKPOINT_VERSION + 1}" in err
    assert sorted(os.listdir(copy)) == before
    # and the version 1 layout (the loop dict of earlier pfpetsc)
    with h5py.File(path, "a") as h5:
        del h5.attrs["run_state"]
        h5.attrs["loop"] = "{}"
    assert run_scene(params(), copy, restart=True, comm=SELF) == 2
    assert "format version 1" in capsys.readouterr().err


def test_a_restart_continues_the_observers_outputs(run, tmp_path):
    """Stopped after step 10 and restarted: history, interface.csv and fields hold the same
    steps as the uninterrupted run."""
    out, c, s = run
    cut = tmp_path / "cut"
    stop = read_history(os.path.join(out, "history.csv"))[9]["strain_x"]
    assert run_scene(params(f"loading.max_strain={stop!r}"), cut, verbosity=0, comm=SELF) == 0
    counting = Counting()
    assert run_scene(params(), cut, restart=True, verbosity=0, comm=SELF,
                     extra_observers=[counting]) == 0
    assert counting.restart and counting.rows[0]["step"] == 11
    a = read_history(os.path.join(out, "history.csv"))
    b = read_history(cut / "history.csv")
    assert [r["step"] for r in a] == [r["step"] for r in b]
    assert np.allclose([r["stress_x"] for r in a], [r["stress_x"] for r in b], rtol=1e-9)
    with open(cut / "interface.csv", newline="") as f:
        steps = sorted({int(r["step"]) for r in csv.DictReader(f)})
    # the uninterrupted run's steps, and the end of the first part (an event of its own)
    assert set(written_steps(s, c)) <= set(steps) <= set(written_steps(s, c)) | {10}


def test_standard_observers_end_in_a_safe_order():
    """The checkpoint is written before the summary, the summary before what reads it."""
    names = [type(o).__name__ for o in standard_observers()]
    assert names.index("CheckpointObserver") < names.index("SummaryObserver") < \
        names.index("ProgressObserver")
    assert isinstance(standard_observers()[0], HistoryObserver)
    assert any(isinstance(o, CheckpointObserver) for o in standard_observers())
