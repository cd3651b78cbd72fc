"""Validation of a raw scene (a nested dict as read from TOML): types, ranges, materials
and the checks that involve several keys. All problems are collected, one line each.

Stdlib only: the CLI validates a scene before PETSc is imported.
"""
from __future__ import annotations

import copy
import math
import os
from typing import Any, Dict, List, Optional, Set, Tuple

from . import schema as S
from .text import SECTION_ORDER, close, fmt, unknown_key, unit
from .validate_interface import check_interface

# --------------------------------------------------------------------------
# Value checks
def _check_value(dotted: str, key: S.Key, v: Any, problems: List[str]) -> Tuple[bool, Any]:
    """Type and range check of one key.  Returns (ok, normalised value)."""
    given = v

    def bad(text):
        problems.append(f"{dotted} = {fmt(given)}: {text}")
        return False, None

    kind = key.kind
    if kind == "float":
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return bad(f"must be a number{unit(key)}")
        if not math.isfinite(v):
            return bad("must be a finite number")
        v = float(v)
    elif kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            hint = f" (write {int(v)})" if isinstance(v, float) and v.is_integer() else ""
            return bad(f"must be an integer{hint}")
    elif kind == "bool":
        if not isinstance(v, bool):
            return bad("must be true or false")
    elif kind in ("pair", "triples"):
        rows = [v] if kind == "pair" else v
        width = 2 if kind == "pair" else 3
        if not isinstance(v, list) or not all(
                isinstance(r, list) and len(r) == width and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                    for x in r) for r in rows):
            return bad(f"must be {key.allowed if kind == 'pair' else 'a list of [x, y, R]'}"
                       " (finite numbers)")
        v = [float(x) for x in v] if kind == "pair" else [[float(x) for x in r] for r in v]
    elif kind in ("str", "enum"):
        if not isinstance(v, str):
            return bad(f"must be one of {key.allowed}" if kind == "enum" else "must be a string")
        if kind == "enum" and v not in key.choices:
            sugg = close(v, key.choices)
            hint = f" (did you mean \"{sugg[0]}\"?)" if sugg else ""
            return bad(f"must be one of {key.allowed}{hint}")
    if key.check is not None:
        msg = key.check(v)
        if msg:
            return bad(f"must {msg}")
    return True, v


def _validate_table(sec: str, table: Dict[str, Any], keys: Dict[str, S.Key],
                    bad: Set[str], given: Set[str], problems: List[str]) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for k, v in table.items():
        dotted = f"{sec}.{k}"
        if k not in keys:
            problems.append(unknown_key(sec, k, v, list(keys)))
            continue
        given.add(dotted)
        ok, val = _check_value(dotted, keys[k], v, problems)
        if ok:
            out[k] = val
        else:
            bad.add(dotted)
    return out


def _fill(out: Dict[str, Any], keys: Dict[str, S.Key]) -> Dict[str, Any]:
    """Schema order, defaults for missing non-derived keys (invalid keys get
    their default too, so cross checks can run; they are skipped for them)."""
    filled = {}
    for k, key in keys.items():
        if k in out:
            filled[k] = out[k]
        elif key.default is not S.DERIVED and key.default is not S.REQUIRED:
            filled[k] = key.default
        else:
            filled[k] = None       # derived: filled in by validate
    return filled


def _validate_petsc(table: Any, problems: List[str]) -> Dict[str, Any]:
    if not isinstance(table, dict):
        problems.append(f"solver.petsc = {fmt(table)}: must be a table of PETSc options "
                        f"([solver.petsc], e.g. u_ksp_type = \"cg\")")
        return {}
    out = {}
    for k, v in table.items():
        dotted = f"solver.petsc.{k}"
        if not S.PETSC_KEY_RE.match(k):
            hint = " (write it without the leading dash)" if k.startswith("-") else ""
            problems.append(f"{dotted} = {fmt(v)}: invalid PETSc option name{hint}; "
                            f"must match ^[A-Za-z][A-Za-z0-9_]*$")
            continue
        if isinstance(v, dict):
            problems.append(f"{dotted}: must be a value, not a table (write the whole option "
                            f"name as one key, e.g. u_ksp_type = \"cg\")")
        elif not isinstance(v, (str, int, float, bool)):
            problems.append(f"{dotted} = {fmt(v)}: must be a string, number or boolean")
        elif isinstance(v, float) and not math.isfinite(v):
            problems.append(f"{dotted} = {fmt(v)}: must be a finite number")
        else:
            out[k] = v
    return out


