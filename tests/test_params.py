"""Typed parameters: every default comes from the schema, and the schema's defaults are the
ones docs/scenes.md documents."""
import dataclasses
import os
import re
import tomllib

import pytest

from pfpetsc.scene import load_scene, scene_from_dict
from pfpetsc.scene import schema as S
from pfpetsc.scene.params import SECTIONS, MaterialParams, Params, field_names

DOCS = os.path.join(os.path.dirname(__file__), "..", "docs", "scenes.md")


def documented_defaults() -> dict:
    """{dotted key: the default column's text} of the key tables of docs/scenes.md; for
    materials {materials.NAME.key: text} from the matrix and fiber columns."""
    out, section = {}, None
    for line in open(DOCS, encoding="utf-8"):
        m = re.match(r"^### \[(\w+)(?:\.NAME)?\]", line)
        if m:
            section = m.group(1)
            continue
        if line.startswith("## "):
            section = None
        if section is None or not line.startswith("| `"):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        key = cells[0].strip("`")
        if section == "materials":
            out[f"materials.matrix.{key}"] = cells[3]
            out[f"materials.fiber.{key}"] = cells[4]
        elif section in SECTIONS:
            out[f"{section}.{key}"] = cells[3]
    return out


def literal(text: str):
    """The TOML value in the first backticks of a table cell (None: no literal there)."""
    m = re.match(r"^`([^`]*)`", text)
    if not m:
        return None
    try:
        return tomllib.loads(f"v = {m.group(1)}")["v"]
    except tomllib.TOMLDecodeError:
        return None


def test_parameter_fields_are_the_schema_keys():
    for sec, kind in SECTIONS.items():
        names = field_names(kind)
        if sec == "solver":
            names.remove("petsc")
        assert names == list(S.SECTIONS[sec]), sec
    assert field_names(MaterialParams) == ["name"] + list(S.MATERIAL_KEYS)


def test_every_schema_key_is_documented_with_its_default():
    docs = documented_defaults()
    keys = [f"{sec}.{k}" for sec, ks in S.SECTIONS.items() for k in ks]
    keys += [f"materials.{m}.{k}" for m in S.BUILTIN_MATERIALS for k in S.MATERIAL_KEYS]
    assert sorted(docs) == sorted(keys)


def test_parameters_of_an_empty_scene_are_the_documented_defaults():
    """An empty scene: every value is the schema's default, and equals the default column
    of docs/scenes.md (derived defaults: their documented rule)."""
    p = Params.from_scene(scene_from_dict({}))
    docs = documented_defaults()
    derived = {
        "geometry.symmetry": "quarter",            # "quarter" for single_fiber
        "geometry.radius2": p.geometry.radius,      # radius
        "mesh.h_interface": p.mesh.h_fine,          # h_fine
        "mesh.grading": 2 * p.geometry.radius,      # 2 * radius
        "geometry.min_gap": 0.1 * p.geometry.radius,  # 0.1 radius
    }
    checked = 0
    for dotted, text in docs.items():
        parts = dotted.split(".")
        if parts[0] == "materials":
            value = getattr(p.materials[parts[1]], parts[2])
        else:
            value = getattr(getattr(p, parts[0]), parts[1])
        want = derived[dotted] if dotted in derived else literal(text)
        assert want is not None, f"{dotted}: no literal default in the docs ({text!r})"
        assert value == want and type(value) is type(want), (dotted, value, want)
        checked += 1
    assert checked == len(docs) > 50


def test_numerical_layers_get_no_defaults_of_their_own():
    """Parameters have no defaults (a missing key is an error, not a silent default), and
    nothing below scene/ reads the scene by key."""
    for kind in list(SECTIONS.values()) + [MaterialParams, Params]:
        for f in dataclasses.fields(kind):
            assert f.default is dataclasses.MISSING and \
                f.default_factory is dataclasses.MISSING, (kind.__name__, f.name)
    root = os.path.join(os.path.dirname(__file__), "..", "pfpetsc")
    for dirpath, _, files in os.walk(root):
        if os.path.basename(dirpath) in ("scene", "cli"):
            continue
        for name in files:
            if name.endswith(".py"):
                text = open(os.path.join(dirpath, name), encoding="utf-8").read()
                assert "scene.get(" not in text and "g = scene.get" not in text, name


def test_builtin_scenes_state_only_what_they_change():
    """A built-in scene's file holds only keys whose value differs from the default."""
    here = os.path.join(os.path.dirname(__file__), "..", "pfpetsc", "scenes")
    base = scene_from_dict({}).data
    for name in ("single-fiber", "single-fiber-at1", "single-fiber-half", "two-fibers"):
        with open(os.path.join(here, f"{name}.toml"), "rb") as f:
            raw = tomllib.load(f)
        for sec, table in raw.items():
            if not isinstance(table, dict):
                continue
            for k, v in table.items():
                assert base[sec][k] != v, f"{name}: {sec}.{k} = {v!r} is the default"
        assert load_scene(name).warnings == []


@pytest.mark.parametrize("name", ["single-fiber", "two-fibers"])
def test_parameters_are_frozen(name):
    p = Params.from_scene(load_scene(name))
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mesh.h_fine = 1.0
    with pytest.raises(TypeError):
        p.materials["matrix"] = None
    with pytest.raises(TypeError):
        p.solver.petsc["u_ksp_type"] = "cg"
