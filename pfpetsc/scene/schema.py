"""The scene schema: every key, its type, default, allowed range and meaning.

This module is declarations only (stdlib, no numerics); `pfpetsc.scene.load`
applies them.  Key names are a public contract: scripts and the numerical
layers read ``scene.data[section][key]`` by exactly these names, and
docs/scenes.md documents each of them.

Defaults are those of the reference paper (Guillén-Hernández et al., Table 1)
where it gives a value.  A few defaults depend on other keys (``DERIVED``);
they are filled in `load` after the keys they depend on are validated.
"""
from __future__ import annotations

import re
from typing import Any, Callable, Dict, Optional, Tuple

# Marker for defaults computed from other keys (see `derived_default`).
DERIVED = object()

# A key every material outside BUILTIN_MATERIALS must give explicitly.
REQUIRED = object()

Check = Callable[[Any], Optional[str]]


class Key:
    """One scene key.

    kind: "float" (int accepted, stored as float; bool rejected; must be
    finite), "int" (bool and float rejected), "bool", "str", "enum" (a str
    from ``choices``), "pair" (a list of two finite numbers), "triples" (a
    list of lists of three finite numbers).  ``check`` returns None when the (type-correct) value
    is allowed, otherwise the text after "must", e.g. "be > 0".  ``allowed``
    is the human-readable range, for docs and messages.
    """

    # A plain class, not a dataclass: importing dataclasses (and inspect)
    # would be a noticeable part of the CLI's start-up for bad input.
    __slots__ = ("name", "kind", "default", "doc", "unit", "choices", "check", "allowed")

    def __init__(self, name: str, kind: str, default: Any, doc: str, unit: str = "",
                 choices: Tuple[str, ...] = (), check: Optional[Check] = None,
                 allowed: str = ""):
        self.name, self.kind, self.default, self.doc = name, kind, default, doc
        self.unit, self.choices, self.check = unit, tuple(choices), check
        if kind == "enum" and not allowed:
            allowed = ", ".join(f'"{c}"' for c in self.choices)
        self.allowed = allowed

    def __repr__(self):
        return f"Key({self.name!r}, {self.kind!r})"


# --------------------------------------------------------------------------
# Range checks: each returns a Check (None if allowed, else the text after "must").
def _gt(lo: float) -> Check:
    return lambda v: None if v > lo else f"be > {lo:g}"


def _ge(lo: float) -> Check:
    return lambda v: None if v >= lo else f"be >= {lo:g}"


def _open(lo: float, hi: float, name: str) -> Check:
    return lambda v: None if lo < v < hi else f"satisfy {lo:g} < {name} < {hi:g}"


def _half_open(lo: float, hi: float, name: str) -> Check:
    return lambda v: None if lo <= v < hi else f"satisfy {lo:g} <= {name} < {hi:g}"


def _open_closed(lo: float, hi: float, name: str) -> Check:
    return lambda v: None if lo < v <= hi else f"satisfy {lo:g} < {name} <= {hi:g}"


POSITIVE = _gt(0.0)
NON_NEGATIVE = _ge(0.0)


def _section(*keys: Key) -> Dict[str, Key]:
    return {k.name: k for k in keys}


# --------------------------------------------------------------------------
GEOMETRY_KINDS = ("single_fiber", "two_fibers", "rve", "msh")
SYMMETRIES = ("quarter", "half", "full", "periodic")
TOUGH_SIDES = ("none", "left", "right", "top", "bottom")
LOAD_PATHS = ("tension", "shear")
CONTROLS = ("strain", "dissipation")

TOP_KEYS = _section(
    Key("name", "str", DERIVED, "Scene name, free text (default: the file's stem or the "
        "built-in's name)."),
    Key("description", "str", "", "One-line description."),
)

