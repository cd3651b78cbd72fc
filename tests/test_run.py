"""The main job end to end on a coarse single-fiber cell: the failure sequence, 1 vs 2
ranks, restart from a checkpoint, and the files a run leaves (interface.csv, plots,
report)."""
import csv
import json
import os
import re

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from pfpetsc.output.history import read_history
from pfpetsc.post.report import PlotsObserver
from pfpetsc.problem.run import run_scene as _run_scene
from pfpetsc.scene import load_scene
from pfpetsc.scene.params import Params
from scenes import shared_dir

# h_fine = 0.003 mm is coarser than l = 0.0009 mm: the crack path is only roughly
# resolved, but every stage of the paper's sequence shows, in seconds.
COARSE = ["mesh.h_fine=0.003", "output.every=4", "output.checkpoint_every=3"]


def scene(*extra):
    return Params.from_scene(load_scene(None, COARSE + list(extra)))


def run_scene(params, out, **kw):
    """A run with every output of the command line (its plots too)."""
    return _run_scene(params, out, extra_observers=[PlotsObserver()], **kw)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The coarse benchmark on all ranks; on rank 0 alone (COMM_SELF); and split in two
    (stopped at the strain of the first run's step 12, then restarted to the end)."""
    comm = PETSc.COMM_WORLD
    base = shared_dir(tmp_path_factory, "runs")
    out = {k: os.path.join(base, k) for k in ("world", "self", "split")}
    assert run_scene(scene(), out["world"], verbosity=0) == 0
    if comm.getRank() == 0:
        assert run_scene(scene(), out["self"], verbosity=0, comm=PETSc.COMM_SELF) == 0
    comm.tompi4py().Barrier()
    stop = read_history(os.path.join(out["world"], "history.csv"))[11]["strain_x"] \
        if comm.getRank() == 0 else None
    stop = comm.tompi4py().bcast(stop, root=0)
    assert run_scene(scene(f"loading.max_strain={stop!r}"), out["split"], verbosity=0) == 0
    assert run_scene(scene(), out["split"], restart=True, verbosity=0) == 0
    return out


def _load(d):
    with open(os.path.join(d, "summary.json")) as f:
        return read_history(os.path.join(d, "history.csv")), json.load(f)


@pytest.mark.mpi
def test_single_fiber_shows_the_failure_sequence(runs):
    rows, s = _load(runs["world"])
    ev = s["events"]
    assert s["completed"] and s["stop_reason"] == "stress_drop"
    on = ev["onset"]
    # elastic stage: no interface failure, matrix damage well below 0.5
    assert all(r["broken_new"] == 0 and r["max_damage"] < 0.5 for r in rows[:on - 1])
    # abrupt debond: points break, the stress drops below the intact-branch onset stress
    assert rows[on - 1]["broken_new"] > 0
    assert s["onset_stress_after_drop"] < s["onset_stress"]
    assert 40.0 < s["onset_stress"] < 70.0
    assert 40.0 < s["debond_angle_deg"] < 75.0
    # kinking into the matrix at or after the onset, then matrix cracking: the stress
    # falls to a fraction of the peak
    assert ev["kink"] >= on and s["kink_angle_deg"] >= s["debond_angle_deg"] - 10.0
    assert rows[-1]["stress_x"] < 0.3 * s["peak_stress"]
    assert rows[-1]["max_damage"] > 0.95
    # nothing left unconverged, energy balance closes on stable steps
    assert all(r["converged"] == 1 for r in rows)
    assert s["energy_balance"]["stable_step_error_max"] < 1e-3
    # every energy line search met its curvature condition
    it = s["iterations"]
    assert it["u_linesearch_unresolved"] == 0
    assert it["u_linesearch_residuals"] >= it["u_steps_shortened"] >= 0
    # the peak memory is recorded (its value is checked in test_summary_memory)
    mem, cells = s["memory"], sum(s["mesh"]["cells"].values()) + s["mesh"]["cohesive_cells"]
    assert 0 < mem["peak_rss_mib_max_rank"] <= mem["peak_rss_mib_all_ranks"]
    assert mem["kib_per_cell"] == pytest.approx(mem["peak_rss_mib_all_ranks"] * 1024 / cells,
                                                rel=1e-3)


@pytest.mark.mpi
def test_one_and_two_ranks_agree(runs):
    comm = MPI.COMM_WORLD
    ok = None
    if comm.Get_rank() == 0:
        (r1, s1), (r2, s2) = _load(runs["self"]), _load(runs["world"])
        ok = (len(r1) == len(r2) and s1["events"] == s2["events"])
        if ok:
            a = np.array([[r["strain_x"], r["stress_x"]] for r in r1])
            b = np.array([[r["strain_x"], r["stress_x"]] for r in r2])
            # solver tolerances: SNES rtol/atol and the staggered tolerance 1e-4 on d
            ok = bool(np.allclose(a, b, rtol=1e-4, atol=1e-3 * np.abs(a[:, 1]).max()))
            ok = ok and abs(s1["onset_stress"] - s2["onset_stress"]) < 1e-4 * s2["onset_stress"]
            ok = ok and s1["debond_angle_deg"] == s2["debond_angle_deg"]
        if not ok:
            print("1 rank:", s1["events"], s1["onset_stress"], s1["debond_angle_deg"])
            print("2 ranks:", s2["events"], s2["onset_stress"], s2["debond_angle_deg"])
    assert comm.bcast(ok, root=0)


@pytest.mark.mpi
def test_restart_continues_the_same_run(runs):
    """Stopped after step 12 and restarted: the same steps, stresses and events as the
    run that went through (the checkpoint holds u, d, history, interface state, the
    step control and the external work)."""
    comm = MPI.COMM_WORLD
    (ra, sa), (rb, sb) = _load(runs["world"]), _load(runs["split"])
    assert [r["step"] for r in ra] == [r["step"] for r in rb]
    a = np.array([[r["strain_x"], r["stress_x"], r["external_work"]] for r in ra])
    b = np.array([[r["strain_x"], r["stress_x"], r["external_work"]] for r in rb])
    assert np.allclose(a, b, rtol=1e-9, atol=1e-12)
    assert sa["events"] == sb["events"]
    assert sa["debond_angle_deg"] == sb["debond_angle_deg"]
    if comm.Get_rank() == 0:
        import h5py
        with h5py.File(os.path.join(runs["split"], "fields.h5")) as h5:
            steps = sorted(int(h5["steps"][k].attrs["step"]) for k in h5["steps"])
        with h5py.File(os.path.join(runs["world"], "fields.h5")) as h5:
            ref = sorted(int(h5["steps"][k].attrs["step"]) for k in h5["steps"])
        assert steps == ref


@pytest.mark.mpi
def test_restart_refuses_another_mesh(runs, capsys):
    rc = run_scene(scene("mesh.h_fine=0.004"), runs["split"], restart=True, verbosity=0)
    assert rc == 2


@pytest.mark.mpi
def test_interface_csv_matches_the_law(runs):
    """Every written step has 2 rows per cohesive cell; intact opening points carry
    tn = kn gn with the coupled stiffness of their dbar, broken opening points no
    traction, closed points the penalty kn0 gn."""
    if MPI.COMM_WORLD.Get_rank() != 0:
        return
    _, s = _load(runs["world"])
    with open(os.path.join(runs["world"], "interface.csv")) as f:
        rows = list(csv.DictReader(f))
    K = s["mesh"]["cohesive_cells"]
    steps = sorted({int(r["step"]) for r in rows})
    assert len(rows) == 2 * K * len(steps)
    assert s["events"]["onset"] in steps and s["events"]["end"] in steps
    sc = s["scene"]["interface"]
    kn0 = sc["sigma_c"] ** 2 / (2 * sc["G_Ic"])
    g = np.array([[float(r[c]) for c in ("gn", "tn", "dbar", "broken", "closed")] for r in rows])
    gn, tn, dbar, br, cl = g.T
    intact_open = (br == 0) & (cl == 0)
    # gnc1_ratio = 1 in the default scene: no coupling, k = kn0 whatever dbar
    assert sc.get("gnc1_ratio", 1.0) == 1.0
    assert np.allclose(tn[intact_open], kn0 * gn[intact_open], rtol=1e-8, atol=1e-12)
    assert np.all(tn[(br == 1) & (cl == 0)] == 0.0)
    assert np.allclose(tn[cl == 1], kn0 * gn[cl == 1], rtol=1e-8, atol=1e-12)
    ang = np.array([float(r["angle_deg"]) for r in rows])
    assert ang.min() >= -1e-9 and ang.max() <= 90.0 + 1e-9   # quarter cell


@pytest.mark.mpi
def test_report_remakes_plots_and_a_lost_summary(runs, capsys):
    from pfpetsc.post.report import make_report
    comm = MPI.COMM_WORLD
    if comm.Get_rank() != 0:
        return
    d = runs["self"]
    for name in ("stress_strain.png", "damage_onset.png", "damage_kink.png", "damage_end.png"):
        assert os.path.getsize(os.path.join(d, name)) > 10_000, name
    with open(os.path.join(d, "summary.json")) as f:
        full = json.load(f)
    os.remove(os.path.join(d, "summary.json"))
    os.remove(os.path.join(d, "stress_strain.png"))
    assert make_report(d) == 0
    with open(os.path.join(d, "summary.json")) as f:
        rebuilt = json.load(f)
    assert rebuilt["onset_stress"] == pytest.approx(full["onset_stress"], rel=1e-12)
    assert rebuilt["peak_stress"] == pytest.approx(full["peak_stress"], rel=1e-12)
    assert os.path.getsize(os.path.join(d, "stress_strain.png")) > 10_000
    text = open(os.path.join(d, "report.md")).read()
    assert f"{full['peak_stress']:.2f}" in text


def test_kill_minus_9_and_restart_gives_the_same_summary(tmp_path):
    """A run killed with SIGKILL after its third checkpoint, then continued with
    --restart, ends with the summary of an uninterrupted run (everything but the wall
    times, the date and the memory)."""
    import signal
    import subprocess
    import sys
    import time
    exe = [sys.executable, "-m", "pfpetsc.cli.main", "run", "-q"] + \
        [a for kv in COARSE for a in ("--set", kv)]
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    subprocess.run(exe + ["--out", str(ref)], check=True, capture_output=True)
    p = subprocess.Popen(exe + ["--out", str(cut)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    ck = cut / "checkpoint" / "state.h5"
    t0 = time.time()
    while time.time() - t0 < 120:
        if ck.exists() and len(read_history(cut / "history.csv")) >= 10:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert not (cut / "summary.json").exists(), "the run ended before it was killed"
    r = subprocess.run(exe + ["--out", str(cut), "--restart"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with open(ref / "summary.json") as f:
        a = json.load(f)
    with open(cut / "summary.json") as f:
        b = json.load(f)
    for k in ("wall_time_s", "date", "time_per_phase", "memory"):   # measurements
        a.pop(k), b.pop(k)
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], float):
            assert b[k] == pytest.approx(a[k], rel=1e-9, abs=1e-12), k
        elif k == "energies":
            for e in a[k]:
                assert b[k][e] == pytest.approx(a[k][e], rel=1e-7, abs=1e-12), e
        else:
            assert b[k] == a[k], k
    ha, hb = read_history(ref / "history.csv"), read_history(cut / "history.csv")
    assert [r["step"] for r in ha] == [r["step"] for r in hb]
    assert np.allclose([r["stress_x"] for r in ha], [r["stress_x"] for r in hb], rtol=1e-9)


@pytest.mark.mpi
def test_at1_scene_separates_the_four_stages(tmp_path_factory):
    """single-fiber-at1, coarse: (1) elastic, no matrix damage at all (AT1 threshold);
    (2) abrupt debond with a stress drop; (3) further debonding under a rising load while
    damage nucleates at the debond tip; (4) the matrix crack, in a later step, drops the
    stress to a fraction of the peak."""
    out = os.path.join(shared_dir(tmp_path_factory, "at1"), "run")
    sc = Params.from_scene(load_scene("single-fiber-at1", ["mesh.h_fine=0.002",
                                                           "output.fields=false",
                                                           "output.plots=false"]))
    assert run_scene(sc, out, verbosity=0) == 0
    MPI.COMM_WORLD.Barrier()                       # rank 0 writes summary.json last
    rows, s = _load(out)
    ev = s["events"]
    on, kink = ev["onset"], ev["kink"]
    assert all(r["max_damage"] == 0.0 and r["broken_new"] == 0 for r in rows[:on - 1])
    assert rows[on - 1]["broken_new"] > 0
    assert rows[on - 1]["stress_x"] < s["onset_stress"]
    assert kink >= on + 2                          # the kink needs more load
    stage3 = rows[on:kink - 1]
    assert max(r["stress_x"] for r in stage3) > s["onset_stress"]
    assert rows[kink - 2]["broken_fraction"] > rows[on - 1]["broken_fraction"]
    assert 0.0 < rows[kink - 2]["max_damage"] < 1.0
    assert s["peak_stress"] > s["onset_stress"]
    assert rows[-1]["stress_x"] < 0.3 * s["peak_stress"]
    assert all(r["converged"] == 1 for r in rows)


@pytest.mark.mpi
@pytest.mark.parametrize("symmetry", ["quarter", "half"])
def test_debond_angle_of_a_set_broken_arc(symmetry):
    """theta_d = the semi-angle of the broken arc, completed by the cell's symmetry: a
    fully debonded fiber reads 180 in every cell, an arc broken up to 40 degrees from the
    pole its largest broken point's angle."""
    from pfpetsc.problem.events import debond_angle
    from pfpetsc.problem.simulation import Simulation
    sim = Simulation(scene(f"geometry.symmetry={symmetry}"))
    p = sim.interface_points()
    ang = p.angle
    p.broken[:] = False
    assert debond_angle(p) is None
    p.broken[:] = True
    assert debond_angle(p) == 180.0
    # broken up to 40 degrees from the right pole (points at |angle| < 40)
    p.broken[:] = np.abs(ang) < 40.0
    top = float(np.abs(ang)[np.abs(ang) < 40.0].max(initial=-1.0))
    assert 30.0 < top < 40.0
    assert debond_angle(p) == pytest.approx(top)


def test_debond_arc_centre_and_unfolded_kink_point():
    """Where on the fiber: the middle of the largest broken arc and the kink point's own
    polar angle (the folded angles cannot tell the upper left from the upper right)."""
    from pfpetsc.problem.events import InterfacePoints, _most_damaged, debond_arc, kink_angle
    ang = np.arange(-175.0, 180.0, 10.0)                 # a full fiber, no mirrors
    broken = (ang > 95.0) & (ang < 150.0)                # 105 ... 145: centre 125, semi 20
    damage = np.where(ang == 145.0, 1.0, 0.0)
    p = InterfacePoints(angle=ang, broken=broken, fiber=np.zeros_like(ang, int), damage=damage)
    semi, centre = debond_arc(p, 0)
    assert semi == pytest.approx(20.0) and centre == pytest.approx(125.0)
    assert _most_damaged(p, 0) == pytest.approx(145.0) and kink_angle(p, 0) == pytest.approx(35.0)
    # an arc across the negative x axis: its middle is 180, written in (-180, 180]
    p.broken = np.abs(ang) > 150.0
    semi, centre = debond_arc(p, 0)
    assert semi == pytest.approx(25.0) and centre == pytest.approx(180.0)


def test_a_fiber_whose_first_broken_point_shares_its_node_with_an_intact_one():
    """Two points at every node (one per neighbouring cohesive cell): one of them broken is
    a fiber's onset with a debond of zero width there (not yet a whole angle)."""
    from pfpetsc.problem.events import EventDetector, InterfacePoints, debond_arc
    ang = np.repeat(np.arange(-170.0, 180.0, 20.0), 2)
    broken = np.zeros(len(ang), bool)
    broken[2 * 4] = True                      # one of the two points at -90 degrees
    p = InterfacePoints(angle=ang, broken=broken, fiber=np.zeros(len(ang), int),
                        damage=np.zeros(len(ang)))
    assert debond_arc(p) is None
    det = EventDetector(1)
    det.update({"step": 1, "strain_x": 1e-3, "stress_x": 1.0, "broken_new": 1,
                "max_damage": 0.0}, p)
    f = det.r.fibers[0]
    assert f.onset_step == 1 and f.debond_angle_deg == 0.0 and f.debond_centre_deg == -90.0


def test_a_long_staggered_solve_prints_progress_lines(tmp_path, capsys, monkeypatch):
    """With the heartbeat's interval at 0 every damage update prints a progress line at the
    default verbosity, none with -q."""
    import pfpetsc.problem.run as run_mod
    monkeypatch.setattr(run_mod, "HEARTBEAT_S", 0.0)
    p = scene("loading.max_strain=0.004", "output.fields=false", "output.plots=false")
    for verbosity, out_dir in ((1, "o1"), (0, "o0")):
        assert _run_scene(p, tmp_path / out_dir, verbosity=verbosity) == 0
        out = capsys.readouterr().out
        if MPI.COMM_WORLD.Get_rank() != 0:
            continue
        lines = [ln for ln in out.splitlines() if "still iterating at load" in ln]
        if verbosity == 0:
            assert lines == [], out
        else:
            # at least one per accepted step's damage updates (solves of event location
            # and retries come on top)
            h = list(csv.DictReader(open(tmp_path / out_dir / "history.csv")))
            assert len(lines) >= sum(int(r["damage_its"]) for r in h), out
            assert all(re.search(r"\d+ staggered iterations?, last damage change", ln)
                       for ln in lines), out


def test_a_failed_step_is_retried_and_says_so(tmp_path, capsys, monkeypatch):
    """A step whose solve fails (here the third, once) is retried from the saved state with
    half the increment; at the default verbosity the run prints one line naming the load,
    the solver's reason and the new increment, and the summary counts the retry."""
    from pfpetsc.problem.simulation import Simulation
    from pfpetsc.solvers.petsc_opts import SolverError
    solve_at = Simulation.solve_at
    calls = []

    def flaky(self, load, stop=None):
        calls.append(load)
        if len(calls) == 3:
            raise SolverError("staggered loop", "max iterations", "made to fail once")
        return solve_at(self, load, stop)

    monkeypatch.setattr(Simulation, "solve_at", flaky)
    p = scene("loading.max_strain=0.004", "output.fields=false", "output.plots=false")
    assert _run_scene(p, tmp_path / "o", verbosity=1) == 0
    out = capsys.readouterr().out
    if MPI.COMM_WORLD.Get_rank() == 0:
        lines = [ln for ln in out.splitlines() if "retrying with increment" in ln]
        assert len(lines) == 1 and "max iterations" in lines[0], out
        assert f"step from {calls[1]:.6g} failed" in lines[0]      # the last accepted load
    s = json.load(open(tmp_path / "o" / "summary.json"))
    assert s["iterations"]["step_retries"] == 1
    assert calls[3] < calls[2]                     # the retry: a smaller increment
