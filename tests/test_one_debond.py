"""The one-debond case on a half cell: the unperturbed cell finds the symmetric solution
(a debond at each pole), the built-in perturbation (a 1 % weaker 3° arc at the right pole,
`single-fiber-half`) a single debond on the right, on the same mesh
(docs/bench/one_debond_2026-12-16.md). Coarse matrix (h_fine = 2 l), the interface at l:
about 50 s on one core for both runs."""
import csv

from petsc4py import PETSc

from pfpetsc.problem.run import run_scene
from pfpetsc.scene import load_scene
from pfpetsc.scene.params import Params

MESH = ["mesh.h_fine=0.0018", "mesh.h_interface=0.0009", "mesh.h_coarse=0.01",
        "loading.max_strain=0.0205", "output.fields=false", "output.plots=false"]


def broken_halves(folder):
    """Broken interface points at the last step, on the right (|angle| < 89.5°) and the left
    (|angle| > 90.5°) half of the fiber."""
    rows = list(csv.DictReader(open(folder / "interface.csv")))
    last = max(int(r["step"]) for r in rows)
    ang = [abs(float(r["angle_deg"])) for r in rows
           if int(r["step"]) == last and r["broken"] == "1"]
    return sum(a < 89.5 for a in ang), sum(a > 90.5 for a in ang)


def run(name, tmp_path, *sets):
    out = tmp_path / name
    params = Params.from_scene(load_scene(name, MESH + list(sets)))
    assert run_scene(params, out, verbosity=0, comm=PETSc.COMM_SELF) == 0
    return out


def test_weak_spot_gives_one_debond_where_the_symmetric_cell_gives_two(tmp_path):
    sym = run("single-fiber", tmp_path, "geometry.symmetry=half")
    right, left = broken_halves(sym)
    assert right > 10 and left > 10 and abs(right - left) <= 1      # two debonds

    one = run("single-fiber-half", tmp_path)
    right, left = broken_halves(one)
    assert right > 10 and left == 0                                 # one, on the right