SECTIONS: Dict[str, Dict[str, Key]] = {
    "geometry": _section(
        Key("kind", "enum", "single_fiber", "Cell type: a generated single-fiber cell, a "
            "generated two-fiber cell, a periodic random multi-fiber RVE, or the user's gmsh "
            "file.", choices=GEOMETRY_KINDS),
        Key("radius", "float", 0.0125, "Fiber radius (of fiber 0 for two_fibers).", "mm",
            check=POSITIVE, allowed="> 0, < cell/2"),
        Key("cell", "float", 0.2, "Side of the square cell.", "mm", check=POSITIVE,
            allowed="> 0"),
        Key("symmetry", "enum", DERIVED, "Part of the cell modelled: quarter = [0, cell/2]^2, "
            "half = upper half (y >= 0), full = whole cell; periodic = a periodic cell "
            "(opposite edges matched node by node, periodic boundary conditions).  two_fibers "
            'needs "full", rve "periodic", msh "full" or "periodic".  Default: "quarter" for '
            'single_fiber, "periodic" for rve, "full" otherwise.', choices=SYMMETRIES),
        Key("distance", "float", 0.02645, "two_fibers: centre-to-centre distance "
            "(the paper uses 2.116R, 2.6R and 3R).", "mm", check=POSITIVE,
            allowed="> radius + radius2; both fibers strictly inside the cell"),
        Key("angle", "float", 45.0, "two_fibers: angle of the line of centres to the load "
            "axis x.", "degrees", check=lambda v: None, allowed="any finite number"),
        Key("radius2", "float", DERIVED, "two_fibers: radius of the secondary fiber "
            "(default: radius).", "mm", check=POSITIVE, allowed="> 0"),
        Key("offset_x", "float", 0.0, "single_fiber: shift of the fiber's centre along x "
            "(the load axis) from the cell centre; symmetry \"half\" or \"full\" only.", "mm",
            check=lambda v: None, allowed="|offset_x| + radius < cell/2; 0 with \"quarter\""),
        Key("vf", "float", 0.55, "rve: fiber volume fraction; with n_fibers > 0 it sets the "
            "cell side, otherwise the number of fibers in the cell.", "-",
            check=_open(0.0, 0.9069, "vf"), allowed="0 < vf < 0.9069 (reachable: see docs)"),
        Key("n_fibers", "int", 0, "rve: number of fibers; 0 = from vf and cell.",
            check=_ge(0), allowed="integer >= 0"),
        Key("radius_std", "float", 0.0, "rve: standard deviation of the fiber radii (normal, "
            "truncated at +-3 sigma).", "mm", check=NON_NEGATIVE,
            allowed=">= 0, < radius/3"),
        Key("min_gap", "float", DERIVED, "rve: smallest distance between fiber surfaces "
            "(default 0.1 radius: centre distance 1.05 (r_i + r_j), Melro et al. 2008).",
            "mm", check=NON_NEGATIVE, allowed=">= 0"),
        Key("seed", "int", 0, "rve: seed of the random packing (the same packing on every "
            "machine and rank count).", check=_ge(0), allowed="integer >= 0"),
        Key("fibers", "triples", [], "rve: an explicit list [[x, y, R], ...] in [0, cell)^2 "
            "instead of a random packing ([] = random).", "mm",
            allowed="non-overlapping fibers that keep min_gap"),
        Key("tile", "int", 1, "rve: repeat the cell k x k.", check=_ge(1),
            allowed="integer >= 1"),
        Key("shift", "pair", [0.0, 0.0], "rve: move the periodic window by [dx, dy] (the "
            "same microstructure).", "mm", allowed="[dx, dy], finite"),
        Key("msh", "str", "", 'kind = "msh": path of a gmsh .msh file.  Relative paths '
            "resolve against the scene file's folder (for --set: against the current "
            'directory); stored absolute.  "" = none.', allowed="an existing file"),
    ),
    "mesh": _section(
        Key("h_fine", "float", 0.00045, "Element size where cracks may run (fine band, "
            "fine strip).", "mm", check=POSITIVE, allowed="> 0"),
        Key("h_coarse", "float", 0.005, "Far-field element size.", "mm", check=POSITIVE,
            allowed=">= h_fine"),
        Key("h_interface", "float", DERIVED, "Element size on the fiber-matrix interface "
            "(default: h_fine).", "mm", check=POSITIVE, allowed="> 0, <= h_fine"),
        Key("fine_band", "float", 0.5, "Width of the fine band around each fiber.",
            "fiber radii", check=NON_NEGATIVE, allowed=">= 0"),
        Key("fine_strip", "float", 1.2, "Half-width of the fine strip perpendicular to the "
            "load through each fiber centre (0 = no strip).", "fiber radii",
            check=NON_NEGATIVE, allowed=">= 0"),
        Key("grading", "float", DERIVED, "Distance over which the size grades from h_fine "
            "to h_coarse (default: 2 * geometry.radius).", "mm", check=POSITIVE,
            allowed="> 0"),
        Key("max_cells", "int", 2_000_000, "Largest number of triangles a generated mesh may "
            "have (estimated before meshing; about 4.4 KiB of memory per triangle on one "
            "rank); raise it to mesh a larger cell anyway.", check=_ge(1),
            allowed="integer >= 1"),
    ),
    "interface": _section(
        Key("sigma_c", "float", 75.0, "Normal (mode I) strength.", "MPa", check=POSITIVE,
            allowed="> 0"),
        Key("G_Ic", "float", 0.002, "Mode I fracture toughness.", "N/mm", check=POSITIVE,
            allowed="> 0"),
        Key("tau_c", "float", 90.0, "Shear (mode II) strength.", "MPa", check=POSITIVE,
            allowed="> 0"),
        Key("G_IIc", "float", 0.008, "Mode II fracture toughness.", "N/mm", check=POSITIVE,
            allowed="> 0"),
        Key("gnc1_ratio", "float", 1.0, "Critical normal gap of the interface next to fully "
            "damaged bulk over the intact one (1 = no bulk-interface coupling; the paper "
            "gives no value).", "-", check=POSITIVE, allowed="> 0"),
        Key("gtc1_ratio", "float", 1.0, "Same as gnc1_ratio, tangential gap.", "-",
            check=POSITIVE, allowed="> 0"),
        Key("breakable", "bool", True, "false: the interface stays intact (no debonding)."),
        Key("tough_side", "enum", "none", "That half of each fiber's interface (relative to "
            "the fiber centre) has its toughnesses G_Ic, G_IIc multiplied by tough_factor "
            "(the paper's one-debond case).", choices=TOUGH_SIDES),
        Key("tough_factor", "float", 1.0, "Toughness multiplier of the tough side.", "-",
            check=_ge(1.0), allowed=">= 1"),
        Key("tough_strength_factor", "float", 1.0, "Strength multiplier (sigma_c and tau_c) "
            "of the tough side (1 = the tough side is only more compliant).", "-",
            check=_ge(1.0), allowed=">= 1"),
        Key("weak_spot_deg", "float", 0.0, "Semi-angle of a weaker arc of each fiber's "
            "interface centred at its right pole (polar angle 0, on the load axis); 0 = "
            "none.", "degrees", check=_half_open(0.0, 180.0, "weak_spot_deg"),
            allowed="0 <= weak_spot_deg < 180"),
        Key("weak_spot_factor", "float", 1.0, "Strength multiplier (sigma_c and tau_c; the "
            "toughnesses stay) of the weak arc.", "-",
            check=_open_closed(0.0, 1.0, "weak_spot_factor"), allowed="0 < weak_spot_factor <= 1"),
    ),
    "model": _section(
        Key("split", "enum", "spectral", "Tension/compression split of the bulk elastic "
            "energy (only the tensile part drives damage).",
            choices=("none", "spectral", "voldev", "hybrid")),
        Key("damage", "enum", "AT2", "Phase-field model.", choices=("AT2", "AT1")),
        Key("irreversibility", "enum", "history", "How damage is kept from healing: history "
            "field (AT2 only) or bound constraints on the damage solve.",
            choices=("history", "bounds")),
        Key("residual_stiffness", "float", 1e-6, "k in g(d) = (1 - d)^2 + k.", "-",
            check=_half_open(0.0, 1.0, "k"), allowed="0 <= k < 1"),
    ),
    "loading": _section(
        Key("max_strain", "float", 0.03, "End of the run: average strain in x (path = "
            "\"shear\": the shear strain gamma_xy).", "-", check=POSITIVE, allowed="> 0"),
        Key("control", "enum", "strain", "Path control: strain = the load is the input of "
            "a step (unstable debonding and cracking inside one step); dissipation = each "
            "step's load an outcome: interface failure event by event, and a step whose "
            "bulk dissipation would exceed dissipation_step is dissipation controlled "
            "(snap-backs traced).", choices=CONTROLS),
        Key("dissipation_step", "float", 0.02, "control = \"dissipation\": the bulk "
            "fracture energy a step may dissipate, as a fraction of the elastic energy "
            "stored at its start; a step that would dissipate more is replaced by one whose "
            "load is fixed by dissipating that much (adapted to the iterations it takes, up to 4 "
            "times).",
            "-", check=_open(0.0, 1.0, "dissipation_step"), allowed="0 < dissipation_step < 1"),
        Key("dissipation_balance", "float", 0.001, "control = \"dissipation\": the energy "
            "balance a dissipation-controlled step is sized to close, as a fraction of its "
            "dissipation (the run's balance error is then about this fraction of the bulk "
            "fracture energy; smaller costs more steps).",
            "-", check=_open(0.0, 1.0, "dissipation_balance"),
            allowed="0 < dissipation_balance < 1"),
        Key("path", "enum", "tension", "Macro strain path: tension = eps_xx is the load "
            "(with biaxial_ratio); shear = gamma_xy is the load, sigma_xx = sigma_yy = 0 "
            "(periodic cells, kind = \"rve\" or a periodic msh).", choices=LOAD_PATHS),
        Key("biaxial_ratio", "float", 0.0, "n in delta_y = n * delta_x on the top edge "
            "(0 = top edge free).", "-", check=lambda v: None,
            allowed="finite; outside [-1, 1] gives a warning"),
        Key("initial_step", "float", 2e-4, "First strain increment.", "-", check=POSITIVE,
            allowed="> 0, <= max_strain"),
        Key("min_step", "float", 1e-7, "Smallest strain increment before the run stops.",
            "-", check=POSITIVE, allowed="> 0, <= initial_step"),
        Key("max_step", "float", 1e-3, "Largest strain increment.", "-", check=POSITIVE,
            allowed=">= initial_step"),
        Key("stop_drop", "float", 0.7, "End the run when the stress has dropped by this "
            "fraction of the peak, after the peak.", "-",
            check=_open_closed(0.0, 1.0, "stop_drop"), allowed="0 < stop_drop <= 1"),
        Key("onset_refine", "bool", True, "Back up and refine the step to locate the first "
            "interface failure precisely."),
        Key("onset_tol", "float", 1e-3, "Relative precision of the onset load.", "-",
            check=_open(0.0, 1.0, "onset_tol"), allowed="0 < onset_tol < 1"),
    ),
    "solver": _section(
        Key("staggered_max_it", "int", 2000, "Maximum staggered (alternate minimisation) "
            "iterations per load step.", check=_ge(1), allowed="integer >= 1"),
        Key("staggered_tol", "float", 1e-3, "Tolerance on the damage increment (L-inf norm) "
            "between staggered iterations.", "-", check=POSITIVE, allowed="> 0"),
        Key("acceleration", "enum", "anderson", "Acceleration of the staggered iterations "
            "(anderson: nearer the converged answer than none at the same staggered_tol, and "
            "12 % less time on rve-tension; docs/solvers.md).",
            choices=("none", "overrelax", "anderson")),
        Key("overrelax", "float", 1.4, "Over-relaxation factor w (acceleration = "
            '"overrelax").', "-", check=_half_open(1.0, 2.0, "w"), allowed="1 <= w < 2"),
        Key("anderson_depth", "int", 5, 'History depth (acceleration = "anderson").',
            check=_ge(1), allowed="integer >= 1"),
    ),
    "output": _section(
        Key("every", "int", 10, "Write fields every N accepted steps (and always at key "
            "events).", "steps", check=_ge(1), allowed="integer >= 1"),
        Key("checkpoint_every", "int", 5, "Write a restart checkpoint every N accepted "
            "steps.", "steps", check=_ge(1), allowed="integer >= 1"),
        Key("fields", "bool", True, "Write field files."),
        Key("plots", "bool", True, "Make plots at the end."),
    ),
}

