"""The one-debond perturbations: per-point interface parameters
(problem.displacement.interface_law: the tough side, its strength, the weak spot at the
right pole, about each point's fiber centre), the fiber off centre (geometry.offset_x),
the validation of their keys and the report's choice of the paper's row. No PETSc solve."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from pfpetsc.mesh.cell import single_fiber
from pfpetsc.mesh.meshdata import MeshError
from pfpetsc.problem.displacement import interface_law
from pfpetsc.scene import SceneError, load_scene
from pfpetsc.scene.params import Params

R = 0.0125


def problems_of(*args):
    with pytest.raises(SceneError) as info:
        load_scene(*args)
    return info.value.problems


def law_of(sets, centre=(0.0, 0.0), angles_deg=None):
    """The law on points of one fiber at `angles_deg` (polar, about `centre`), two points
    per cohesive cell as the assembly orders them."""
    ip = Params.from_scene(load_scene(None, ["geometry.symmetry=full"] + sets)).interface
    a = np.radians(np.asarray(angles_deg, float))
    pts = np.column_stack([centre[0] + R * np.cos(a), centre[1] + R * np.sin(a)])
    lm = SimpleNamespace(fibers=[(centre[0], centre[1], R)],
                         coh_fiber=np.zeros(len(pts) // 2, dtype=int), min_image=lambda d: d)
    return ip, interface_law(lm, ip, pts)


ANGLES = [0.0, 3.0, 5.0, 10.0, 60.0, 90.0, 135.0, 180.0, -4.0, -5.0, -30.0, -170.0]


def test_defaults_keep_the_scalar_strengths():
    ip, law = law_of([], angles_deg=ANGLES)
    assert law.sigma_c == ip.sigma_c and law.tau_c == ip.tau_c
    assert isinstance(law.sigma_c, float) and isinstance(law.tau_c, float)
    assert np.all(law.G_Ic == ip.G_Ic) and np.all(law.G_IIc == ip.G_IIc)
    # the tough side alone (toughness only) keeps them scalar too
    ip, law = law_of(["interface.tough_side=left", "interface.tough_factor=2"],
                     angles_deg=ANGLES)
    assert isinstance(law.sigma_c, float) and law.sigma_c == 75.0


@pytest.mark.parametrize("centre", [(0.0, 0.0), (0.0004, 0.0)])
def test_tough_side_scales_toughness_and_strength(centre):
    ip, law = law_of(["interface.tough_side=left", "interface.tough_factor=2",
                      "interface.tough_strength_factor=1.5"], centre, ANGLES)
    left = np.cos(np.radians(ANGLES)) < -1e-12
    assert np.allclose(law.G_Ic, np.where(left, 2 * ip.G_Ic, ip.G_Ic), rtol=1e-15)
    assert np.allclose(law.G_IIc, np.where(left, 2 * ip.G_IIc, ip.G_IIc), rtol=1e-15)
    assert np.allclose(law.sigma_c, np.where(left, 1.5 * ip.sigma_c, ip.sigma_c), rtol=1e-15)
    assert np.allclose(law.tau_c, np.where(left, 1.5 * ip.tau_c, ip.tau_c), rtol=1e-15)
    # the stiffness sigma_c^2 / (2 G_Ic) of the tough side: 1.5^2 / 2 of the other's
    assert np.allclose(law.kn0[left], 1.125 * law.kn0[~left][0], rtol=1e-14)


@pytest.mark.parametrize("centre", [(0.0, 0.0), (-0.0006, 0.0)])
def test_weak_spot_weakens_the_arc_at_the_right_pole_only(centre):
    ip, law = law_of(["interface.weak_spot_deg=5", "interface.weak_spot_factor=0.9"],
                     centre, ANGLES)
    weak = np.abs(np.asarray(ANGLES)) <= 5.0          # 0, 3, 5, -4, -5: the ends count
    assert weak.tolist() == [True, True, True, False, False, False, False, False,
                             True, True, False, False]
    assert np.allclose(law.sigma_c, np.where(weak, 0.9 * 75.0, 75.0), rtol=1e-15)
    assert np.allclose(law.tau_c, np.where(weak, 0.9 * 90.0, 90.0), rtol=1e-15)
    assert np.all(law.G_Ic == ip.G_Ic) and np.all(law.G_IIc == ip.G_IIc)   # toughness stays


def test_weak_spot_and_strong_tough_side_combine():
    _, law = law_of(["interface.tough_side=right", "interface.tough_factor=1",
                     "interface.tough_strength_factor=2", "interface.weak_spot_deg=5",
                     "interface.weak_spot_factor=0.5"], angles_deg=[0.0, 60.0, 135.0, 180.0])
    assert np.allclose(law.sigma_c, [75.0, 150.0, 75.0, 75.0])


def test_points_of_each_fiber_about_its_own_centre():
    """Two fibers: the weak spot sits at each fiber's own right pole."""
    ip = Params.from_scene(load_scene("two-fibers", ["interface.weak_spot_deg=10",
                                                     "interface.weak_spot_factor=0.8"])).interface
    c2 = (0.02, 0.01)
    pts = np.array([[R, 0.0], [-R, 0.0], [c2[0] + R, c2[1]], [c2[0], c2[1] + R]])
    lm = SimpleNamespace(fibers=[(0.0, 0.0, R), (c2[0], c2[1], R)], coh_fiber=np.array([0, 1]),
                         min_image=lambda d: d)
    law = interface_law(lm, ip, pts)
    assert np.allclose(law.sigma_c, [60.0, 75.0, 60.0, 75.0])