def _validate_materials(mats: Any, kind: Optional[str], bad: Set[str], given: Set[str],
                        problems: List[str]) -> Dict[str, Dict[str, Any]]:
    if not isinstance(mats, dict):
        problems.append(f"materials = {fmt(mats)}: must be a table of named materials "
                        f"([materials.matrix], [materials.fiber], ...)")
        return copy.deepcopy(S.BUILTIN_MATERIALS)
    out: Dict[str, Dict[str, Any]] = {}
    keys = S.MATERIAL_KEYS
    for name, table in mats.items():
        d = f"materials.{name}"
        if not isinstance(table, dict):
            if name in keys:
                problems.append(f"{d} = {fmt(table)}: material properties go in a named "
                                f"material, e.g. materials.matrix.{name}")
            else:
                problems.append(f"{d} = {fmt(table)}: must be a table of material "
                                f"properties ({', '.join(keys)})")
            continue
        m = _validate_table(d, table, keys, bad, given, problems)
        base = S.BUILTIN_MATERIALS.get(name)
        filled = {}
        for k, key in keys.items():
            if k in m:
                filled[k] = m[k]
            elif f"{d}.{k}" in bad:
                filled[k] = (base or S.BUILTIN_MATERIALS["fiber"])[k]
            elif base is not None:
                filled[k] = base[k]
            elif key.default is not S.REQUIRED:
                filled[k] = key.default
            elif k in ("Gc", "l") and not m.get("fracture", False):
                # Unused without fracture; a valid placeholder keeps every
                # material's table complete for the numerical layers.
                filled[k] = S.BUILTIN_MATERIALS["fiber"][k]
            else:
                why = ("fracture = true" if k in ("Gc", "l") else
                       'a material not named "matrix" or "fiber"')
                problems.append(f"{d}.{k}: missing; required for {why} "
                                f"(allowed: {key.allowed})")
                bad.add(f"{d}.{k}")
                filled[k] = S.BUILTIN_MATERIALS["fiber"][k]
        out[name] = filled

    if kind in ("single_fiber", "two_fibers"):
        for need in S.GENERATED_MATERIALS:
            if need not in mats:
                problems.append(f"materials.{need}: missing; kind = \"{kind}\" needs the "
                                f"materials \"matrix\" and \"fiber\" (an empty "
                                f"[materials.{need}] table takes the paper's values)")
        for name in mats:
            if name not in S.GENERATED_MATERIALS:
                sugg = close(name, S.GENERATED_MATERIALS)
                hint = f"; did you mean materials.{sugg[0]}?" if sugg else ""
                problems.append(f"materials.{name}: unknown material; generated geometries "
                                f"(kind = \"{kind}\") have only \"matrix\" and \"fiber\"{hint}")
    elif kind == "msh" and not mats:
        problems.append("materials: empty; kind = \"msh\" needs one material per 2D physical "
                        "group of the mesh")
    return out


# --------------------------------------------------------------------------
def validate(raw: Dict[str, Any], default_name: str) -> Tuple[Dict[str, Any], List[str],
                                                                List[str]]:
    problems: List[str] = []
    warnings: List[str] = []
    bad: Set[str] = set()
    given: Set[str] = set()

    allowed_top = list(S.TOP_KEYS) + list(SECTION_ORDER)
    tables: Dict[str, Dict[str, Any]] = {}
    top: Dict[str, Any] = {}
    for k, v in raw.items():
        if k in S.TOP_KEYS:
            ok, val = _check_value(k, S.TOP_KEYS[k], v, problems)
            if ok:
                top[k] = val
        elif k in SECTION_ORDER:
            if k != "materials" and not isinstance(v, dict):
                problems.append(f"{k} = {fmt(v)}: must be a table ([{k}])")
            else:
                tables[k] = v
        else:
            problems.append(unknown_key("", k, v, allowed_top))

    data: Dict[str, Any] = {"name": top.get("name", default_name),
                            "description": top.get("description", "")}
    for sec in SECTION_ORDER:
        if sec == "materials":
            continue
        table = dict(tables.get(sec, {}))
        petsc = table.pop("petsc", {}) if sec == "solver" else None
        out = _validate_table(sec, table, S.SECTIONS[sec], bad, given, problems)
        data[sec] = _fill(out, S.SECTIONS[sec])
        if sec == "solver":
            data[sec]["petsc"] = _validate_petsc(petsc, problems)

    # Defaults that depend on other keys.
    for sec in ("geometry", "mesh"):
        for k, key in S.SECTIONS[sec].items():
            if key.default is S.DERIVED and data[sec][k] is None:
                data[sec][k] = S.derived_default(f"{sec}.{k}", data)

    kind = None if "geometry.kind" in bad else data["geometry"]["kind"]
    mats = _validate_materials(tables.get("materials", copy.deepcopy(S.BUILTIN_MATERIALS)),
                               kind, bad, given, problems)
    data = {"name": data["name"], "description": data["description"],
            **{sec: (mats if sec == "materials" else data[sec]) for sec in SECTION_ORDER}}

    _cross_check(data, bad, given, problems, warnings)
    return data, problems, warnings


