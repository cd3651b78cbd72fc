"""Scene loading, defaults, overrides and validation (pfpetsc.scene).

All in-process and stdlib-only: no PETSc, no mesh.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from pfpetsc.scene import (Scene, SceneError, builtin_names, list_scenes, load_scene,
                           parse_value, scene_from_dict)
from pfpetsc.scene import schema

ROOT = Path(__file__).resolve().parent.parent
BUILTINS = ["rve-500", "rve-biaxial", "rve-shear", "rve-tension", "single-fiber",
            "single-fiber-at1", "single-fiber-half", "two-fibers"]

# The key names scripts rely on (the scene schema of the brief), per section.
REQUIRED_KEYS = {
    "geometry": {"kind", "radius", "cell", "symmetry", "distance", "angle", "radius2",
                 "offset_x", "vf", "n_fibers", "radius_std", "min_gap", "seed", "fibers",
                 "tile", "shift", "msh"},
    "mesh": {"h_fine", "h_coarse", "h_interface", "fine_band", "fine_strip", "grading",
             "max_cells"},
    "interface": {"sigma_c", "G_Ic", "tau_c", "G_IIc", "gnc1_ratio", "gtc1_ratio", "breakable",
                  "tough_side", "tough_factor", "tough_strength_factor", "weak_spot_deg",
                  "weak_spot_factor"},
    "model": {"split", "damage", "irreversibility", "residual_stiffness"},
    "loading": {"max_strain", "control", "dissipation_step", "dissipation_balance", "path",
                "biaxial_ratio", "initial_step", "min_step", "max_step", "stop_drop", "onset_refine",
                "onset_tol"},
    "solver": {"staggered_max_it", "staggered_tol", "acceleration", "overrelax",
               "anderson_depth", "petsc"},
    "output": {"every", "checkpoint_every", "fields", "plots"},
}
MATERIAL_KEYS = {"E", "nu", "Gc", "l", "fracture"}

# The paper's values (Table 1) and the documented defaults.
PAPER = {
    "geometry.kind": "single_fiber", "geometry.radius": 0.0125, "geometry.cell": 0.2,
    "geometry.symmetry": "quarter", "geometry.offset_x": 0.0,
    "mesh.h_fine": 0.00045, "mesh.h_coarse": 0.005, "mesh.h_interface": 0.00045,
    "mesh.fine_band": 0.5, "mesh.fine_strip": 1.2, "mesh.grading": 0.025,
    "materials.matrix.E": 2800.0, "materials.matrix.nu": 0.33, "materials.matrix.Gc": 0.016,
    "materials.matrix.l": 0.0009, "materials.matrix.fracture": True,
    "materials.fiber.E": 201000.0, "materials.fiber.nu": 0.22, "materials.fiber.Gc": 16.0,
    "materials.fiber.l": 0.39, "materials.fiber.fracture": False,
    "interface.sigma_c": 75.0, "interface.G_Ic": 0.002, "interface.tau_c": 90.0,
    "interface.G_IIc": 0.008, "interface.gnc1_ratio": 1.0, "interface.gtc1_ratio": 1.0,
    "interface.breakable": True, "interface.tough_side": "none", "interface.tough_factor": 1.0,
    "interface.tough_strength_factor": 1.0, "interface.weak_spot_deg": 0.0,
    "interface.weak_spot_factor": 1.0,
    "model.split": "spectral", "model.damage": "AT2", "model.irreversibility": "history",
    "model.residual_stiffness": 1e-6,
    "loading.max_strain": 0.03, "loading.biaxial_ratio": 0.0, "loading.initial_step": 2e-4,
    "loading.min_step": 1e-7, "loading.max_step": 1e-3, "loading.stop_drop": 0.7,
    "loading.onset_refine": True, "loading.onset_tol": 1e-3, "loading.dissipation_step": 0.02,
    "loading.dissipation_balance": 0.001,
    "solver.staggered_max_it": 2000, "solver.staggered_tol": 1e-3, "solver.acceleration": "anderson",
    "solver.overrelax": 1.4, "solver.anderson_depth": 5, "solver.petsc": {},
    "output.every": 10, "output.checkpoint_every": 5, "output.fields": True,
    "output.plots": True,
}


def write(tmp_path, text, name="scene.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def problems_of(*args, **kw):
    with pytest.raises(SceneError) as info:
        load_scene(*args, **kw)
    return info.value.problems


# ------------------------------------------------------------------ built-ins
def test_list_scenes_has_the_builtins():
    rows = list_scenes()
    assert [n for n, _ in rows] == BUILTINS
    for name, desc in rows:
        assert desc and "\n" not in desc, name
    assert builtin_names() == BUILTINS


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_loads_validates_and_is_complete(name):
    s = load_scene(name)
    assert isinstance(s, Scene)
    assert s.name == name and s.source == f"builtin:{name}"
    assert s.description
    assert s.warnings == []
    for sec, keys in REQUIRED_KEYS.items():
        assert set(s.data[sec]) == keys, sec
    assert set(s.data["materials"]) == {"matrix", "fiber"}
    for m in s.data["materials"].values():
        assert set(m) == MATERIAL_KEYS
    assert json.loads(json.dumps(s.to_dict())) == s.data


def test_default_scene_is_single_fiber_with_paper_values():
    s = load_scene()
    assert s.name == "single-fiber"
    assert load_scene(None).data == load_scene("single-fiber").data
    for dotted, value in PAPER.items():
        assert s.get(dotted) == value, dotted


def test_builtin_single_fiber_equals_schema_defaults(tmp_path):
    """An empty scene gets exactly the built-in default's data: the built-in
    file and the schema defaults agree."""
    s = load_scene(write(tmp_path, 'name = "single-fiber"\n'))
    d = load_scene("single-fiber").data
    assert {k: v for k, v in s.data.items() if k != "description"} == \
        {k: v for k, v in d.items() if k != "description"}


def test_half_and_two_fiber_builtins():
    h = load_scene("single-fiber-half")
    assert h.get("geometry.symmetry") == "half"
    assert h.get("interface.weak_spot_deg") == 3.0
    assert h.get("interface.weak_spot_factor") == 0.99
    assert h.get("interface.tough_side") == "none"
    assert "debond" in h.description.lower()
    t = load_scene("two-fibers")
    assert t.get("geometry.kind") == "two_fibers" and t.get("geometry.symmetry") == "full"
    assert t.get("geometry.distance") == pytest.approx(2.116 * t.get("geometry.radius"))
    assert t.get("geometry.angle") == 45.0
    assert t.get("geometry.radius2") == t.get("geometry.radius")
    assert t.get("mesh.h_coarse") > load_scene().get("mesh.h_coarse")


def test_required_key_names_exist_in_the_schema():
    for sec, keys in REQUIRED_KEYS.items():
        declared = set(schema.SECTIONS[sec]) | ({"petsc"} if sec == "solver" else set())
        assert declared == keys, sec
    assert set(schema.MATERIAL_KEYS) == MATERIAL_KEYS
    assert set(schema.TOP_KEYS) == {"name", "description"}


# ------------------------------------------------------------------ defaults
def test_defaults_are_filled(tmp_path):
    s = load_scene(write(tmp_path, "[geometry]\nradius = 0.01\n"))
    assert s.name == "scene"                      # the file's stem
    assert s.description == ""
    assert s.get("geometry.radius") == 0.01
    assert s.get("geometry.radius2") == 0.01      # default: radius
    assert s.get("mesh.grading") == pytest.approx(0.02)   # default: 2 * radius
    assert s.get("mesh.h_interface") == s.get("mesh.h_fine")
    assert s.get("geometry.symmetry") == "quarter"
    assert s.get("geometry.msh") == ""
    for dotted, value in PAPER.items():
        if dotted not in ("geometry.radius", "mesh.grading"):
            assert s.get(dotted) == value, dotted


def test_symmetry_default_depends_on_kind(tmp_path):
    s = load_scene(write(tmp_path, '[geometry]\nkind = "two_fibers"\n'))
    assert s.get("geometry.symmetry") == "full"


def test_int_accepted_for_float_and_stored_as_float(tmp_path):
    s = load_scene(write(tmp_path, "[materials.matrix]\nE = 3000\n[materials.fiber]\n"))
    assert s.get("materials.matrix.E") == 3000.0
    assert isinstance(s.get("materials.matrix.E"), float)
    # an empty material table takes the paper's values
    assert s.get("materials.fiber.E") == 201000.0
    assert s.get("materials.matrix.nu") == 0.33


def test_materials_given_must_include_matrix_and_fiber_for_generated_cells(tmp_path):
    probs = problems_of(write(tmp_path, "[materials.matrix]\nE = 3000\n"))
    assert any(p.startswith("materials.fiber: missing") for p in probs)
    probs = problems_of(write(tmp_path, "[materials.fibre]\nE = 3000\n"))
    assert any(p.startswith("materials.matrix: missing") for p in probs)
    assert any("materials.fibre" in p and "did you mean materials.fiber" in p for p in probs)


def test_set_material_key_without_materials_table_keeps_the_others(tmp_path):
    s = load_scene(write(tmp_path, "[geometry]\nradius = 0.01\n"),
                   ["materials.matrix.E=3000"])
    assert s.get("materials.matrix.E") == 3000.0
    assert s.get("materials.matrix.Gc") == 0.016
    assert s.get("materials.fiber.E") == 201000.0


# ------------------------------------------------------------------ overrides
@pytest.mark.parametrize("override, key, value", [
    ("materials.matrix.l=0.0018", "materials.matrix.l", 0.0018),
    ("geometry.radius=0.005", "geometry.radius", 0.005),
    ("loading.biaxial_ratio=-0.5", "loading.biaxial_ratio", -0.5),
    ("model.split=voldev", "model.split", "voldev"),
    ('model.split="hybrid"', "model.split", "hybrid"),
    ("interface.breakable=false", "interface.breakable", False),
    ("solver.staggered_max_it=50", "solver.staggered_max_it", 50),
    ("solver.petsc.u_ksp_type=cg", "solver.petsc.u_ksp_type", "cg"),
    (" mesh.h_fine = 0.0004 ", "mesh.h_fine", 0.0004),
])
def test_override_changes_the_value(override, key, value):
    base = load_scene()
    s = load_scene(None, [override])
    assert base.get(key) != value
    assert s.get(key) == value
    assert type(s.get(key)) is type(value)
    assert s.overrides == [override]
    # nothing else changes (but the defaults derived from the changed key)
    derived = {"geometry.radius": {"geometry.radius2", "mesh.grading"},
               "mesh.h_fine": {"mesh.h_interface"}}.get(key, set())
    for dotted in PAPER:
        if dotted != key and dotted not in derived and not dotted.startswith("solver.petsc"):
            assert s.get(dotted) == base.get(dotted), dotted


def test_override_of_radius_moves_its_derived_defaults():
    s = load_scene(None, ["geometry.radius=0.005"])
    assert s.get("mesh.grading") == pytest.approx(0.01)
    assert s.get("geometry.radius2") == 0.005
    t = load_scene("two-fibers", ["geometry.radius=0.01"])
    assert t.get("geometry.radius2") == 0.01


def test_overrides_apply_in_order_and_accept_a_mapping():
    s = load_scene(None, ["model.split=voldev", "model.split=hybrid"])
    assert s.get("model.split") == "hybrid"
    s = load_scene(None, {"mesh.h_fine": 0.0004, "model.damage": "AT1",
                          "model.irreversibility": "bounds"})
    assert s.get("mesh.h_fine") == 0.0004 and s.get("model.damage") == "AT1"


@pytest.mark.parametrize("text, value", [
    ("1e-3", 1e-3), ("0.0018", 0.0018), ("-0.5", -0.5), ("2", 2), ("true", True),
    ("false", False), ('"quarter"', "quarter"), ("quarter", "quarter"), ("voldev", "voldev"),
    ("AT1", "AT1"), ("my.msh", "my.msh"), ("../cells/a b.msh", "../cells/a b.msh"),
    ("[1,2]", [1, 2]), ("", ""), ("2024-01-01", "2024-01-01"),
])
def test_parse_value(text, value):
    got = parse_value(text)
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("override, fragment", [
    ("model.split", "missing '='"),
    ("radius=0.01", "did you mean geometry.radius"),
    ("geometry.raduis=0.01", "nearest allowed: geometry.radius"),
    ("geometri.radius=0.01", "did you mean geometry"),
    ("mesh.radius=0.01", "geometry.radius"),
    ("materials.matrix.young=1", "allowed: materials.matrix.E"),
    ("materials.matrix.e=1", "nearest allowed: materials.matrix.E"),
    ("materials.E=1", "materials.matrix.E"),
    ("solver.petsc.a.b=1", "solver.petsc.<option>"),
    (".x=1", "malformed key"),
])
def test_bad_override_names_the_key(override, fragment):
    probs = problems_of(None, [override])
    assert len(probs) == 1 and fragment in probs[0] and override.split("=")[0].strip() in probs[0]


# ------------------------------------------------------------------ validation
def test_all_problems_are_collected():
    with pytest.raises(SceneError) as info:
        load_scene(None, ["materials.matrix.nu=0.6", "mesh.h_coarse=1e-5", "model.split=x",
                          "solver.staggered_max_it=0", "bogus.key=1"])
    err = info.value
    assert len(err.problems) == 5
    assert str(err) == "\n".join(err.problems)
    assert isinstance(err, ValueError)
    assert "materials.matrix.nu = 0.6: must satisfy -1 < nu < 0.5" in err.problems


@pytest.mark.parametrize("text, fragment", [
    ("[geometry]\nraduis = 0.01\n", "geometry.raduis = 0.01: unknown key; did you mean "
                                    "geometry.radius"),
    ("[geometri]\nradius = 0.01\n", "geometri: unknown section; did you mean geometry?"),
    ("radius = 0.01\n", "did you mean geometry.radius"),
    ("[materials.matrix]\nE = true\n[materials.fiber]\n", "materials.matrix.E = true: must be a "
                                                          "number"),
    ('[geometry]\nradius = "big"\n', 'geometry.radius = "big": must be a number'),
    ("[solver]\nstaggered_max_it = 2.0\n", "must be an integer (write 2)"),
    ("[loading]\nmax_strain = inf\n", "must be a finite number"),
    ('[model]\ndamage = "at2"\n', 'did you mean "AT2"'),
    ('[solver.petsc]\n"-u_ksp_type" = "cg"\n', "without the leading dash"),
    ("[solver.petsc]\nu_ksp_rtol = [1]\n", "must be a string, number or boolean"),
    ("geometry = 3\n", "geometry = 3: must be a table"),
    ("[materials]\nE = 3\n", "materials.E = 3: material properties go in a named material"),
    ('[geometry]\nkind = "two_fibers"\nsymmetry = "quarter"\n', 'needs symmetry = "full"'),
    ('[geometry]\nkind = "two_fibers"\ndistance = 0.0249\n', "the fibers overlap"),
    ('[geometry]\nkind = "two_fibers"\ndistance = 0.1\nangle = 0\n', "from the right edge"),
    ('[geometry]\nkind = "two_fibers"\ndistance = 0.0875\nangle = 0\n', "comes 1.04e-17 mm"),
    ('[geometry]\nkind = "two_fibers"\ndistance = 0.025\n', "the fibers touch (tangent)"),
    ('[geometry]\nkind = "two_fibers"\ndistance = 0.02501\n', "are only 1e-05 mm apart"),
    ("[geometry]\nradius = 0.1\n", "geometry.radius = 0.1: the fiber must stay at least"),
    ("[geometry]\nradius = 0.0995\n", "radius < 0.0990099"),
    ("[mesh]\nh_fine = 0.02\nh_coarse = 0.05\n", "only 1.0 interface elements per quarter"),
    ("[mesh]\nh_fine = 1e-6\n", "more than mesh.max_cells"),
    ('[geometry]\nkind = "msh"\n', "geometry.msh: missing"),
    ('[geometry]\nkind = "msh"\nmsh = "nope.msh"\n', "file not found"),
    ("[mesh]\nh_interface = 0.001\n", "mesh.h_interface = 0.001: must be <= mesh.h_fine"),
    ("[loading]\nmax_step = 1e-4\n", "loading.max_step = 0.0001: must be >= loading.initial_step"),
    ('[model]\ndamage = "AT1"\n', 'requires irreversibility = "bounds"'),
])
def test_bad_scene_file(tmp_path, text, fragment):
    probs = problems_of(write(tmp_path, text))
    assert any(fragment in p for p in probs), probs


def test_two_fibers_fit_uses_the_square_cell(tmp_path):
    # Along the diagonal the secondary fiber fits the square although
    # distance + radius2 > cell/2 (the mesh generator's criterion).
    s = load_scene(write(tmp_path, '[geometry]\nkind = "two_fibers"\ndistance = 0.09\n'))
    assert s.get("geometry.distance") == 0.09


def test_toml_syntax_error_names_file_and_line(tmp_path):
    p = write(tmp_path, "[geometry]\nradius = \n")
    probs = problems_of(p)
    assert len(probs) == 1 and str(p) in probs[0] and "line 2" in probs[0]


def test_missing_file_and_unknown_builtin(tmp_path):
    assert "scene file not found" in problems_of(str(tmp_path / "nope.toml"))[0]
    msg = problems_of("single-fibre")[0]
    assert "unknown scene 'single-fibre'" in msg and "did you mean single-fiber" in msg
    for name in BUILTINS:
        assert name in msg


# ------------------------------------------------------------------ warnings
def test_warning_when_h_fine_does_not_resolve_l():
    s = load_scene(None, ["mesh.h_fine=0.001"])
    assert s.warnings == ["mesh.h_fine = 0.001 does not resolve materials.matrix.l = 0.0009 "
                          "(h <= l/2 recommended)"]
    assert load_scene(None, ["mesh.h_fine=0.00045"]).warnings == []      # exactly l/2
    s = load_scene(None, ["materials.matrix.l=0.0005"])
    assert len(s.warnings) == 1 and "materials.matrix.l = 0.0005" in s.warnings[0]
    # no warning for a material that does not fracture
    s = load_scene(None, ["materials.matrix.fracture=false", "mesh.h_fine=0.001"])
    assert not any("does not resolve" in w for w in s.warnings)


def test_other_warnings():
    assert any("biaxial_ratio = 1.5" in w for w in
               load_scene(None, ["loading.biaxial_ratio=1.5"]).warnings)
    assert load_scene(None, ["loading.biaxial_ratio=-1"]).warnings == []
    assert any("no effect" in w for w in
               load_scene(None, ["interface.tough_side=left", "interface.tough_factor=2"]).warnings)
    assert any("is ignored" in w for w in load_scene(None, ["geometry.distance=0.03"]).warnings)


# ------------------------------------------------------------------ msh scenes
def msh_header(*materials) -> str:
    """The head of a gmsh file with these 2D groups and the four cell edges: what the scene
    validation reads of a user mesh."""
    groups = [(2, m) for m in materials] + [(1, e) for e in ("left", "right", "bottom", "top")]
    names = "".join(f'{d} {i + 1} "{n}"\n' for i, (d, n) in enumerate(groups))
    return (f"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n{len(groups)}\n{names}"
            "$EndPhysicalNames\n")


def test_msh_path_resolves_against_scene_folder_and_cwd(tmp_path, monkeypatch):
    sub = tmp_path / "cells"
    sub.mkdir()
    (sub / "cell.msh").write_text(msh_header("matrix", "fiber"))
    p = write(sub, '[geometry]\nkind = "msh"\nmsh = "cell.msh"\n')
    s = load_scene(p)
    assert s.get("geometry.msh") == str(sub / "cell.msh")
    assert s.get("geometry.symmetry") == "full"
    assert set(s.data["materials"]) == {"matrix", "fiber"}
    # --set: relative to the current directory, not the scene's folder
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "b.msh").write_text(msh_header("matrix", "fiber"))
    monkeypatch.chdir(other)
    s = load_scene(p, ["geometry.msh=b.msh"])
    assert s.get("geometry.msh") == str(other / "b.msh")
    assert "file not found" in problems_of(p, ["geometry.msh=cell.msh"])[0]


def test_msh_scene_with_own_materials(tmp_path):
    (tmp_path / "c.msh").write_text(msh_header("epoxy", "glass"))
    s = load_scene(write(tmp_path, '[geometry]\nkind = "msh"\nmsh = "c.msh"\n'
                                   "[materials.epoxy]\nE = 3000.0\nnu = 0.35\nGc = 0.02\n"
                                   "l = 0.001\nfracture = true\n"
                                   "[materials.glass]\nE = 70000.0\nnu = 0.2\n"))
    assert list(s.data["materials"]) == ["epoxy", "glass"]
    assert s.get("materials.glass.fracture") is False
    assert s.fracturing_materials() == ["epoxy"]
    probs = problems_of(write(tmp_path, '[geometry]\nkind = "msh"\nmsh = "c.msh"\n'
                                        "[materials.epoxy]\nfracture = true\n", "b.toml"))
    assert {p.split(":")[0] for p in probs if p.startswith("materials.")} == {
        "materials.epoxy.E", "materials.epoxy.nu", "materials.epoxy.Gc", "materials.epoxy.l"}
    # and the mesh's group "glass" is no material of that scene
    assert any("'glass'" in p and "not materials of the scene" in p for p in probs)


# ------------------------------------------------------------------ Scene API
def test_scene_api(tmp_path):
    s = load_scene(write(tmp_path, '[solver.petsc]\nu_ksp_type = "cg"\nu_ksp_rtol = 1e-8\n'
                                   "log_view = true\nd_tao_max_it = 50\nsnes_monitor = false\n"))
    assert s.petsc_options() == {"u_ksp_type": "cg", "u_ksp_rtol": 1e-8, "log_view": True,
                                 "d_tao_max_it": 50, "snes_monitor": False}
    assert s.petsc_args() == ["-u_ksp_type", "cg", "-u_ksp_rtol", "1e-08", "-log_view",
                              "-d_tao_max_it", "50", "-snes_monitor", "false"]
    assert s.fracturing_materials() == ["matrix"]
    assert s.get("materials.matrix.E") == 2800.0
    assert s.get("materials.glass.E") is None and s.get("nope", 3) == 3
    assert s["geometry"]["kind"] == "single_fiber"
    d = s.to_dict()
    d["geometry"]["radius"] = 1.0
    assert s.get("geometry.radius") == 0.0125             # a copy


@pytest.mark.parametrize("name", BUILTINS + ["custom"])
def test_to_toml_round_trip(tmp_path, name):
    if name == "custom":
        (tmp_path / "c.msh").write_text(msh_header("my glass"))
        src = load_scene(write(tmp_path, 'name = "a \\"quoted\\" name"\n[geometry]\nkind = "msh"\n'
                                         'msh = "c.msh"\n[materials."my glass"]\nE = 7e4\n'
                                         'nu = 0.2\n[solver.petsc]\nu_ksp_type = "cg"\n'
                                         "log_view = true\n", "in.toml"))
    else:
        src = load_scene(name)
    back = load_scene(write(tmp_path, src.to_toml(), "out.toml"))
    assert back.data == src.data


def test_scene_from_dict():
    s = scene_from_dict({"geometry": {"radius": 0.01}}, source="summary.json")
    assert s.source == "summary.json" and s.get("mesh.grading") == pytest.approx(0.02)
    with pytest.raises(SceneError):
        scene_from_dict({"geometry": {"radius": -1}})


# ------------------------------------------------------------------ layer rules, docs
def test_scene_and_cli_import_no_numerics():
    code = ("import sys, pfpetsc.scene, pfpetsc.cli.main; "
            "print(sorted(m for m in ('petsc4py', 'mpi4py', 'numpy', 'gmsh') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_docs_cover_every_key():
    text = (ROOT / "docs" / "scenes.md").read_text(encoding="utf-8")
    for dotted in schema.all_dotted_keys():
        key = dotted.rsplit(".", 1)[-1]
        if key != "<option>":
            assert f"`{key}`" in text, dotted
    for sec in list(schema.SECTIONS) + ["materials.matrix", "solver.petsc"]:
        assert f"[{sec}]" in text, sec
    assert "--set" in text


def test_docs_example_scene_is_valid(tmp_path):
    import re
    text = (ROOT / "docs" / "scenes.md").read_text(encoding="utf-8")
    example = re.findall(r"```toml\n(.*?)```", text, re.S)[0]
    s = load_scene(write(tmp_path, example))
    assert s.get("model.split") == "voldev" and s.get("materials.matrix.Gc") == 0.02
    assert len(s.warnings) == 1 and "h_fine" in s.warnings[0]     # as its comment says