# ------------------------------------------------------------------ the fiber off centre
def test_offset_fiber_geometry():
    g = single_fiber(R, 0.2, "half", offset_x=0.0005)
    assert (g.fibers[0].x, g.fibers[0].y) == (0.0005, 0.0)
    assert g.mirrors() == [(True, False)]            # still mirrored about y = 0
    assert single_fiber(R, 0.2, "full", -0.001).fibers[0].x == -0.001
    assert single_fiber(R, 0.2, "quarter").fibers[0].x == 0.0
    with pytest.raises(MeshError, match="quarter cell needs the fiber centre"):
        single_fiber(R, 0.2, "quarter", offset_x=0.0005)
    with pytest.raises(MeshError, match="does not fit"):
        single_fiber(R, 0.2, "half", offset_x=0.09)
    with pytest.raises(MeshError, match="finite"):
        single_fiber(R, 0.2, "half", offset_x=math.nan)


def test_offset_fiber_is_meshed_off_centre():
    pytest.importorskip("gmsh")
    from pfpetsc.mesh.mesher import single_fiber as mesh_single_fiber
    dx = 0.002
    m = mesh_single_fiber(R, 0.1, "half", 0.0015, 0.01, offset_x=dx)
    assert m.fibers == [(dx, 0.0, R)]
    p = m.points[m.interface_edges.ravel()]
    assert np.allclose(np.hypot(p[:, 0] - dx, p[:, 1]), R, rtol=1e-12, atol=0)
    assert p[:, 0].min() == pytest.approx(dx - R) and p[:, 0].max() == pytest.approx(dx + R)


@pytest.mark.parametrize("sets, debonds", [
    ([], 2),
    (["geometry.symmetry=half"], 2),
    (["geometry.symmetry=half", "interface.tough_side=left", "interface.tough_factor=2"], 1),
    (["geometry.symmetry=half", "interface.tough_side=left",
      "interface.tough_strength_factor=1.1"], 1),
    (["geometry.symmetry=half", "interface.weak_spot_deg=3",
      "interface.weak_spot_factor=0.95"], 1),
    (["geometry.symmetry=half", "geometry.offset_x=0.0005"], 1),
])
def test_report_compares_a_perturbed_cell_with_the_one_debond_row(sets, debonds):
    from pfpetsc.post.report import PAPER_ANGLES, report_text
    text = report_text({"scene": load_scene(None, sets).data})
    td, tk = PAPER_ANGLES[debonds]
    assert f"paper: Table 2, {debonds} debond" in text
    assert f"| - | {td:.0f} |" in text and f"| - | {tk:.0f} |" in text


def test_one_debond_perturbation_keys_validate():
    """tough_strength_factor, weak_spot_deg/_factor and geometry.offset_x: ranges, the
    quarter cell's fiber centre, the fit of an offset fiber, the no-effect warnings."""
    half = ["geometry.symmetry=half"]
    ok = load_scene(None, half + ["interface.tough_side=left", "interface.tough_factor=2",
                                  "interface.tough_strength_factor=1.2",
                                  "interface.weak_spot_deg=4", "interface.weak_spot_factor=0.95",
                                  "geometry.offset_x=-0.0005"])
    assert ok.warnings == []
    assert ok.get("geometry.offset_x") == -0.0005 and ok.get("interface.weak_spot_deg") == 4.0
    # a tougher side that is only stronger has an effect too
    assert load_scene(None, half + ["interface.tough_side=left",
                                    "interface.tough_strength_factor=1.2"]).warnings == []
    for sets, text in [
        (["interface.tough_strength_factor=0.9"], "interface.tough_strength_factor = 0.9: must "
                                                   "be >= 1"),
        (["interface.weak_spot_deg=-1"], "interface.weak_spot_deg = -1: must satisfy"),
        (["interface.weak_spot_deg=180"], "interface.weak_spot_deg = 180: must satisfy"),
        (["interface.weak_spot_factor=1.1"], "interface.weak_spot_factor = 1.1: must satisfy"),
        (["interface.weak_spot_factor=0"], "interface.weak_spot_factor = 0: must satisfy"),
        (["geometry.offset_x=0.0005"], 'geometry.offset_x = 0.0005: symmetry = "quarter" needs'),
        (half + ["geometry.offset_x=0.0875"], "geometry.radius = 0.0125 (offset_x = 0.0875): the "
                                             "fiber must stay"),
        (half + ["geometry.offset_x=-0.0875"], "|offset_x| + 1.01 * radius < 0.1"),
        (["geometry.offset_x=true"], "geometry.offset_x = true: must be a number"),
    ]:
        probs = problems_of(None, sets)
        assert len(probs) == 1 and text in probs[0], (sets, probs)
    assert load_scene(None, half + ["geometry.offset_x=0.087"]).warnings == []
    warn = {
        ("interface.tough_strength_factor=2",): 'tough_strength_factor = 2 has no effect with '
                                                'interface.tough_side = "none"',
        ("interface.weak_spot_deg=5",): "weak_spot_deg = 5 has no effect",
        ("interface.weak_spot_factor=0.5",): "weak_spot_factor = 0.5 has no effect",
        ("interface.weak_spot_deg=5", "interface.weak_spot_factor=0.5"): "mirrors the weak spot",
        ("geometry.kind=two_fibers", "geometry.offset_x=0.001"): 'geometry.offset_x is ignored',
    }
    for sets, text in warn.items():
        w = load_scene(None, list(sets)).warnings
        assert len(w) == 1 and text in w[0], (sets, w)