def _cross_check(data, bad: Set[str], given: Set[str], problems: List[str],
                 warnings: List[str]) -> None:
    """Checks involving several keys; skipped when one of them is invalid
    already (its problem is reported, a second one would only confuse)."""
    def ok(*keys):
        return not any(k in bad for k in keys)

    kind = None if "geometry.kind" in bad else data["geometry"]["kind"]
    _check_geometry(data["geometry"], data["mesh"], kind, ok, given, problems, warnings)
    if kind == "msh" and ok("geometry.msh") and os.path.isfile(data["geometry"]["msh"]):
        _check_msh_groups(data, problems, warnings)
    _check_mesh(data, kind, ok, problems, warnings)
    _check_interface_elements(data["geometry"], data["mesh"], kind, ok, problems, warnings)
    _check_model(data["model"], ok, problems)
    _check_loading(data["loading"], ok, problems, warnings)
    if ok("loading.path", "geometry.kind", "geometry.symmetry") and \
            data["loading"]["path"] == "shear" and data["geometry"]["symmetry"] != "periodic":
        problems.append(f"loading.path = \"shear\": needs a periodic cell (geometry.kind = "
                        f"\"rve\", or a periodic msh); geometry.symmetry is "
                        f"{fmt(data['geometry']['symmetry'])}")
    check_interface(data, kind, ok, warnings)


def _check_geometry(g, mesh, kind, ok, given, problems, warnings) -> None:
    if kind == "single_fiber":
        _check_single_fiber(g, ok, problems)
    need = {"two_fibers": ("full",), "msh": ("full", "periodic"), "rve": ("periodic",),
            "single_fiber": ("quarter", "half", "full")}.get(kind, ())
    if need and ok("geometry.symmetry") and g["symmetry"] not in need:
        problems.append(f"geometry.symmetry = {fmt(g['symmetry'])}: kind = \"{kind}\" needs "
                        f"symmetry = {' or '.join(chr(34) + n + chr(34) for n in need)}")
    if kind == "two_fibers":
        _check_two_fibers(g, mesh, ok, problems, warnings)
    if kind == "msh" and ok("geometry.msh"):
        p = g["msh"]
        if not p:
            problems.append("geometry.msh: missing; kind = \"msh\" needs "
                            "geometry.msh = \"path/to/cell.msh\"")
        elif not os.path.exists(p):
            problems.append(f"geometry.msh = {fmt(p)}: file not found")
        elif not os.path.isfile(p):
            problems.append(f"geometry.msh = {fmt(p)}: not a file")
    if kind is not None:
        for k, kinds in S.KIND_ONLY_KEYS.items():
            # a default value (as every run's scene.toml holds) is not worth a warning
            default = g["radius"] if k == "radius2" else S.SECTIONS["geometry"][k].default
            if f"geometry.{k}" in given and kind not in kinds and g[k] != default:
                warnings.append(f"geometry.{k} is ignored for kind = \"{kind}\"")


