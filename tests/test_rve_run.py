"""An RVE run end to end on a coarse 4-fiber periodic cell: 1 against 2 ranks, restart in
the middle, periodicity of the written fields, fibers.csv and the summary's RVE keys."""
import csv
import json
import os

import h5py
import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from pfpetsc.output.history import read_history
from pfpetsc.problem.run import run_scene
from pfpetsc.scene import load_scene
from pfpetsc.scene.params import Params
from scenes import shared_dir

# 4 fibers at Vf 0.4, h_fine = 1 um (coarser than l = 0.9 um): debond and matrix crack in
# a few seconds
SMALL = ["geometry.n_fibers=4", "geometry.vf=0.4", "geometry.seed=2", "mesh.h_fine=0.001",
         "mesh.h_coarse=0.002", "loading.max_strain=0.03", "loading.initial_step=2e-3",
         "loading.max_step=2e-3", "output.every=2", "output.checkpoint_every=4"]


def scene(*extra):
    return Params.from_scene(load_scene("rve-tension", SMALL + list(extra)))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """On all ranks; on each rank alone; and stopped at strain 0.01, then restarted."""
    comm = MPI.COMM_WORLD
    out = {k: shared_dir(tmp_path_factory, k) for k in ("world", "split")}
    out["self"] = os.path.join(out["world"] + "_self", str(comm.Get_rank()))
    assert run_scene(scene(), out["world"], verbosity=0) == 0
    assert run_scene(scene(), out["self"], verbosity=0, comm=PETSc.COMM_SELF) == 0
    assert run_scene(scene("loading.max_strain=0.01"), out["split"], verbosity=0) == 0
    assert run_scene(scene(), out["split"], restart=True, verbosity=0) == 0
    return out


def history(d):
    return read_history(os.path.join(d, "history.csv"))


@pytest.mark.mpi
def test_rve_fails_and_the_free_stresses_stay_zero(runs):
    rows = history(runs["world"])
    s = json.load(open(os.path.join(runs["world"], "summary.json")))
    assert s["onset_stress"] is not None and s["peak_stress"] >= s["onset_stress"]
    assert s["onset_fibers"], "the summary names the fibers that debond first"
    assert {e["packing_fiber"] for e in s["fibers"]} == set(range(4))
    assert s["mesh"]["packing"]["n_fibers"] == 4
    for r in rows:     # uniaxial: eps_yy and gamma_xy are solved, their stresses zero
        assert abs(r["stress_y"]) <= 1e-7 * max(abs(r["stress_x"]), 1.0)
        assert abs(r["stress_xy"]) <= 1e-7 * max(abs(r["stress_x"]), 1.0)
    assert rows[0]["strain_y"] < 0          # the Poisson contraction


@pytest.mark.mpi
def test_one_and_two_ranks_give_the_same_curve(runs):
    a, b = history(runs["world"]), history(runs["self"])
    assert [r["step"] for r in a] == [r["step"] for r in b]
    for ra, rb in zip(a, b):
        for k in ("strain_x", "strain_y", "stress_x", "broken_fraction"):
            assert ra[k] == pytest.approx(rb[k], rel=1e-5, abs=1e-6 * abs(rb["stress_x"]))
    fa = list(csv.DictReader(open(os.path.join(runs["world"], "fibers.csv"))))
    fb = list(csv.DictReader(open(os.path.join(runs["self"], "fibers.csv"))))
    assert [(r["step"], r["fiber"], r["arcs"]) for r in fa] == \
        [(r["step"], r["fiber"], r["arcs"]) for r in fb]
    assert [float(r["broken_fraction"]) for r in fa] == \
        pytest.approx([float(r["broken_fraction"]) for r in fb], abs=1e-12)


@pytest.mark.mpi
def test_restart_continues_the_same_path(runs):
    a, b = history(runs["world"]), history(runs["split"])
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert rb["stress_x"] == pytest.approx(ra["stress_x"], rel=1e-6, abs=1e-9)
        assert rb["strain_y"] == pytest.approx(ra["strain_y"], rel=1e-6, abs=1e-12)
    if MPI.COMM_WORLD.Get_rank() == 0:
        # the continued field series still describes the full (unfolded) cell
        import re
        with h5py.File(os.path.join(runs["split"], "fields.h5"), "r") as h5:
            n = len(h5["mesh/geometry"])
        text = open(os.path.join(runs["split"], "fields.xdmf")).read()
        dims = re.findall(r'Dimensions="(\d+) 2"[^>]*>fields.h5:/mesh/geometry', text)
        assert dims and all(int(d) == n for d in dims)