# Subtables of a section that hold free user tables, not schema keys.
PETSC_TABLE = ("solver", "petsc")
PETSC_KEY_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

# --------------------------------------------------------------------------
# Materials: a table of named materials, each with these keys.
MATERIAL_KEYS = _section(
    Key("E", "float", REQUIRED, "Young's modulus.", "MPa", check=POSITIVE, allowed="> 0"),
    Key("nu", "float", REQUIRED, "Poisson ratio.", "-", check=_open(-1.0, 0.5, "nu"),
        allowed="-1 < nu < 0.5"),
    Key("Gc", "float", REQUIRED, "Fracture toughness (used when fracture = true).", "N/mm",
        check=POSITIVE, allowed="> 0"),
    Key("l", "float", REQUIRED, "Phase-field length scale (used when fracture = true).", "mm",
        check=POSITIVE, allowed="> 0"),
    Key("fracture", "bool", False, "false: no bulk damage (no damage unknowns) in this "
        "material."),
)

# The paper's epoxy matrix and carbon fiber.  Also the defaults of missing
# keys of a material with one of these names.
BUILTIN_MATERIALS: Dict[str, Dict[str, Any]] = {
    "matrix": {"E": 2800.0, "nu": 0.33, "Gc": 0.016, "l": 0.0009, "fracture": True},
    "fiber": {"E": 201000.0, "nu": 0.22, "Gc": 16.0, "l": 0.39, "fracture": False},
}