def _check_single_fiber(g, ok, problems) -> None:
    """The fiber (centre (offset_x, 0)) inside the cell with a ligament the mesh can hold;
    a quarter cell's fiber centre on its symmetry lines."""
    dx = g["offset_x"] if ok("geometry.offset_x") else 0.0
    if dx != 0.0 and ok("geometry.symmetry") and g["symmetry"] == "quarter":
        problems.append(f"geometry.offset_x = {fmt(dx)}: symmetry = \"quarter\" needs the "
                        f"fiber centre on its symmetry lines (offset_x = 0); use symmetry = "
                        f"\"half\" or \"full\"")
        dx = 0.0
    if ok("geometry.radius", "geometry.cell"):
        r, half = g["radius"], 0.5 * g["cell"]
        if not abs(dx) + r * (1 + CLEARANCE) < half * (1 - CLEARANCE_TOL):
            need = f"|offset_x| + {1 + CLEARANCE:g} * radius < {half:g}" if dx else \
                f"radius < {half / (1 + CLEARANCE):g}"
            at = f" (offset_x = {fmt(dx)})" if dx else ""
            problems.append(f"geometry.radius = {fmt(r)}{at}: the fiber must stay at least "
                            f"{CLEARANCE} * radius inside the cell (a matrix ligament the mesh "
                            f"can hold): {need}")


def _check_msh_groups(data, problems, warnings) -> None:
    """The user mesh's physical groups against the scene: every 2D group a material of the
    scene, the four cell edges present, and a warning when no interface is declared."""
    from .msh_groups import physical_names
    path = data["geometry"]["msh"]
    groups, err = physical_names(path)
    if groups is None:
        problems.append(f"geometry.msh = {fmt(path)}: {err}")
        return
    surfaces, lines = groups.get(2, []), groups.get(1, [])
    mats = list(data["materials"])
    if not surfaces:
        problems.append(f"geometry.msh = {fmt(path)}: no named 2D physical groups; every "
                        "material needs one, named by material (e.g. \"matrix\", \"fiber\")")
    unknown = [nm for nm in dict.fromkeys(surfaces) if nm not in mats]
    if unknown:
        sugg = {nm: close(nm, mats, n=1) for nm in unknown}
        hint = "; ".join(f"did you mean materials.{s[0]} for {nm!r}?" for nm, s in sugg.items()
                         if s)
        problems.append(f"geometry.msh = {fmt(path)}: the mesh's 2D physical group(s) "
                        f"{', '.join(repr(n) for n in unknown)} are not materials of the scene "
                        f"({', '.join(mats)}); name each group after a [materials.NAME] table or "
                        f"define the material in the scene{'; ' + hint if hint else ''}")
    missing = [e for e in ("left", "right", "bottom", "top") if e not in lines]
    if missing:
        problems.append(f"geometry.msh = {fmt(path)}: required 1D physical group(s) "
                        f"{', '.join(missing)} missing (the cell edges)")
    if surfaces and not any(nm.startswith("interface") for nm in lines) and \
            len(set(surfaces)) > 1:
        warnings.append(f"geometry.msh = {fmt(path)}: no 1D group named interface*: the "
                        f"materials {', '.join(sorted(set(surfaces)))} are perfectly bonded "
                        "(no debonding)")


def _check_mesh(data, kind, ok, problems, warnings) -> None:
    mesh = data["mesh"]
    hf = mesh["h_fine"]
    if ok("mesh.h_fine", "mesh.h_coarse") and mesh["h_coarse"] < hf:
        problems.append(f"mesh.h_coarse = {fmt(mesh['h_coarse'])}: must be >= mesh.h_fine = "
                        f"{fmt(hf)}")
    if ok("mesh.h_fine", "mesh.h_interface") and mesh["h_interface"] > hf:
        problems.append(f"mesh.h_interface = {fmt(mesh['h_interface'])}: must be <= "
                        f"mesh.h_fine = {fmt(hf)}")
    if kind in ("single_fiber", "two_fibers") and not problems and \
            ok("mesh.h_fine", "mesh.h_coarse", "mesh.h_interface", "mesh.max_cells",
               "mesh.grading", "mesh.fine_band", "mesh.fine_strip", "geometry.radius",
               "geometry.cell", "geometry.radius2", "geometry.distance", "geometry.angle",
               "geometry.offset_x"):
        _check_mesh_size(data, kind, problems, warnings)
    # The phase field needs a few elements across l where cracks run; a
    # user mesh (kind = "msh") has its own sizes, the mesh layer checks those.
    if kind in ("single_fiber", "two_fibers", "rve") and ok("mesh.h_fine"):
        for name, m in data["materials"].items():
            if m["fracture"] and ok(f"materials.{name}.l", f"materials.{name}.fracture") \
                    and hf > 0.5 * m["l"] * (1.0 + 1e-9):
                warnings.append(f"mesh.h_fine = {hf:g} does not resolve materials.{name}.l = "
                                f"{m['l']:g} (h <= l/2 recommended)")