@pytest.mark.mpi
def test_written_fields_are_periodic(runs):
    """At every written step u - H x and the damage agree at the points of opposite edges
    (the fields are written on the full mesh, each seam point at its place)."""
    if MPI.COMM_WORLD.Get_rank():
        return
    rows = {int(r["step"]): r for r in history(runs["world"])}
    with h5py.File(os.path.join(runs["world"], "fields.h5"), "r") as h5:
        x = np.asarray(h5["mesh/geometry"])
        L = x.max(axis=0) - x.min(axis=0)
        edge = np.flatnonzero(np.any(np.abs(x - x.max(axis=0)) < 1e-12 * L, axis=1))
        images = [np.flatnonzero(x_match(x, b, L)) for b in edge]
        assert len(edge) > 20 and all(len(a) for a in images)
        steps = h5["steps"]
        assert len(steps) >= 3
        for k in steps:
            g = steps[k]
            r = rows[int(g.attrs["step"])]
            H = np.array([[r["strain_x"], 0.0], [r["strain_xy"], r["strain_y"]]])
            w = np.asarray(g["vertex/displacement"])[:, :2] - x @ H.T
            d = np.asarray(g["vertex/damage"]).reshape(len(x), -1)[:, 0]
            tol = 1e-9 * np.abs(w).max()
            # a split interface node on the seam has two points at each place (one per
            # side): one of the images is the same side
            for b, cand in zip(edge, images):
                assert any(np.linalg.norm(w[a] - w[b]) <= tol and abs(d[a] - d[b]) <= 1e-12
                           for a in cand), (k, x[b])


def x_match(x, b, L):
    """Points at the periodic image of point b's position (across either edge)."""
    d = x - x[b]
    d -= L * np.round(d / L)
    return (np.linalg.norm(d, axis=1) < 1e-9 * L.max()) & (np.arange(len(x)) != b)


@pytest.mark.mpi
def test_fibers_csv_lists_every_fiber_at_every_written_step(runs):
    if MPI.COMM_WORLD.Get_rank():
        return
    rows = list(csv.DictReader(open(os.path.join(runs["world"], "fibers.csv"))))
    steps = sorted({int(r["step"]) for r in rows})
    for st in steps:
        mine = [r for r in rows if int(r["step"]) == st]
        assert sorted(int(r["fiber"]) for r in mine) == [0, 1, 2, 3]
    last = [r for r in rows if int(r["step"]) == steps[-1]]
    assert any(float(r["broken_fraction"]) > 0 and int(r["arcs"]) >= 1 for r in last)
    for r in last:
        assert (int(r["arcs"]) == 0) == (float(r["broken_fraction"]) == 0)


@pytest.mark.mpi
def test_report_draws_the_tiled_cell(runs):
    if MPI.COMM_WORLD.Get_rank():
        return
    from pfpetsc.post.report import make_plots
    made = make_plots(runs["world"], tile=2)
    tiled = [p for p in made if p.endswith("_2x2.png")]
    assert any(p.endswith("damage_end_2x2.png") for p in tiled)
    assert all(os.path.getsize(p) > 10_000 for p in tiled)


@pytest.mark.mpi
def test_inexact_intermediate_solves_give_the_curve_of_exact_ones(runs, tmp_path_factory):
    """The fixture's run (default forcing: intermediate u-solves loosen the macro-strain
    loop and update the contact set once) against exact intermediate solves
    (-u_forcing 0), through the first debond: the same steps, staggered iterations and
    broken points, the curve to 1e-5 (measured 1.5e-7), with fewer Newton iterations
    (measured 133 against 172 on 1 and 2 ranks)."""
    out = shared_dir(tmp_path_factory, "exact_u")
    db = PETSc.Options()
    db["u_forcing"] = "0"
    try:
        assert run_scene(scene("loading.max_strain=0.022", "output.fields=false",
                               "output.plots=false"), out, verbosity=0) == 0
    finally:
        db.delValue("u_forcing")
    MPI.COMM_WORLD.Barrier()                # rank 0 writes summary.json last
    exact, loose = history(out), history(runs["world"])
    # the steps both took (the exact run's last one is cut at its max_strain)
    pairs = [(a, b) for a, b in zip(exact, loose)
             if b["strain_x"] == pytest.approx(a["strain_x"], rel=1e-7)]
    assert len(pairs) == len(exact) - 1 >= 12
    assert pairs[-1][0]["broken_fraction"] > 0         # the debond is among the steps
    for a, b in pairs:
        assert b["staggered"] == a["staggered"] and b["broken_fraction"] == a["broken_fraction"]
        assert b["stress_x"] == pytest.approx(a["stress_x"], rel=1e-5)
        assert b["strain_y"] == pytest.approx(a["strain_y"], rel=1e-5)
    newton = [sum(int(r["newton"]) for r in h) for h in zip(*pairs)]
    assert newton[1] < 0.85 * newton[0]
    s = json.load(open(os.path.join(out, "summary.json")))["iterations"]
    assert s["macro_passes"] > 0 and s["u_solves"] > s["macro_passes"]
