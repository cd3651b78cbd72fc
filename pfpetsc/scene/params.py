"""Typed, frozen parameters of one run, built once from a validated scene.

The schema (`schema.py`) is the only place a default lives: these classes have no
defaults of their own, and `Params.from_scene` fills every field from the validated
scene, in which the schema has filled every key. The numerical layers receive these
objects (or the section they need) and never look a key up by name.

Field names are the scene's key names (docs/scenes.md), so `params.loading.max_strain` is
the key `loading.max_strain`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any, Mapping

from .text import petsc_words


@dataclass(frozen=True)
class GeometryParams:
    kind: str
    radius: float
    cell: float
    symmetry: str
    distance: float
    angle: float
    radius2: float
    offset_x: float
    vf: float
    n_fibers: int
    radius_std: float
    min_gap: float
    seed: int
    fibers: list
    tile: int
    shift: list
    msh: str


@dataclass(frozen=True)
class MeshParams:
    h_fine: float
    h_coarse: float
    h_interface: float
    fine_band: float
    fine_strip: float
    grading: float
    max_cells: int


@dataclass(frozen=True)
class MaterialParams:
    name: str
    E: float
    nu: float
    Gc: float
    l: float  # noqa: E741 - the phase-field length, named as in the scene
    fracture: bool


@dataclass(frozen=True)
class InterfaceParams:
    sigma_c: float
    G_Ic: float
    tau_c: float
    G_IIc: float
    gnc1_ratio: float
    gtc1_ratio: float
    breakable: bool
    tough_side: str
    tough_factor: float
    tough_strength_factor: float
    weak_spot_deg: float
    weak_spot_factor: float


@dataclass(frozen=True)
class ModelParams:
    split: str
    damage: str
    irreversibility: str
    residual_stiffness: float


@dataclass(frozen=True)
class LoadingParams:
    max_strain: float
    control: str
    dissipation_step: float
    dissipation_balance: float
    path: str
    biaxial_ratio: float
    initial_step: float
    min_step: float
    max_step: float
    stop_drop: float
    onset_refine: bool
    onset_tol: float


@dataclass(frozen=True)
class SolverParams:
    staggered_max_it: int
    staggered_tol: float
    acceleration: str
    overrelax: float
    anderson_depth: int
    petsc: Mapping[str, Any]   # [solver.petsc]: option names without the leading dash


@dataclass(frozen=True)
class OutputParams:
    every: int
    checkpoint_every: int
    fields: bool
    plots: bool


SECTIONS = {"geometry": GeometryParams, "mesh": MeshParams, "interface": InterfaceParams,
            "model": ModelParams, "loading": LoadingParams, "solver": SolverParams,
            "output": OutputParams}


@dataclass(frozen=True)
class Params:
    """Everything one run is given. `echo()` is the validated scene as a dict (for
    summary.json) and `toml` the same as TOML text (written as the run's scene.toml)."""

    name: str
    description: str
    geometry: GeometryParams
    mesh: MeshParams
    materials: Mapping[str, MaterialParams]
    interface: InterfaceParams
    model: ModelParams
    loading: LoadingParams
    solver: SolverParams
    output: OutputParams
    source: str
    toml: str
    _echo: str

    @classmethod
    def from_scene(cls, scene) -> "Params":
        """From a validated `Scene` (scene.data holds every key, defaults filled)."""
        data = scene.data
        sections = {}
        for sec, kind in SECTIONS.items():
            values = dict(data[sec])
            if sec == "solver":
                values["petsc"] = MappingProxyType(dict(values["petsc"]))
            sections[sec] = kind(**values)
        mats = MappingProxyType({name: MaterialParams(name=name, **m)
                                 for name, m in data["materials"].items()})
        return cls(name=data["name"], description=data["description"], materials=mats,
                   source=scene.source, toml=scene.to_toml(),
                   _echo=json.dumps(data), **sections)

    def echo(self) -> dict:
        return json.loads(self._echo)

    def fracturing(self) -> set:
        """Names of the materials that can crack."""
        return {n for n, m in self.materials.items() if m.fracture}

    def petsc_args(self) -> list:
        """The [solver.petsc] table as command-line words for PETSc."""
        return petsc_words(self.solver.petsc)


def field_names(kind) -> list:
    return [f.name for f in fields(kind)]