# Generated geometries label their triangles with exactly these materials.
GENERATED_MATERIALS = ("matrix", "fiber")

# Keys only meaningful for some geometry kinds: an explicitly given one that
# the kind ignores earns a warning (it is probably a mistake).
KIND_ONLY_KEYS = {
    "distance": ("two_fibers",),
    "angle": ("two_fibers",),
    "radius2": ("two_fibers",),
    "msh": ("msh",),
    "offset_x": ("single_fiber",),
    "vf": ("rve",), "n_fibers": ("rve",), "radius_std": ("rve",), "min_gap": ("rve",),
    "seed": ("rve",), "fibers": ("rve",), "tile": ("rve",), "shift": ("rve",),
}

SECTION_DOCS = {
    "geometry": "The cell: generated single fiber, generated two fibers, a periodic RVE, "
                "or a gmsh file.",
    "mesh": "Element sizes of generated meshes (ignored for kind = \"msh\").",
    "materials": "Named bulk materials.",
    "interface": "Fiber-matrix cohesive interface (bilinear, mixed mode).",
    "model": "Phase-field model of the bulk.",
    "loading": "Prescribed average strain history and stopping rules.",
    "solver": "Staggered scheme and PETSc options.",
    "output": "What is written and how often.",
}


def all_dotted_keys():
    """Every fixed dotted key name (material keys as materials.<name>.<key>)."""
    out = list(TOP_KEYS)
    for sec, keys in SECTIONS.items():
        out += [f"{sec}.{k}" for k in keys]
    out += [f"materials.{m}.{k}" for m in BUILTIN_MATERIALS for k in MATERIAL_KEYS]
    out.append("solver.petsc.<option>")
    return out


def derived_default(dotted: str, data: Dict[str, Any]):
    """Value of a DERIVED default, from the already validated ``data``."""
    geo, mesh = data["geometry"], data["mesh"]
    if dotted == "geometry.symmetry":
        return {"single_fiber": "quarter", "rve": "periodic"}.get(geo.get("kind"), "full")
    if dotted == "geometry.min_gap":
        r = geo.get("radius")
        return None if r is None else 0.1 * r
    if dotted == "geometry.radius2":
        return geo.get("radius")
    if dotted == "mesh.h_interface":
        return mesh.get("h_fine")
    if dotted == "mesh.grading":
        r = geo.get("radius")
        return None if r is None else 2.0 * r
    raise KeyError(dotted)

