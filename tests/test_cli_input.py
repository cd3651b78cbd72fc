"""Bad input to the `pfpetsc` command line: every kind exits 2 with a
`pfpetsc: error:` line naming the key or argument, no traceback, and writes
nothing.

Each case is a subprocess `python -m pfpetsc.cli.main ...` in its own fresh
folder.  None of these paths imports PETSc (validation comes first), so
each costs one Python start-up.  The wiring of valid input to the numerical
entry points is checked in-process with stand-ins for petsc4py and them.
"""
import json
import os
import subprocess
import sys
import types
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from pfpetsc.cli import main as cli

OUT = "out"


def snapshot(root: Path):
    """Everything under root: path -> (kind, bytes, mtime)."""
    snap = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.stat()
            snap[str(p.relative_to(root))] = (p.is_dir(), None if p.is_dir() else p.read_bytes(),
                                              st.st_mtime_ns)
    return snap


def run_cli(args, cwd, env=None):
    full_env = dict(os.environ, **(env or {}))
    for var in cli._RANK_VARS:           # as if not under mpirun, unless asked
        if not env or var not in env:
            full_env.pop(var, None)
    return subprocess.run([sys.executable, "-m", "pfpetsc.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, env=full_env, timeout=60)


# Setups of the working folder before the command.
def _nonempty_out(tmp):
    (tmp / OUT).mkdir()
    (tmp / OUT / "history.csv").write_text("step,strain\n")


def _out_is_file(tmp):
    (tmp / OUT).write_text("not a folder")


def _empty_run_dir(tmp):
    (tmp / "run").mkdir()


def _scene_dir(tmp):
    (tmp / "cells.toml").mkdir()


RUN = ["run", "--out", OUT]
TWO = ["run", "two-fibers", "--out", OUT]

# (id, command-line args, scene file text or None, setup or None, fragments
# that must appear in stderr).  "scene.toml" in args is the written file.
CASES = [
    # --- scene files: structure and names
    ("unknown-section", RUN + ["scene.toml"], "[geometri]\nradius = 0.01\n", None,
     ["geometri", "did you mean geometry"]),
    ("unknown-key", RUN + ["scene.toml"], "[geometry]\nfoo = 1\n", None, ["geometry.foo"]),
    ("misspelled-key", RUN + ["scene.toml"], "[geometry]\nraduis = 0.01\n", None,
     ["geometry.raduis", "did you mean geometry.radius"]),
    ("key-in-wrong-section", RUN + ["scene.toml"], "[mesh]\nradius = 0.01\n", None,
     ["mesh.radius", "geometry.radius"]),
    ("section-not-table", RUN + ["scene.toml"], "geometry = 3\n", None,
     ["geometry = 3", "table"]),
    ("name-not-string", RUN + ["scene.toml"], "name = 3\n", None, ["name = 3"]),
    ("material-key-without-material", RUN + ["scene.toml"], "[materials]\nE = 3000.0\n", None,
     ["materials.E"]),
    ("materials-missing-matrix", RUN + ["scene.toml"], "[materials.fiber]\nE = 1e5\n", None,
     ["materials.matrix", "missing"]),
    ("unknown-material", RUN + ["scene.toml"],
     "[materials.matrix]\n[materials.fiber]\n[materials.fibre]\nE = 1.0\nnu = 0.2\n", None,
     ["materials.fibre"]),
    ("toml-syntax-error", RUN + ["scene.toml"], "[geometry\nradius = 0.01\n", None,
     ["scene.toml", "TOML syntax error", "line 1"]),
    ("missing-scene-file", RUN + ["nope.toml"], None, None, ["nope.toml", "not found"]),
    ("scene-is-a-directory", RUN + ["cells.toml"], None, _scene_dir, ["cells.toml",
                                                                      "directory"]),
    ("unknown-builtin", RUN + ["single-fibre"], None, None,
     ["single-fibre", "single-fiber", "two-fibers"]),
    # --- types
    ("wrong-type", RUN + ["scene.toml"], '[geometry]\nradius = "big"\n', None,
     ["geometry.radius", "must be a number"]),
    ("bool-as-number", RUN + ["scene.toml"], "[materials.matrix]\nE = true\n[materials.fiber]\n",
     None, ["materials.matrix.E = true", "must be a number"]),
    ("float-for-int", RUN + ["scene.toml"], "[solver]\nstaggered_max_it = 10.5\n", None,
     ["solver.staggered_max_it", "integer"]),
    ("nan", RUN + ["--set", "mesh.h_fine=nan"], None, None, ["mesh.h_fine", "finite"]),
    # --- materials
    ("E-zero", RUN + ["--set", "materials.matrix.E=0"], None, None, ["materials.matrix.E = 0"]),
    ("E-negative", RUN + ["scene.toml"], "[materials.fiber]\nE = -5.0\n[materials.matrix]\n",
     None, ["materials.fiber.E = -5.0"]),
    ("nu-half", RUN + ["--set", "materials.matrix.nu=0.5"], None, None,
     ["materials.matrix.nu = 0.5", "-1 < nu < 0.5"]),
    ("nu-below-minus-one", RUN + ["--set", "materials.fiber.nu=-1.2"], None, None,
     ["materials.fiber.nu = -1.2"]),
    ("Gc-zero", RUN + ["--set", "materials.matrix.Gc=0"], None, None, ["materials.matrix.Gc"]),
    ("l-negative", RUN + ["--set", "materials.matrix.l=-0.001"], None, None,
     ["materials.matrix.l = -0.001"]),
    # --- mesh
    ("h-coarse-below-h-fine", RUN + ["--set", "mesh.h_coarse=0.0001"], None, None,
     ["mesh.h_coarse = 0.0001", "mesh.h_fine"]),
    ("h-interface-above-h-fine", RUN + ["--set", "mesh.h_interface=0.001"], None, None,
     ["mesh.h_interface"]),
    # --- geometry
    ("bad-symmetry", RUN + ["--set", "geometry.symmetry=eighth"], None, None,
     ["geometry.symmetry", '"quarter"']),
    ("two-fibers-not-full", TWO + ["--set", "geometry.symmetry=quarter"], None, None,
     ["geometry.symmetry", '"full"']),
    ("overlapping-fibers", TWO + ["--set", "geometry.distance=0.02"], None, None,
     ["geometry.distance", "overlap"]),
    ("fiber-outside-cell", TWO + ["--set", "geometry.distance=0.095", "--set", "geometry.angle=0"],
     None, None, ["geometry.distance", "from the right edge", "must stay at least"]),
    ("radius-ge-half-cell", RUN + ["--set", "geometry.radius=0.1"], None, None,
     ["geometry.radius = 0.1", "must stay at least"]),
    ("radius2-zero", TWO + ["--set", "geometry.radius2=0"], None, None, ["geometry.radius2"]),
    ("cell-negative-mesh-command", ["mesh", "--out", OUT, "--set", "geometry.cell=-1"], None, None,
     ["geometry.cell = -1"]),
    ("msh-missing-file", RUN + ["scene.toml"], '[geometry]\nkind = "msh"\nmsh = "missing.msh"\n',
     None, ["geometry.msh", "missing.msh", "not found"]),
    ("msh-without-path", RUN + ["--set", "geometry.kind=msh", "--set", "geometry.symmetry=full"],
     None, None, ["geometry.msh", "missing"]),
    # --- model
    ("bad-split", RUN + ["--set", "model.split=spectal"], None, None,
     ["model.split", 'did you mean "spectral"']),
    ("bad-damage", RUN + ["--set", "model.damage=AT3"], None, None, ["model.damage"]),
    ("AT1-with-history", RUN + ["--set", "model.damage=AT1"], None, None,
     ["model.irreversibility", "AT1", '"bounds"']),
    ("residual-stiffness-one", RUN + ["--set", "model.residual_stiffness=1"], None, None,
     ["model.residual_stiffness"]),
    # --- interface
    ("tough-side-invalid", RUN + ["--set", "interface.tough_side=up"], None, None,
     ["interface.tough_side", '"left"']),
    ("tough-factor-below-one", RUN + ["--set", "interface.tough_factor=0.5"], None, None,
     ["interface.tough_factor"]),
    ("tough-strength-below-one", RUN + ["--set", "interface.tough_strength_factor=0.9"], None,
     None, ["interface.tough_strength_factor = 0.9", ">= 1"]),
    ("weak-spot-factor-zero", RUN + ["--set", "interface.weak_spot_factor=0"], None, None,
     ["interface.weak_spot_factor = 0"]),
    ("offset-in-quarter-cell", RUN + ["--set", "geometry.offset_x=0.0005"], None, None,
     ["geometry.offset_x = 0.0005", '"quarter"', "symmetry lines"]),
    # --- loading
    ("negative-max-strain", RUN + ["--set", "loading.max_strain=-0.01"], None, None,
     ["loading.max_strain = -0.01"]),
    ("min-step-above-initial", RUN + ["--set", "loading.min_step=0.001"], None, None,
     ["loading.min_step", "loading.initial_step"]),
    ("initial-step-above-max-strain", RUN + ["--set", "loading.initial_step=0.05"], None, None,
     ["loading.initial_step", "loading.max_strain"]),
    ("max-step-below-initial", RUN + ["--set", "loading.max_step=1e-5"], None, None,
     ["loading.max_step"]),
    ("stop-drop-zero", RUN + ["--set", "loading.stop_drop=0"], None, None,
     ["loading.stop_drop = 0"]),
    ("stop-drop-above-one", RUN + ["--set", "loading.stop_drop=1.5"], None, None,
     ["loading.stop_drop"]),
    ("onset-tol-one", RUN + ["--set", "loading.onset_tol=1"], None, None, ["loading.onset_tol"]),
    # --- solver, output
    ("staggered-max-it-zero", RUN + ["--set", "solver.staggered_max_it=0"], None, None,
     ["solver.staggered_max_it = 0"]),
    ("overrelax-two", RUN + ["--set", "solver.overrelax=2"], None, None, ["solver.overrelax"]),
    ("bad-acceleration", RUN + ["--set", "solver.acceleration=aitken"], None, None,
     ["solver.acceleration"]),
    ("bad-petsc-key", RUN + ["scene.toml"], '[solver.petsc]\n"u-ksp-type" = "cg"\n', None,
     ["solver.petsc.u-ksp-type"]),
    ("petsc-value-table", RUN + ["scene.toml"], '[solver.petsc]\nu = { ksp_type = "cg" }\n', None,
     ["solver.petsc.u"]),
    ("output-every-zero", RUN + ["--set", "output.every=0"], None, None, ["output.every"]),
    # --- --set syntax
    ("override-no-equals", RUN + ["--set", "model.split"], None, None,
     ["--set model.split", "'='"]),
    ("override-unknown-key", RUN + ["--set", "geometry.raduis=0.01"], None, None,
     ["geometry.raduis", "nearest allowed: geometry.radius"]),
    ("override-no-section", RUN + ["--set", "radius=0.01"], None, None,
     ["--set radius=0.01", "section", "geometry.radius"]),
    ("override-unknown-section", RUN + ["--set", "geometri.radius=0.01"], None, None,
     ["geometri", "geometry"]),
    ("set-without-value", RUN + ["--set"], None, None, ["--set"]),
    ("all-problems-reported", RUN + ["--set", "materials.matrix.nu=0.6", "--set",
                                     "mesh.h_fine=-1"], None, None,
     ["materials.matrix.nu = 0.6", "mesh.h_fine = -1"]),
    # --- output folder
    ("out-not-empty", RUN, None, _nonempty_out, ["--out out", "not empty", "--force"]),
    ("out-is-a-file", RUN + ["--force"], None, _out_is_file, ["--out out", "not a folder"]),
    ("out-empty-string", ["run", "--out", ""], None, None, ["--out"]),
    ("restart-without-checkpoint", RUN + ["--restart"], None, None, ["--restart", "checkpoint"]),
    ("restart-without-checkpoint-in-dir", RUN + ["--restart"], None, _nonempty_out,
     ["--restart", "checkpoint"]),
    ("restart-with-force", RUN + ["--restart", "--force"], None, None, ["--restart", "--force"]),
    ("mesh-out-not-empty", ["mesh", "--out", OUT], None, _nonempty_out, ["--out out", "not empty"]),
    # --- command line
    ("unknown-flag", RUN + ["--frce"], None, None, ["--frce", "did you mean --force"]),
    ("flag-of-other-command", ["mesh", "--out", OUT, "--restart"], None, None, ["--restart"]),
    ("missing-out", ["run"], None, None, ["--out"]),
    ("stray-argument", RUN + ["single-fiber", "extra"], None, None, ["extra"]),
    ("bad-petsc-style-option", RUN + ["-u-ksp"], None, None, ["-u-ksp"]),
    ("own-option-not-bool", RUN + ["-u_energy_linesearch", "maybe"], None, None,
     ["-u_energy_linesearch 'maybe'", "true or false"]),
    ("own-option-not-int", RUN + ["-u_pc_rebuild_its", "abc", "-log_view"], None, None,
     ["-u_pc_rebuild_its 'abc'", "integer"]),
    ("own-option-not-positive", RUN + ["-u_atol_rel", "-1e-9"], None, None,
     ["-u_atol_rel '-1e-9'", "positive number"]),
    ("own-option-not-a-number", RUN + ["-u_atol_rel", "tight"], None, None,
     ["-u_atol_rel 'tight'", "positive number"]),
    ("own-option-negative", RUN + ["-u_forcing", "-0.5"], None, None,
     ["-u_forcing '-0.5'", "a number >= 0"]),
    ("petsc-real-nan", RUN + ["-u_ksp_rtol", "nan"], None, None,
     ["-u_ksp_rtol 'nan'", "finite number"]),
    ("own-option-in-scene", RUN + ["scene.toml"], '[solver.petsc]\nd_pc_rebuild_its = 2.5\n',
     None, ["-d_pc_rebuild_its '2.5'", "integer"]),
    ("scene-after-petsc-option", ["run", "-log_view", "two-fibers", "--out", OUT], None, None,
     ["two-fibers", "-log_view"]),
    ("quiet-and-verbose", RUN + ["-q", "-v"], None, None, ["-q", "-v"]),
    ("no-command", [], None, None, ["command"]),
    ("unknown-command", ["frob"], None, None, ["frob"]),
    ("scenes-with-petsc-option", ["scenes", "-log_view"], None, None, ["-log_view"]),
    ("report-empty-folder", ["report", "run"], None, _empty_run_dir,
     ["report run", "summary.json"]),
    ("report-missing-folder", ["report", "nothing"], None, None, ["report nothing"]),
]


def test_at_least_35_kinds():
    assert len({c[0] for c in CASES}) == len(CASES) >= 35


@pytest.fixture(scope="module")
def bad_input_results(tmp_path_factory):
    """Run every case once, a few at a time: the cases are independent
    subprocesses, so this only saves wall time.  id -> (folder, snapshot
    before, result)."""
    prepared = {}
    for case_id, args, scene, setup, _ in CASES:
        tmp = tmp_path_factory.mktemp(case_id)
        if scene is not None:
            (tmp / "scene.toml").write_text(scene)
        if setup is not None:
            setup(tmp)
        prepared[case_id] = (tmp, snapshot(tmp), args)
    with ThreadPoolExecutor(max_workers=2 * (os.cpu_count() or 1)) as pool:
        futures = {cid: pool.submit(run_cli, args, tmp) for cid, (tmp, _, args) in prepared.items()}
        return {cid: (prepared[cid][0], prepared[cid][1], f.result())
                for cid, f in futures.items()}


@pytest.mark.parametrize("case_id, setup, fragments", [(c[0], c[3], c[4]) for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_input(bad_input_results, case_id, setup, fragments):
    tmp_path, before, res = bad_input_results[case_id]
    err = res.stderr
    assert res.returncode == 2, (res.returncode, err)
    assert "pfpetsc: error:" in err
    assert "Traceback" not in err and "Traceback" not in res.stdout
    for frag in fragments:
        assert frag in err, (frag, err)
    assert snapshot(tmp_path) == before            # nothing written
    if setup is None:
        assert not (tmp_path / OUT).exists()


def test_only_rank_0_prints(tmp_path):
    args = RUN + ["--set", "materials.matrix.nu=0.6"]
    res = run_cli(args, tmp_path, env={"OMPI_COMM_WORLD_RANK": "1"})
    assert res.returncode == 2 and res.stderr == "" and res.stdout == ""
    res = run_cli(args, tmp_path, env={"PMI_RANK": "0"})
    assert res.returncode == 2 and "materials.matrix.nu" in res.stderr


def test_bad_input_imports_no_petsc(tmp_path):
    code = ("import sys; from pfpetsc.cli.main import main; "
            "rc = main(['run', '--out', 'o', '--set', 'model.split=x', '-u_ksp_type', 'cg']); "
            "print(rc, sorted(m for m in ('petsc4py', 'mpi4py', 'numpy') if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60)
    assert res.stdout.strip() == "2 []", res.stderr


def test_scenes_lists_the_builtins(tmp_path):
    res = run_cli(["scenes"], tmp_path)
    assert res.returncode == 0 and res.stderr == ""
    lines = res.stdout.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == ["rve-500", "rve-biaxial", "rve-shear",
                                              "rve-tension", "single-fiber", "single-fiber-at1",
                                              "single-fiber-half", "two-fibers"]
    assert all(len(ln.split()) > 2 for ln in lines)       # name and description
    assert list(tmp_path.iterdir()) == []


def test_help_exits_0(tmp_path):
    for args in (["--help"], ["run", "--help"], ["mesh", "--help"]):
        res = run_cli(args, tmp_path)
        assert res.returncode == 0 and "usage: pfpetsc" in res.stdout, args


def test_split_petsc_args():
    ours, petsc = cli.split_petsc_args(
        ["run", "s.toml", "--out", "o", "-v", "-u_ksp_type", "cg", "-log_view", "-vec_view",
         "-d_tao_max_it", "-1", "-u_ksp_rtol", "1e-8", "--set", "a.b=-1", "-q"])
    assert ours == ["run", "s.toml", "--out", "o", "-v", "--set", "a.b=-1", "-q"]
    assert petsc == ["-u_ksp_type", "cg", "-log_view", "-vec_view", "-d_tao_max_it", "-1",
                     "-u_ksp_rtol", "1e-8"]


# ------------------------------------------------------------------ valid input, in-process
@pytest.fixture
def fakes(monkeypatch):
    """Stand-ins for petsc4py and the numerical entry points, recording calls."""
    calls = []
    petsc4py = types.ModuleType("petsc4py")
    petsc4py.init = lambda args: calls.append(("init", list(args)))
    monkeypatch.setitem(sys.modules, "petsc4py", petsc4py)

    def module(name, fn_name, fn):
        m = types.ModuleType(name)
        setattr(m, fn_name, fn)
        monkeypatch.setitem(sys.modules, name, m)

    def run_scene(params, out_dir, restart=False, verbosity=1, extra_observers=()):
        calls.append(("run", params, out_dir, restart, verbosity))
        return 0

    def mesh_command(params, out_dir, write_json=False):
        calls.append(("mesh", params, out_dir, write_json))
        if params.mesh.h_fine == 0.0004:
            from pfpetsc.mesh.meshdata import MeshError
            raise MeshError("the mesh generator says no")
        return 0

    def make_report(out_dir, tile=1):
        calls.append(("report", out_dir) if tile == 1 else ("report", out_dir, tile))
        return 0

    module("pfpetsc.problem.run", "run_scene", run_scene)
    module("pfpetsc.problem.mesh_job", "mesh_command", mesh_command)
    module("pfpetsc.post.report", "make_report", make_report)
    sys.modules["pfpetsc.post.report"].PlotsObserver = object
    module("pfpetsc.solvers.petsc_opts", "option_value_problems", lambda: [])
    return calls


def test_run_wiring(tmp_path, monkeypatch, fakes, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("OMPI_COMM_WORLD_RANK", raising=False)
    (tmp_path / "s.toml").write_text('[solver.petsc]\nu_ksp_type = "gmres"\nlog_view = true\n'
                                     "[mesh]\nh_fine = 0.001\n")
    rc = cli.main(["run", "s.toml", "--out", "res", "-v", "-u_ksp_type", "cg"])
    assert rc == 0
    init, run = fakes
    # scene options first, command line after (it wins)
    assert init[1][1:] == ["-u_ksp_type", "gmres", "-log_view", "-u_ksp_type", "cg"]
    assert run[0] == "run" and run[1].mesh.h_fine == 0.001
    assert run[2] == tmp_path / "res" and run[3] is False and run[4] == 2
    # the CLI itself writes nothing but the run folder's lock
    assert [p.name for p in (tmp_path / "res").iterdir()] == [".pfpetsc.lock"]
    assert "pfpetsc: warning: mesh.h_fine = 0.001 does not resolve" in capsys.readouterr().err


def fake_checkpoint(folder):
    """A checkpoint that passes the command line's first look (format, run state, arrays)."""
    import h5py
    import numpy as np
    from pfpetsc.problem.state_format import CHECKPOINT_VERSION
    (folder / "checkpoint").mkdir(parents=True, exist_ok=True)
    with h5py.File(folder / "checkpoint" / "state.h5", "w") as h5:
        for k in ("u", "broken", "closed"):
            h5.create_dataset(f"arrays/{k}", data=np.zeros(3))
        h5.create_group("scalars").attrs["load"] = 0.0
        h5.attrs["mesh_counts"] = np.array([1, 1, 1])
        h5.attrs["run_state"] = json.dumps({"version": CHECKPOINT_VERSION, "state": {
            "step": 1, "load": 0.0, "energy": {}, "results": {}}})


def test_run_restart_and_quiet(tmp_path, monkeypatch, fakes, capsys):
    monkeypatch.chdir(tmp_path)
    fake_checkpoint(tmp_path / "res")
    rc = cli.main(["run", "--out", "res", "--restart", "-q", "--set", "mesh.h_fine=0.001"])
    assert rc == 0 and fakes[1][3] is True and fakes[1][4] == 0
    assert capsys.readouterr().err == ""               # -q: no warnings
    rc = cli.main(["run", "--out", "res", "--force"])   # non-empty, but forced
    assert rc == 0 and fakes[-1][3] is False and fakes[-1][4] == 1
    assert fakes[-1][1].name == "single-fiber"
    # --restart without SCENE continues with the run's saved scene
    from pfpetsc.scene import load_scene
    fake_checkpoint(tmp_path / "res")                   # --force removed the first one
    (tmp_path / "res" / "scene.toml").write_text(load_scene("two-fibers").to_toml())
    rc = cli.main(["run", "--out", "res", "--restart", "--set", "loading.max_strain=0.03"])
    assert rc == 0 and fakes[-1][1].name == "two-fibers"
    assert fakes[-1][1].loading.max_strain == 0.03


def test_mesh_wiring_and_mesh_error(tmp_path, monkeypatch, fakes, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["mesh", "two-fibers", "--out", "m", "--json"]) == 0
    assert fakes[1][0] == "mesh" and fakes[1][1].name == "two-fibers" and fakes[1][3] is True
    capsys.readouterr()
    assert cli.main(["mesh", "--out", "m", "--set", "mesh.h_fine=0.0004"]) == 2
    err = capsys.readouterr().err
    assert "pfpetsc: error: the mesh generator says no" in err and "Traceback" not in err


def test_report_wiring(tmp_path, monkeypatch, fakes):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "history.csv").write_text("step\n")
    assert cli.main(["report", "r"]) == 0
    assert fakes[-1] == ("report", tmp_path / "r")