# above this many triangles a generated mesh earns a warning with its size and memory
LARGE_MESH = 300_000
KIB_PER_CELL = 4.4          # measured memory per triangle on one rank (docs/benchmarks.md)


def _check_mesh_size(data, kind, problems, warnings) -> None:
    """The estimated triangle count of the generated cell against mesh.max_cells."""
    from ..mesh.estimate import triangles
    g, mesh = data["geometry"], data["mesh"]
    h = 0.5 * g["cell"]
    r = g["radius"]
    fibers = [(g["offset_x"] if kind == "single_fiber" else 0.0, 0.0, r)]
    if kind == "two_fibers":
        a = math.radians(g["angle"])
        fibers.append((g["distance"] * math.cos(a), g["distance"] * math.sin(a), g["radius2"]))
    sym = g["symmetry"] if kind == "single_fiber" else "full"
    domain = {"quarter": (0.0, h, 0.0, h), "half": (-h, h, 0.0, h),
              "full": (-h, h, -h, h)}[sym]
    n = triangles(domain, fibers, mesh["h_fine"], mesh["h_coarse"], mesh["fine_band"],
                  mesh["fine_strip"], mesh["grading"], mesh["h_interface"])
    gib = n * KIB_PER_CELL / 2 ** 20
    if n > mesh["max_cells"]:
        problems.append(f"mesh.h_fine = {fmt(mesh['h_fine'])}: the mesh would have about "
                        f"{n:,.0f} triangles (estimated; about {gib:.1f} GiB of memory), more "
                        f"than mesh.max_cells = {mesh['max_cells']:,}; use larger sizes, or "
                        f"raise mesh.max_cells to mesh it anyway")
    elif n > LARGE_MESH:
        warnings.append(f"a large mesh: about {n:,.0f} triangles (estimated), about "
                        f"{gib:.1f} GiB of memory on one rank")


def _check_model(model, ok, problems) -> None:
    if ok("model.damage", "model.irreversibility") and model["damage"] == "AT1" \
            and model["irreversibility"] == "history":
        problems.append("model.irreversibility = \"history\": model.damage = \"AT1\" requires "
                        "irreversibility = \"bounds\" (without bound constraints AT1 damage "
                        "leaves [0, 1]; the history field works for AT2 only)")


def _check_loading(load, ok, problems, warnings) -> None:
    ms, ini, mn, mx = (load["max_strain"], load["initial_step"], load["min_step"],
                       load["max_step"])
    if ok("loading.initial_step", "loading.max_strain") and ini > ms:
        problems.append(f"loading.initial_step = {fmt(ini)}: must be <= loading.max_strain = "
                        f"{fmt(ms)}")
    if ok("loading.min_step", "loading.initial_step") and mn > ini:
        problems.append(f"loading.min_step = {fmt(mn)}: must be <= loading.initial_step = "
                        f"{fmt(ini)}")
    if ok("loading.max_step", "loading.initial_step") and mx < ini:
        problems.append(f"loading.max_step = {fmt(mx)}: must be >= loading.initial_step = "
                        f"{fmt(ini)}")
    n = load["biaxial_ratio"]
    if ok("loading.path", "loading.biaxial_ratio") and load["path"] == "shear" and n != 0:
        problems.append(f"loading.biaxial_ratio = {fmt(n)}: path = \"shear\" needs "
                        "biaxial_ratio = 0 (sigma_xx = sigma_yy = 0)")
    if ok("loading.biaxial_ratio") and abs(n) > 1.0:
        warnings.append(f"loading.biaxial_ratio = {n:g} is outside the usual range [-1, 1]")


# Clearances of generated cells. A fiber's surface must stay at least CLEARANCE of the
# smaller radius away from every cell edge it does not cross by a symmetry line, and two
# fibers' surfaces at least that far apart: below it the mesher makes slivers (or fails
# with a cryptic message). Closer than one fine element (mesh.h_fine) is allowed with a
# warning: gmsh then meshes the ligament with smaller elements. Comparisons carry a
# tolerance of CLEARANCE_TOL of the cell side, so a fiber tangent to an edge by the
# arithmetic of its position is refused too.
CLEARANCE = 0.01
CLEARANCE_TOL = 1e-9
# fewest interface elements per quarter circle (below: an error; twice that: a warning)
MIN_QUARTER_ELEMENTS = 4


