"""scripts/bench/monolithic_probe.py (issue 15, item 3): its coupled Jacobian against finite
differences, its Newton fixed point against alternate minimisation converged tightly, and
its refusals, on a coarse plate with a hole."""
import os
import re
import sys

import pytest

from cli_helpers import ROOT

sys.path.insert(0, os.path.join(ROOT, "meshes"))
sys.path.insert(0, os.path.join(ROOT, "scripts", "bench"))
import monolithic_probe  # noqa: E402
import plate_with_hole  # noqa: E402

SCENE = """[geometry]
kind = "msh"
msh = "{msh}"
symmetry = "full"

[materials.matrix]
E = 210000.0
nu = 0.3
Gc = 2.7
l = 0.024
fracture = true

[model]
split = "hybrid"
damage = "AT2"
irreversibility = "history"
residual_stiffness = 1e-6

[loading]
max_strain = 0.005
initial_step = 0.001
max_step = 0.001
stop_drop = 1.0
onset_refine = false

[solver]
acceleration = "none"

[output]
fields = false
plots = false
"""


@pytest.fixture(scope="module")
def plate_scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("mono")
    msh = d / "plate.msh"
    plate_with_hole.make(msh, 0.05)
    path = d / "plate.toml"
    path.write_text(SCENE.format(msh=msh))
    return str(path)


def test_coupled_jacobian_matches_finite_differences_and_newton_converges(plate_scene, capsys):
    assert monolithic_probe.main([plate_scene, "--step", "4", "--fd"]) == 0
    out = capsys.readouterr().out
    err = float(re.search(r"finite-difference check: ([\d.e+-]+)", out).group(1))
    assert err < 1e-7, out
    m = re.search(r"monolithic Newton: converged after (\d+) iterations", out)
    assert m and int(m.group(1)) <= 8, out


def test_newton_polish_reaches_the_fixed_point_of_alternate_minimisation(plate_scene, capsys):
    """The probe's Newton from a loose staggered state against alternate minimisation
    converged to 1e-10: the same equations, so the same stresses."""
    from pfpetsc.problem.simulation import Simulation
    from pfpetsc.scene import load_scene
    from pfpetsc.scene.params import Params
    sim = Simulation(Params.from_scene(load_scene(plate_scene, ["solver.staggered_tol=1e-10",
                                                                "solver.staggered_max_it=2000"])))
    ref = []
    for s in range(1, 5):
        sim.solve_at(s * 1e-3)
        ref.append(sim.disp.average_stresses()[0])
        sim.accept()
    assert monolithic_probe.main([plate_scene, "--polish", "3e-2", "--steps", "4"]) == 0
    out = capsys.readouterr().out
    got = [float(x) for x in re.findall(r"-> ([\d.e+-]+)", out)]
    assert len(got) == 4, out
    assert got == pytest.approx(ref, rel=1e-8), (got, ref)
    # and the loose staggered state itself was not already there (the test can fail)
    loose = [float(x) for x in re.findall(r"stress ([\d.e+-]+) ->", out)]
    assert abs(loose[-1] - ref[-1]) > 1e-6 * abs(ref[-1]), (loose, ref)


@pytest.mark.parametrize("args,msg", [
    (["--step", "0"], "--step 0"),
    (["--step", "9"], "the scene has 5 steps"),
    (["--polish", "0"], "--polish 0.0"),
    (["--step", "2", "--set", "model.split=spectral"], "model.split = spectral"),
])
def test_bad_input_is_one_message(plate_scene, capsys, args, msg):
    try:
        code = monolithic_probe.main([plate_scene] + args)
    except SystemExit as e:     # argparse's own refusals
        code = e.code
    err = capsys.readouterr().err
    assert code == 2 and msg in err and "Traceback" not in err, err
