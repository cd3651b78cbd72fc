"""Scale-aware stopping tests of the u-solve and the precomputed element matrices of the
isotropic splits (issue 15), on a scene without fibers: a plate with a hole."""
import csv
import os
import sys

import numpy as np
import pytest

from pfpetsc.scene import scene_from_dict
from pfpetsc.scene.params import Params
from pfpetsc.solvers.newton import ATOL_REL, ROUNDOFF, scaled_atol

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "meshes"))
import plate_with_hole  # noqa: E402

# the plate (E = 210 GPa, Gc = 2.7 N/mm, l = 0.024 mm), coarse
PLATE = {"E": 210e3, "nu": 0.3, "Gc": 2.7, "l": 0.024}


@pytest.fixture(scope="module")
def plate_msh(tmp_path_factory):
    path = tmp_path_factory.mktemp("plate") / "plate.msh"
    plate_with_hole.make(path, 0.05)
    return str(path)


def plate_params(msh, scale=1.0, split="hybrid", steps=3, inc=2e-3, **extra):
    """The plate scene with every force scaled by `scale` (E and Gc: stresses, reactions
    and energies scale with it, the damage does not)."""
    sets = {"geometry.kind": "msh", "geometry.msh": msh, "geometry.symmetry": "full",
            "materials.matrix.E": PLATE["E"] * scale, "materials.matrix.nu": PLATE["nu"],
            "materials.matrix.Gc": PLATE["Gc"] * scale, "materials.matrix.l": PLATE["l"],
            "model.split": split, "loading.max_strain": steps * inc,
            "loading.initial_step": inc, "loading.max_step": inc, "loading.stop_drop": 1.0,
            "loading.onset_refine": False, "solver.acceleration": "none",
            "output.fields": False, "output.plots": False}
    sets.update(extra)
    return Params.from_scene(scene_from_dict({}, overrides=sets))


def test_scaled_atol_is_relative_with_a_round_off_floor():
    assert scaled_atol(2.0) == pytest.approx(2.0 * ATOL_REL)
    assert scaled_atol(3.0, rel=1e-20) == pytest.approx(3.0 * ROUNDOFF)
    assert 0.0 < scaled_atol(0.0) < 1e-200


@pytest.mark.parametrize("split", ["none", "hybrid"])
def test_isotropic_split_element_matrices_equal_the_kernel_tangent(plate_msh, split):
    from pfpetsc.problem.simulation import Simulation
    sim = Simulation(plate_params(plate_msh, split=split))
    b = sim.disp.bulk
    rng = np.random.default_rng(0)
    u = rng.normal(scale=1e-3, size=b.nloc)
    d = rng.uniform(0.0, 0.9, size=len(sim.disp.d))
    _, C = b._stress_tangent(u, d)
    ref = b.element_matrices(C)
    fast = b._k0() * b.degradation(d)
    assert np.max(np.abs(fast - ref)) <= 1e-13 * np.max(np.abs(ref))


def _history(out):
    with open(os.path.join(out, "history.csv")) as f:
        return [r for r in csv.DictReader(f) if int(r["step"]) > 0]


@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_the_run_does_not_depend_on_the_force_units(plate_msh, tmp_path, scale):
    """E and Gc times `scale`: the same iterations (staggered, Newton, CG) at every step,
    the damage the same and the stresses scaled. A fixed absolute tolerance fails this:
    at 1e6 it sits below the residual's round-off, at 1e-6 it accepts the initial guess."""
    from pfpetsc.problem.run import run_scene
    rows = {}
    for s in (1.0, scale):
        out = tmp_path / f"s{s:g}"
        assert run_scene(plate_params(plate_msh, scale=s), out, verbosity=0) == 0
        rows[s] = _history(out)
    ref, other = rows[1.0], rows[scale]
    assert len(ref) == len(other) == 3
    for a, b in zip(ref, other):
        for key in ("staggered", "newton", "linear"):
            assert a[key] == b[key], (key, a[key], b[key])
        assert float(b["stress_x"]) == pytest.approx(scale * float(a["stress_x"]), rel=1e-7)
        assert float(b["max_damage"]) == pytest.approx(float(a["max_damage"]), rel=1e-7)
    assert float(ref[-1]["max_damage"]) > 0.05   # the damage did evolve