def _check_two_fibers(g, mesh, ok, problems, warnings) -> None:
    r1, r2, d, cell = g["radius"], g["radius2"], g["distance"], g["cell"]
    tol = CLEARANCE_TOL * cell
    cmin = CLEARANCE * min(r1, r2)
    hf = mesh["h_fine"] if ok("mesh.h_fine") else 0.0
    if ok("geometry.radius", "geometry.radius2", "geometry.distance") and \
            d - r1 - r2 < cmin - tol:
        gap = d - r1 - r2
        what = "touch (tangent)" if abs(gap) <= tol else "overlap" if gap < 0 else \
            f"are only {gap:.3g} mm apart"
        problems.append(f"geometry.distance = {fmt(d)}: the fibers {what}; must be >= "
                        f"radius + radius2 + {CLEARANCE} * min(radius, radius2) = "
                        f"{r1 + r2 + cmin:g} (a matrix ligament the mesh can hold)")
        return
    half = 0.5 * cell
    if ok("geometry.radius", "geometry.cell") and not r1 + cmin < half - tol:
        problems.append(f"geometry.radius = {fmt(r1)}: fiber 0 at the cell centre must stay at "
                        f"least {CLEARANCE} * radius inside the cell: radius < "
                        f"{half / (1 + CLEARANCE):g}")
    if ok("geometry.radius2", "geometry.distance", "geometry.angle", "geometry.cell"):
        a = math.radians(g["angle"])
        cx, cy = d * math.cos(a), d * math.sin(a)
        clear = half - max(abs(cx), abs(cy)) - r2
        edge = ("right" if cx > 0 else "left") if abs(cx) >= abs(cy) else \
            ("top" if cy > 0 else "bottom")
        where = (f"the secondary fiber (centre ({cx:.6g}, {cy:.6g}) at angle = "
                 f"{g['angle']:g}, radius2 = {r2:g}) comes {clear:.3g} mm from the {edge} "
                 f"edge of the cell [-{half:g}, {half:g}]^2")
        if clear < cmin - tol:
            problems.append(f"geometry.distance = {fmt(d)}: {where} (or crosses it); it must "
                            f"stay at least {CLEARANCE} * min(radius, radius2) = {cmin:.3g} mm "
                            "inside")
        elif clear < hf:
            warnings.append(f"{where}: closer than mesh.h_fine = {hf:g}")
    if ok("geometry.radius", "geometry.radius2", "geometry.distance", "mesh.h_fine"):
        gap = d - r1 - r2
        if gap < 2.0 * hf:
            warnings.append(f"the gap between the fibers (geometry.distance - radius - radius2 "
                            f"= {gap:g}) is less than 2 * mesh.h_fine = {2 * hf:g}")


def _check_interface_elements(g, mesh, kind, ok, problems, warnings) -> None:
    """Enough interface elements per quarter circle of every generated fiber for the
    interface tractions (and the debond angle) to mean something."""
    if kind not in ("single_fiber", "two_fibers") or not ok("mesh.h_interface",
                                                             "geometry.radius",
                                                             "geometry.radius2"):
        return
    hi = mesh["h_interface"]
    for key in ("radius",) + (("radius2",) if kind == "two_fibers" else ()):
        n = 0.5 * math.pi * g[key] / hi
        if n < MIN_QUARTER_ELEMENTS:
            problems.append(f"mesh.h_interface = {fmt(hi)} (h_fine by default): geometry.{key} "
                            f"= {g[key]:g} gets only {n:.1f} interface elements per quarter "
                            f"circle; at least {MIN_QUARTER_ELEMENTS} are needed: mesh.h_interface"
                            f" <= {0.5 * math.pi * g[key] / MIN_QUARTER_ELEMENTS:.3g}")
        elif n < 2 * MIN_QUARTER_ELEMENTS:
            warnings.append(f"geometry.{key} = {g[key]:g} gets only {n:.1f} interface elements "
                            f"per quarter circle (mesh.h_interface = {hi:g}); the interface "
                            "tractions and the debond angle are coarse")
