"""The edges a user reaches (issue 13): each defect found by trying the tool as a new user
would, with a test that fails on the code before the fix."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cli_helpers import COARSE, cli, env


def error_lines(res):
    return [ln for ln in res.stderr.splitlines() if ln.startswith("pfpetsc: error:")]


def one_clear_error(res, *fragments):
    """Exit 2, only `pfpetsc: error:` lines (no traceback), each fragment in them."""
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in res.stderr, res.stderr[-2000:]
    lines = error_lines(res)
    assert lines, res.stderr
    for f in fragments:
        assert any(f in ln for ln in lines), (f, lines)


# ----------------------------------------------------------------------- 1. the folder lock
def test_a_second_run_into_the_same_folder_is_refused_and_a_stale_lock_taken(tmp_path):
    out = tmp_path / "cc"
    first = subprocess.Popen([sys.executable, "-m", "pfpetsc.cli.main", "run", "--out",
                              str(out), "-q"] + COARSE, cwd=tmp_path, env=env(),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.time()
        while not (out / "history.csv").exists() and time.time() - t0 < 120:
            time.sleep(0.05)
        second = cli(["run", "--out", str(out), "--force"] + COARSE, tmp_path)
        one_clear_error(second, "another pfpetsc run is using this folder")
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    # the killed run's lock file is left behind, its lock is not: a new run takes it
    assert (out / ".pfpetsc.lock").exists()
    res = cli(["run", "--out", str(out), "--force", "-q", "--set",
               "loading.max_strain=0.002"] + COARSE, tmp_path)
    assert res.returncode == 0, res.stderr


# ------------------------------------------------------------------- 2. user meshes
def write_mesh(path, materials=("matrix", "fiber"), interface=True):
    """A square cell [0, 0.2]^2 with one fiber (or a hole) written by plain gmsh."""
    import gmsh
    gmsh.initialize(argv=[], readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("m")
        occ = gmsh.model.occ
        rect = occ.addRectangle(0, 0, 0, 0.2, 0.2)
        disk = occ.addDisk(0.1, 0.1, 0, 0.02, 0.02)
        if len(materials) == 1:              # a plate with a hole
            occ.cut([(2, rect)], [(2, disk)])
        else:
            occ.fragment([(2, rect)], [(2, disk)])
        occ.synchronize()
        surfs = [t for _, t in gmsh.model.getEntities(2)]
        areas = {s: occ.getMass(2, s) for s in surfs}
        fiber = min(surfs, key=areas.get) if len(materials) > 1 else None
        gmsh.model.addPhysicalGroup(2, [s for s in surfs if s != fiber], name=materials[0])
        if fiber is not None:
            gmsh.model.addPhysicalGroup(2, [fiber], name=materials[1])
        tol = 1e-5   # OCC's bounding boxes carry a margin
        for name, box in (("left", (-tol, -tol, -tol, tol, 0.2 + tol, tol)),
                          ("right", (0.2 - tol, -tol, -tol, 0.2 + tol, 0.2 + tol, tol)),
                          ("bottom", (-tol, -tol, -tol, 0.2 + tol, tol, tol)),
                          ("top", (-tol, 0.2 - tol, -tol, 0.2 + tol, 0.2 + tol, tol))):
            gmsh.model.addPhysicalGroup(1, [t for _, t in
                                            gmsh.model.getEntitiesInBoundingBox(*box, dim=1)],
                                        name=name)
        if interface and fiber is not None:
            gmsh.model.addPhysicalGroup(1, [abs(t) for _, t in gmsh.model.getBoundary(
                [(2, fiber)], oriented=False)], name="interface")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.01)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.003)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


MSH = ["--set", "geometry.kind=msh"]


def test_a_mesh_without_interface_runs_to_the_end(tmp_path):
    """A plate with a hole, matrix only, no interface group: a plain phase-field problem;
    it used to crash at the first field write."""
    write_mesh(tmp_path / "plate.msh", materials=("matrix",))
    res = cli(["run", "--out", "r", "-q"] + MSH + ["--set", "geometry.msh=plate.msh", "--set",
                                                   "loading.max_strain=0.004"], tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["completed"] and s["mesh"]["cohesive_cells"] == 0
    assert (tmp_path / "r" / "fields.h5").exists()


def test_mesh_materials_the_scene_does_not_define_are_found_before_the_numerics(tmp_path):
    write_mesh(tmp_path / "m.msh", materials=("epoxy", "carbon"))
    for cmd in ("run", "mesh"):
        res = cli([cmd, "--out", "r"] + MSH + ["--set", "geometry.msh=m.msh"], tmp_path)
        one_clear_error(res, "'epoxy', 'carbon' are not materials of the scene")
        assert not (tmp_path / "r").exists()


def test_a_mesh_without_interface_between_two_materials_warns(tmp_path):
    write_mesh(tmp_path / "m.msh", interface=False)
    res = cli(["mesh", "--out", "r"] + MSH + ["--set", "geometry.msh=m.msh"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "perfectly bonded" in res.stderr


def test_mesh_and_run_give_the_same_exit_status_for_a_bad_mesh(tmp_path):
    """An interface on the outer boundary: a MeshError once meshed, exit 2 for both."""
    write_mesh(tmp_path / "m.msh")
    import gmsh  # an interface group on the left edge instead of the circle
    gmsh.initialize(argv=[], readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.merge(str(tmp_path / "m.msh"))
        left = [t for d, t in gmsh.model.getPhysicalGroups(1)
                if gmsh.model.getPhysicalName(d, t) == "left"][0]
        gmsh.model.addPhysicalGroup(1, list(gmsh.model.getEntitiesForPhysicalGroup(1, left)),
                                    name="interface_bad")
        gmsh.write(str(tmp_path / "bad.msh"))
    finally:
        gmsh.finalize()
    codes = {}
    for cmd in ("run", "mesh"):
        res = cli([cmd, "--out", cmd] + MSH + ["--set", "geometry.msh=bad.msh"], tmp_path)
        one_clear_error(res, "outer boundary")
        codes[cmd] = res.returncode
    assert codes == {"run": 2, "mesh": 2}


# ----------------------------------------------------------------- 3. PETSc options
@pytest.mark.parametrize("opt, fragment", [
    (["-u_pc_type", "nosuchpc"], "-u_pc_type nosuchpc: unknown preconditioner"),
    (["-u_ksp_type", "nosuchksp"], "-u_ksp_type nosuchksp: unknown Krylov method"),
    (["-u_snes_max_it", "abc"], "-u_snes_max_it 'abc': not an integer"),
    (["-d_tao_type", "nosuch"], "-d_tao_type nosuch: unknown TAO solver"),
    (["-u_ksp_rtol", "x1"], "-u_ksp_rtol 'x1': not a number"),
])
def test_bad_petsc_option_values_give_one_line_and_write_nothing(tmp_path, opt, fragment):
    res = cli(["run", "--out", "r"] + COARSE + opt, tmp_path)
    one_clear_error(res, fragment)
    assert len(error_lines(res)) == 1 and not (tmp_path / "r").exists()


def test_unused_petsc_options_are_named_with_the_closest_known_one(tmp_path):
    res = cli(["run", "--out", "r", "--set", "loading.max_strain=0.002"] + COARSE +
              ["-u_ksp_tyep", "cg", "-u_energy_linesearh", "false"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "PETSc option -u_ksp_tyep was not used by any solver (did you mean -u_ksp_type?)" \
        in res.stderr
    assert "-u_energy_linesearh was not used by any solver (did you mean " \
        "-u_energy_linesearch?)" in res.stderr


# --------------------------------------------------------------------- 4. --out
def test_an_unusable_out_folder_is_refused_before_petsc(tmp_path):
    (tmp_path / "afile").write_text("x")
    res = cli(["run", "--out", "afile/sub"] + COARSE, tmp_path, timeout=30)
    one_clear_error(res, "is a file, not a folder")


def test_an_unwritable_parent_is_refused(tmp_path, monkeypatch):
    """(as root every folder is writable, so os.access is what says no here)"""
    from pfpetsc.cli import run_folder
    monkeypatch.setattr(run_folder.os, "access", lambda p, mode: False)
    _, problems = run_folder.out_dir_problems(str(tmp_path / "new" / "run"), False, False,
                                              "run")
    assert problems and "permission denied" in problems[0]


# ---------------------------------------------------------------- 5. large meshes
def test_an_enormous_mesh_is_refused_before_meshing_unless_allowed(tmp_path):
    res = cli(["mesh", "--out", "m", "--set", "mesh.h_fine=1e-6"], tmp_path, timeout=30)
    one_clear_error(res, "more than mesh.max_cells")
    assert not (tmp_path / "m").exists()


def test_the_cell_estimate_is_within_a_few_percent_of_gmsh(tmp_path):
    res = cli(["mesh", "--out", "m", "--json", "--set", "mesh.h_fine=0.0009"], tmp_path)
    assert res.returncode == 0, res.stderr
    cells = sum(json.loads((tmp_path / "m" / "mesh.json").read_text())["cells"].values())
    from pfpetsc.mesh.estimate import triangles
    est = triangles((0.0, 0.1, 0.0, 0.1), [(0.0, 0.0, 0.0125)], 0.0009, 0.005, 0.5, 1.2,
                    0.025, 0.0009)
    assert abs(est / cells - 1) < 0.03, (est, cells)


def test_ctrl_c_stops_gmsh(tmp_path):
    p = subprocess.Popen([sys.executable, "-m", "pfpetsc.cli.main", "mesh", "--out", "m",
                          "--set", "mesh.h_fine=0.00003", "--set", "mesh.max_cells=100000000"],
                         cwd=tmp_path, env=env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(4)   # well into the meshing (minutes without an interrupt)
    t0 = time.time()
    p.send_signal(signal.SIGINT)
    try:
        p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        pytest.fail("Ctrl-C did not stop gmsh within 30 s")
    assert time.time() - t0 < 30 and p.returncode != 0
    assert "Traceback" not in p.stderr.read()


# ----------------------------------------------------------- 6. --force, --restart
def test_force_removes_the_earlier_runs_outputs_and_nothing_else(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    for name in ("damage_kink.png", "damage_onset.png", "report.md", "history.csv"):
        (out / name).write_text("stale")
    (out / "notes.txt").write_text("mine")
    res = cli(["run", "--out", "r", "--force", "-q", "--set", "loading.max_strain=0.002"] +
              COARSE, tmp_path)
    assert res.returncode == 0, res.stderr
    names = set(os.listdir(out))
    assert "notes.txt" in names and "report.md" not in names
    assert not names & {"damage_kink.png", "damage_onset.png"}       # no such events now
    assert (out / "history.csv").read_text() != "stale"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("short")
    res = cli(["run", "--out", "r", "-q", "--set", "loading.max_strain=0.003"] + COARSE, d)
    assert res.returncode == 0, res.stderr
    return d


def copy_run(short_run, tmp_path):
    import shutil
    shutil.copytree(short_run / "r", tmp_path / "r")
    return tmp_path / "r"


def test_restart_may_not_change_the_physics(short_run, tmp_path):
    out = copy_run(short_run, tmp_path)
    before = sorted(os.listdir(out))
    res = cli(["run", "--out", "r", "--restart", "--set", "materials.matrix.E=3000"], tmp_path)
    one_clear_error(res, "--restart: materials.matrix.E = 3000.0 differs from the run's 2800.0")
    assert sorted(os.listdir(out)) == before


def test_restart_changes_are_written_to_scene_toml(short_run, tmp_path):
    out = copy_run(short_run, tmp_path)
    (out / "report.md").write_text("stale")
    res = cli(["run", "--out", "r", "--restart", "-q", "--set", "loading.max_strain=0.004"],
              tmp_path)
    assert res.returncode == 0, res.stderr
    assert "max_strain = 0.004" in (out / "scene.toml").read_text()
    assert not (out / "report.md").exists()
    assert "ignored" not in res.stderr       # a run's scene.toml earns no warnings
    # a later plain restart continues with what ran last
    res = cli(["run", "--out", "r", "--restart", "-q"], tmp_path)
    assert res.returncode == 0 and "max_strain = 0.004" in (out / "scene.toml").read_text()


# ------------------------------------------------------------ 8. damaged checkpoints
@pytest.mark.parametrize("damage", ["missing-dataset", "bad-json", "not-hdf5", "truncated"])
def test_a_damaged_checkpoint_gives_one_line_and_leaves_the_folder(short_run, tmp_path,
                                                                    damage):
    import h5py
    out = copy_run(short_run, tmp_path)
    path = out / "checkpoint" / "state.h5"
    if damage == "missing-dataset":
        with h5py.File(path, "a") as h5:
            del h5["arrays/broken"]
    elif damage == "bad-json":
        with h5py.File(path, "a") as h5:
            h5.attrs["run_state"] = "{not json"
    elif damage == "not-hdf5":
        path.write_text("garbage")
    else:
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    stamp = {p: os.path.getmtime(out / p) for p in os.listdir(out) if p != ".pfpetsc.lock"}
    res = cli(["run", "--out", "r", "--restart"], tmp_path, timeout=60)
    one_clear_error(res, "--restart:", "state.h5")
    assert {p: os.path.getmtime(out / p) for p in os.listdir(out)
            if p != ".pfpetsc.lock"} == stamp


# ------------------------------------------------------------------ 9. clearances
@pytest.mark.parametrize("sets, fragment", [
    (["geometry.angle=0", "geometry.distance=0.0875"], "from the right edge"),
    (["geometry.angle=0", "geometry.distance=0.0874999"], "comes 1e-07 mm from the right"),
    (["geometry.distance=0.025"], "touch (tangent)"),
])
def test_fibers_too_close_to_an_edge_or_each_other_are_refused(tmp_path, sets, fragment):
    res = cli(["mesh", "two-fibers", "--out", "m"] + [a for s in sets for a in ("--set", s)],
              tmp_path, timeout=30)
    one_clear_error(res, fragment)


def test_too_few_interface_elements_are_refused(tmp_path):
    res = cli(["mesh", "--out", "m", "--set", "mesh.h_fine=0.02", "--set",
               "mesh.h_coarse=0.05"], tmp_path, timeout=30)
    one_clear_error(res, "interface elements per quarter circle")


def test_two_fibers_on_the_default_scene_derive_their_symmetry(tmp_path):
    res = cli(["mesh", "--out", "m", "--set", "geometry.kind=two_fibers", "--set",
               "mesh.h_fine=0.002", "--set", "mesh.h_coarse=0.02"], tmp_path)
    assert res.returncode == 0, res.stderr


# ------------------------------------------------------- 10. a stop without debonding
def test_the_run_stops_on_the_stress_drop_without_a_debond(tmp_path):
    """A bonded fiber: the matrix cracks, the stress falls, and the run stops there (it used
    to go on to max_strain; and it located an onset that could not come, in steps of
    1e-5)."""
    res = cli(["run", "--out", "r", "-q", "--set", "interface.breakable=false", "--set",
               "mesh.h_fine=0.002", "--set", "mesh.h_coarse=0.01", "--set",
               "loading.max_strain=0.05"], tmp_path)
    assert res.returncode == 0, res.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["onset_stress"] is None and s["stop_reason"] == "stress_drop"
    assert s["steps"] < 60


# ----------------------------------------------------------- 13. Ambati's hybrid split
@pytest.mark.parametrize("split, grows", [("hybrid", False), ("spectral", True)])
def test_hybrid_split_grows_no_damage_where_psi_plus_is_below_psi_minus(split, grows):
    """An affine strain (-1, +1/4) eps: psi+ > 0 but psi+ < psi- everywhere. Ambati's
    hybrid model grows no damage there; the spectral split (psi+ drives) does."""
    from petsc4py import PETSc
    from pfpetsc.mesh.build import distribute_mesh
    from pfpetsc.problem.damage import DamageProblem
    from pfpetsc.problem.displacement import DisplacementProblem
    from scenes import UNIAXIAL, sets_per_unit_load
    from test_damage import bar_meshdata, bar_scene
    comm = PETSc.COMM_SELF
    lm = distribute_mesh(bar_meshdata(), comm)
    ev = lm.edge_vertices
    v = np.unique(np.concatenate([ev[k] for k in ("left", "right", "bottom", "top")]))
    x = lm.coords[v]
    sets = sets_per_unit_load([(v, 0, -x[:, 0]), (v, 1, 0.25 * x[:, 1])])
    sc = bar_scene("AT2", "history", split)
    P = DisplacementProblem(lm, sc, sets, UNIAXIAL, comm)
    D = DamageProblem(P, sc)
    P.set_load(4e-3)
    P.solve()
    D.solve()
    dmax = D.max_damage()
    assert (dmax > 1e-3) if grows else (dmax == 0.0), dmax


def test_driving_energy_is_psi_plus_but_where_hybrid_forbids_growth():
    from pfpetsc.physics import elasticity as el
    rng = np.random.default_rng(5)
    eps = rng.normal(scale=1e-3, size=(200, 3))
    lam, mu = el.lame(2800.0, 0.33)
    for split in el.SPLITS:
        drive = el.driving_energy(eps, lam, mu, split)
        pp = el.psi_plus(eps, lam, mu, split)
        if split != "hybrid":
            assert np.array_equal(drive, pp)
            continue
        _, _, spp, spm = el.bulk_response(eps, lam, mu, 1.0, "spectral")
        assert np.array_equal(drive, np.where(spp < spm, 0.0, spp))
        assert 0 < np.count_nonzero(drive == 0) < len(eps)    # both cases present


# ------------------------------------------------------------ 11. theta_d's definition
def test_debond_angle_is_the_semi_angle_of_the_largest_broken_arc():
    """Fiber 0 of two-fibers broken from -90 to 36 degrees read 36 (the distance from the
    pole on one side); by its definition, the semi-angle of the debond, it is 63."""
    from pfpetsc.problem.events import InterfacePoints, debond_angle
    ang = np.arange(-180.0, 180.0, 4.5)
    br = (ang >= -90.0) & (ang <= 36.0)
    p = InterfacePoints(ang, br, np.zeros(len(ang), int), np.zeros(len(ang)), None)
    assert debond_angle(p) == pytest.approx(63.0)
    # two debonds: the larger one counts; and per fiber
    br2 = br | ((ang >= 150.0) | (ang <= -170.0))
    p2 = InterfacePoints(np.concatenate([ang, ang]), np.concatenate([br2, br]),
                         np.repeat([0, 1], len(ang)), np.zeros(2 * len(ang)), None)
    assert debond_angle(p2, 0) == pytest.approx(63.0)
    assert debond_angle(p2, 1) == pytest.approx(63.0)
    # a quarter cell's arc 0..40 is mirrored to -40..40 (and its image at 180)
    q = ang[(ang >= 0) & (ang <= 90)]
    pq = InterfacePoints(q, q <= 40.0, np.zeros(len(q), int), np.zeros(len(q)),
                         np.array([[True, True]]))
    assert debond_angle(pq) == pytest.approx(q[q <= 40.0].max())


# ----------------------------------------------------------- 12. small inconsistencies
def test_the_left_pole_reads_180_degrees():
    """The half cell's left pole read -180 (atan2 of a negative zero)."""
    from petsc4py import PETSc
    from pfpetsc.problem.simulation import Simulation
    from scenes import params
    sim = Simulation(params(**{"geometry.symmetry": "half", "mesh.h_fine": 0.004,
                               "mesh.h_coarse": 0.02}), PETSc.COMM_SELF)
    ang, _ = sim.point_angles()
    assert ang.min() >= -1e-9 and ang.max() == pytest.approx(180.0)
    assert np.all(ang > -180.0)
