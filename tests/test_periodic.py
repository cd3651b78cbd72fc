"""Periodic RVE cells: the identified (torus) mesh, periodic boundary conditions under a
macro strain with free components, against exact references: the uniform-strain patch
test, the elastic response of a cell against its 2 x 2 tiling on matched meshes, the
Hashin-Shtrikman bounds, 1 against 2 ranks, and the bad input of issue 16."""
import dataclasses

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from pfpetsc.mesh.build import distribute_mesh
from pfpetsc.mesh.cohesive import split_interfaces
from pfpetsc.mesh.from_arrays import build_mesh_data
from pfpetsc.mesh.meshdata import MeshError
from pfpetsc.mesh.packing import pack
from pfpetsc.mesh.periodic import identify
from pfpetsc.mesh.rve_mesher import mesh_packing
from pfpetsc.physics.elasticity import lame
from pfpetsc.problem.displacement import MACRO_RTOL, DisplacementProblem
from pfpetsc.problem.loading import Loading
from pfpetsc.problem.simulation import cell_setup
from scenes import params

R = 0.0035
EM, NUM = 2800.0, 0.33


def small_packing(seed=3, n=6, vf=0.4):
    return pack(n_fibers=n, vf=vf, radius=R, seed=seed)


def small_mesh(seed=3, h=0.0012, n=6, vf=0.4):
    md = mesh_packing(small_packing(seed, n, vf), h, 2 * h)
    md.periodic = True
    return md


def no_interface(md):
    """The same mesh with fibers bonded by shared nodes (no cohesive cells)."""
    return dataclasses.replace(md, interface_edges=np.zeros((0, 2), np.int64),
                               interface_fiber=np.zeros(0, np.int64))


def local_mesh(md, comm=None):
    comm = PETSc.COMM_WORLD if comm is None else comm
    return distribute_mesh(md if comm.getRank() == 0 else None, comm)


# homogeneous: fibers of the matrix material; stiff, unbreakable interface; no bulk fracture
HOMOGENEOUS = {"materials.fiber.E": EM, "materials.fiber.nu": NUM, "interface.breakable": False,
               "materials.matrix.fracture": False}
# paper materials, stiff unbreakable interface (G = 1e-8: K = sigma_c^2 / (2 G) = 2.8e11)
BONDED = {"interface.breakable": False, "interface.G_Ic": 1e-8, "interface.G_IIc": 1e-8,
          "materials.matrix.fracture": False}


def problem(lm, p, loading, comm=None):
    _, _, sets = cell_setup(lm, p)
    return DisplacementProblem(lm, p, sets, loading, comm or lm.dm.comm)


def stress_at(lm, p, eps, controlled=(True, True, True), comm=None):
    dp = problem(lm, p, Loading(eps, controlled), comm)
    dp.set_load(1.0)
    dp.solve()
    return dp


def stiffness(lm, p, e=1e-4, comm=None):
    """The 3 x 3 homogenized stiffness (Voigt, engineering shear) from three load cases."""
    return np.column_stack([stress_at(lm, p, e * np.eye(3)[k], comm=comm).homogenized_stress()
                            for k in range(3)]) / e


def plane_strain_C(E, nu):
    lam, mu = lame(E, nu)
    return np.array([[lam + 2 * mu, lam, 0], [lam, lam + 2 * mu, 0], [0, 0, mu]])


# ---------------------------------------------------------------- the identified mesh
def test_identify_maps_every_seam_node_to_a_lattice_translate():
    md = small_mesh()
    sm = split_interfaces(md)
    ident, per = identify(sm, md.bounds)
    L = md.bounds[1] - md.bounds[0]
    right, top = (np.unique(sm.boundary[k]) for k in ("right", "top"))
    slaves = np.union1d(right, top)
    assert len(ident.points) == len(sm.points) - len(slaves)
    # every point is its vertex translated by a lattice vector, the slaves by a nonzero one
    assert np.allclose(per.shift / L, np.round(per.shift / L), atol=1e-12)
    assert np.allclose(ident.points[per.master] + per.shift, sm.points, atol=1e-15)
    assert np.all(np.any(per.shift[slaves] != 0, axis=1))
    assert np.all(per.shift[np.setdiff1d(np.arange(len(sm.points)), slaves)] == 0)
    # the four corners are one vertex; both copies of a split seam node keep their kind
    corners = [np.argmin(np.hypot(*(sm.points - c).T)) for c in [(0, 0), (L, 0), (0, L), (L, L)]]
    assert len(set(per.master[corners])) == 1
    coh_full = sm.cohesive
    assert np.array_equal(per.master[coh_full], ident.cohesive)
    assert np.all(ident.cohesive[:, 0] != ident.cohesive[:, 2])


def test_a_mesh_whose_edges_do_not_match_is_refused():
    md = small_mesh()
    pts = md.points.copy()
    right = np.unique(md.boundary["right"])
    inner = right[(pts[right, 1] > 1e-3) & (pts[right, 1] < md.bounds[3] - 1e-3)]
    pts[inner[0], 1] += 1e-4          # one node moved along the right edge
    sm = split_interfaces(dataclasses.replace(md, points=pts))
    with pytest.raises(MeshError, match="not periodic.*right edge.*no partner"):
        identify(sm, md.bounds)


# ---------------------------------------------------------------- patch tests
@pytest.mark.mpi
def test_patch_uniform_strain_to_round_off():
    """One material, no cohesive cells: the strain is the macro strain in every cell (the
    seam cells included) and the homogenized stress is C eps, to round-off, for a
    prescribed macro strain with all three components."""
    lm = local_mesh(no_interface(small_mesh()))
    p = params(HOMOGENEOUS)
    eps = np.array([1e-3, -2e-4, 5e-4])
    dp = stress_at(lm, p, eps)
    e = dp.bulk.strains(dp.u)
    dev = lm.comm.allreduce(float(np.abs(e - eps).max()) if len(e) else 0.0, op=MPI.MAX)
    assert dev <= 1e-12 * np.abs(eps).max()
    assert lm.comm.allreduce(len(dp.bulk.seam)) > 0     # the seam cells are among them
    want = plane_strain_C(EM, NUM) @ eps
    assert np.allclose(dp.homogenized_stress(), want, rtol=1e-11, atol=0)


@pytest.mark.mpi
def test_patch_uniaxial_mixed_control_is_exact():
    """eps_xx prescribed, sigma_yy = sigma_xy = 0 by the free macro strains: eps_yy is the
    plane-strain Poisson contraction -lam / (lam + 2 mu) eps_xx and gamma_xy = 0."""
    lm = local_mesh(no_interface(small_mesh()))
    p = params(HOMOGENEOUS)
    dp = stress_at(lm, p, (1e-3, 0.0, 0.0), controlled=(True, False, False))
    lam, mu = lame(EM, NUM)
    e = dp.macro_strain()
    assert e[1] == pytest.approx(-lam / (lam + 2 * mu) * 1e-3, rel=1e-9)
    assert abs(e[2]) <= 1e-12
    s = dp.homogenized_stress()
    assert abs(s[1]) <= MACRO_RTOL * abs(s[0]) and abs(s[2]) <= MACRO_RTOL * abs(s[0])
    assert s[0] == pytest.approx((lam + 2 * mu - lam ** 2 / (lam + 2 * mu)) * 1e-3, rel=1e-9)
    assert dp.macro_passes == 1      # linear: one condensed Newton correction


def _mixed_on_gamg(lm, p, tangent_rtol):
    db = PETSc.Options()
    db["u_tangent_rtol"] = tangent_rtol
    db["u_direct_limit"] = "0"
    try:
        dp = problem(lm, p, Loading((1e-3, 0.0, 0.0), (True, False, False)))
    finally:
        db.delValue("u_tangent_rtol")
        db.delValue("u_direct_limit")
    ksp = dp.solver.snes.getKSP()
    own = ksp.getTolerances()[0]
    dp.set_load(1.0)
    dp.solve()
    assert ksp.getPC().getType() == "gamg"
    assert ksp.getTolerances()[0] == own          # restored after every tangent solve
    return dp


@pytest.mark.parametrize("rtol", ["1e-4", "1e-2"])
def test_a_looser_condensed_tangent_reaches_the_same_macro_strain(rtol):
    """-u_tangent_rtol: the condensed tangent's CG stops early; the macro loop still ends
    at MACRO_RTOL, at the macro strain of the exact tangent, with more passes at most.
    Fibers stiffer than the matrix (the fluctuation is not zero) and GAMG (CG takes many
    iterations; a fresh factor converges in one)."""
    lm = local_mesh(no_interface(small_mesh()))
    p = params(BONDED)
    ref = _mixed_on_gamg(lm, p, "0")
    dp = _mixed_on_gamg(lm, p, rtol)
    assert dp.solver.tangent_rtol == float(rtol) and ref.solver.tangent_rtol == 0.0
    s = dp.homogenized_stress()
    assert abs(s[1]) <= MACRO_RTOL * abs(s[0]) and abs(s[2]) <= MACRO_RTOL * abs(s[0])
    assert np.allclose(dp.macro_strain(), ref.macro_strain(), rtol=0, atol=1e-11)
    assert dp.macro_passes >= ref.macro_passes
    if rtol == "1e-2":               # a poor tangent: the loop needed more corrections
        assert dp.macro_passes > ref.macro_passes


def test_patch_stiff_interface_deviation_is_the_interface_compliance():
    """With cohesive cells the uniform strain is exact only for a rigid interface: the
    springs need a jump t / K to carry the traction. The deviation from the uniform strain
    is linear in the compliance 1/K (halving G halves it, to 2 %) and tends to round-off."""
    md = small_mesh()
    lm = local_mesh(md, PETSc.COMM_SELF)
    eps = np.array([1e-3, -2e-4, 5e-4])
    devs = []
    for G in (4e-8, 2e-8):
        p = params(dict(HOMOGENEOUS, **{"interface.G_Ic": G, "interface.G_IIc": G}))
        dp = stress_at(lm, p, eps, comm=PETSc.COMM_SELF)
        devs.append(float(np.abs(dp.bulk.strains(dp.u) - eps).max()))
    assert devs[1] / devs[0] == pytest.approx(0.5, rel=0.02)
    assert devs[1] < 1e-4 * np.abs(eps).max()


# ---------------------------------------------------------------- invariance and bounds
def tile_mesh(md, k: int):
    """The k x k repetition of a periodic mesh, nodes on the inner seams merged: a mesh
    matched to the cell's, so the two must have the same elastic response to round-off."""
    xmin, xmax, ymin, ymax = md.bounds
    L = xmax - xmin
    n = len(md.points)
    shifts = [(a, b) for a in range(k) for b in range(k)]
    pts = np.concatenate([md.points + np.array([a * L, b * L]) for a, b in shifts])
    key = np.round(pts / (1e-9 * L)).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()

    def rep(e):
        return np.concatenate([inv[e + i * n] for i in range(len(shifts))])

    fibers = [(x + a * L, y + b * L, r) for a, b in shifts for (x, y, r) in md.fibers]
    bnd = {}
    for name, sel in (("left", lambda a, b: a == 0), ("right", lambda a, b: a == k - 1),
                      ("bottom", lambda a, b: b == 0), ("top", lambda a, b: b == k - 1)):
        bnd[name] = np.concatenate([inv[md.boundary[name] + i * n]
                                    for i, (a, b) in enumerate(shifts) if sel(a, b)])
    out = build_mesh_data(pts[first], rep(md.triangles), np.tile(md.cell_material, k * k),
                          md.materials, rep(md.interface_edges),
                          np.zeros(len(md.interface_edges) * k * k, np.int64), ["interface"],
                          bnd, fibers=fibers, source="tiled")
    out.periodic = True
    return out


def test_cell_and_its_tiling_have_the_same_stiffness():
    md = small_mesh(n=4, vf=0.35, h=0.0015)
    p = params(BONDED)
    C1 = stiffness(local_mesh(md, PETSc.COMM_SELF), p, comm=PETSc.COMM_SELF)
    C2 = stiffness(local_mesh(tile_mesh(md, 2), PETSc.COMM_SELF), p, comm=PETSc.COMM_SELF)
    assert np.abs(C2 - C1).max() <= 1e-6 * np.abs(C1).max()


def hashin_shtrikman(km, mm, kf, mf, vf):
    """Bounds of the plane-strain (transverse) bulk modulus k = lam + mu and shear modulus
    (Hashin 1965), fibers stiffer than the matrix."""
    vm = 1 - vf
    k = (km + vf / (1 / (kf - km) + vm / (km + mm)), kf + vm / (1 / (km - kf) + vf / (kf + mf)))
    m = (mm + vf / (1 / (mf - mm) + vm * (km + 2 * mm) / (2 * mm * (km + mm))),
         mf + vm / (1 / (mm - mf) + vf * (kf + 2 * mf) / (2 * mf * (kf + mf))))
    return k, m


def test_bonded_composite_lies_within_the_hashin_shtrikman_bounds():
    md = small_mesh(n=8, vf=0.5, h=0.0012)
    p = params(BONDED)
    C = stiffness(local_mesh(md, PETSc.COMM_SELF), p, comm=PETSc.COMM_SELF)
    a = np.abs(np.linalg.det(np.stack([md.points[md.triangles[:, 1]] - md.points[md.triangles[:, 0]],
                                       md.points[md.triangles[:, 2]] - md.points[md.triangles[:, 0]]],
                                      axis=1))) / 2
    L = md.bounds[1] - md.bounds[0]
    vf = a[md.cell_material != md.materials.index("matrix")].sum() / L ** 2
    lm_, mm_ = lame(EM, NUM)
    lf, mf = lame(201000.0, 0.22)
    (klo, khi), (mlo, mhi) = hashin_shtrikman(lm_ + mm_, mm_, lf + mf, mf, vf)
    k = (C[0, 0] + C[1, 1] + C[0, 1] + C[1, 0]) / 4
    mu = 0.5 * (C[2, 2] + (C[0, 0] + C[1, 1] - C[0, 1] - C[1, 0]) / 4)
    assert klo < k < khi, (klo, k, khi)
    assert mlo < mu < mhi, (mlo, mu, mhi)
    assert np.allclose(C, C.T, rtol=0, atol=1e-8 * np.abs(C).max())


# ---------------------------------------------------------------- ranks
@pytest.mark.mpi
def test_one_and_two_ranks_give_the_same_response():
    """The uniaxial response of a bonded cell with its free macro strains, on the ranks of
    the run against one rank (each rank solves the serial problem on its own)."""
    md = small_mesh()
    p = params(BONDED)
    dist = stress_at(local_mesh(md), p, (1e-3, 0, 0), (True, False, False))
    serial = stress_at(local_mesh(md, PETSc.COMM_SELF), p, (1e-3, 0, 0), (True, False, False),
                       comm=PETSc.COMM_SELF)
    assert np.allclose(dist.homogenized_stress(), serial.homogenized_stress(), rtol=1e-8,
                       atol=1e-8 * abs(serial.homogenized_stress()[0]))
    assert np.allclose(dist.macro_strain(), serial.macro_strain(), rtol=1e-8, atol=1e-14)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("sets, says", [
    (["geometry.vf=0.85"], "vf = 0.85 .*impossible.*hexagonal packing"),
    (["geometry.min_gap=0.002"], "min_gap = 0.002 .*impossible"),
    (["geometry.cell=0.03", "geometry.fibers=[[0.01,0.01,0.0035],[0.015,0.01,0.0035]]"],
     "fibers 0 and 1 overlap"),
    (["geometry.kind=msh", "geometry.msh=MESH", "geometry.symmetry=periodic"],
     "the mesh is not periodic: the node at .* on the right edge has no partner"),
    (["geometry.symmetry=full"], 'geometry.symmetry = "full": kind = "rve" needs symmetry = '
                                 '"periodic"'),
    (["geometry.shift=[0.1]"], "geometry.shift = \\[0.1\\]: must be \\[dx, dy\\]"),
])
def test_bad_rve_input_is_one_line_and_exit_2(tmp_path, sets, says):
    import re
    from pathlib import Path
    from cli_helpers import cli
    mesh = str(Path(__file__).resolve().parents[1] / "meshes" / "example_two_fibers.msh")
    args = ["mesh", "rve-tension", "--out", str(tmp_path / "m")]
    for s in sets:
        args += ["--set", s.replace("MESH", mesh)]
    r = cli(args, tmp_path)
    assert r.returncode == 2, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("pfpetsc: error")]
    assert len(errors) == 1 and re.search(says, errors[0]), r.stderr
    assert "Traceback" not in r.stderr


def test_a_shifted_window_of_the_same_mesh_has_the_same_stiffness():
    """The periodic window moved by (dx, dy) over the same torus mesh (every vertex moved
    and wrapped back into the cell): other cells are now the seam cells, with other lattice
    shifts, and the response must not change. Matched meshes, so to round-off."""
    from pfpetsc.mesh.ordering import renumber_split_mesh
    from pfpetsc.mesh.plex import distribute
    md = small_mesh(n=4, vf=0.35, h=0.0015)
    p = params(BONDED)
    C0 = stiffness(local_mesh(md, PETSc.COMM_SELF), p, comm=PETSc.COMM_SELF)
    ident, per = identify(renumber_split_mesh(split_interfaces(md)), md.bounds)
    L = np.array(per.period)
    for shift in ((0.31, 0.0), (0.0, 0.47), (0.23, 0.71)):
        s = np.array(shift) * L
        moved = dataclasses.replace(ident, points=np.mod(ident.points + s, L))
        fibers = [(*np.mod(np.array(f[:2]) + s, L), f[2]) for f in md.fibers]
        lm = distribute(moved, md.materials, fibers, md.bounds, PETSc.COMM_SELF,
                        period=per.period)
        lm.fiber_materials = md.fiber_materials()
        C = stiffness(lm, p, comm=PETSc.COMM_SELF)
        assert np.abs(C - C0).max() <= 1e-8 * np.abs(C0).max(), shift


def test_a_periodic_user_mesh_runs_as_the_generated_cell(tmp_path):
    """A periodic .msh (here the generator's own file) given as geometry.kind = "msh" with
    symmetry = "periodic" is the same cell: the same unknowns and the same response."""
    from pfpetsc.mesh.build import build_mesh
    path = tmp_path / "cell.msh"
    md = mesh_packing(small_packing(), 0.0012, 0.0024, msh_path=path)
    md.periodic = True
    p = params(BONDED)
    user = params(dict(BONDED, **{"geometry.kind": "msh", "geometry.msh": str(path),
                                  "geometry.symmetry": "periodic"}))
    a = local_mesh(md, PETSc.COMM_SELF)
    b = build_mesh(user.geometry, user.mesh, PETSc.COMM_SELF)
    assert b.period == pytest.approx(a.period, rel=1e-12)
    sa = stress_at(a, p, (1e-3, 0, 0), (True, False, False), comm=PETSc.COMM_SELF)
    sb = stress_at(b, user, (1e-3, 0, 0), (True, False, False), comm=PETSc.COMM_SELF)
    assert sa.V.global_size == sb.V.global_size
    assert np.allclose(sb.homogenized_stress(), sa.homogenized_stress(), rtol=1e-8,
                       atol=1e-8 * abs(sa.homogenized_stress()[0]))


@pytest.mark.mpi
def test_near_null_space_is_rigid_away_from_the_seam():
    """The near-null space handed to GAMG on a periodic cell: three orthonormal vectors
    (both translations and the rotation, issue 17) that the stiffness maps to zero force at
    every vertex off the seam cells and away from the pinned vertex, where the modes are
    rigid; a dilation or a shear field is not (the check can fail)."""
    lm = local_mesh(small_mesh())
    dp = problem(lm, params(BONDED), Loading(np.array([1e-3, 0.0, 0.0]), (True, True, True)))
    dp.jacobian(dp.x, dp.A)
    off = np.zeros(len(lm.coords), dtype=bool)       # vertices where a mode is not rigid
    off[lm.tri[dp.bulk.seam].ravel()] = True
    pinned = dp.V.constrained.any(axis=1)
    off[lm.tri[np.any(pinned[lm.tri], axis=1)].ravel()] = True
    off[lm.coh[np.any(pinned[lm.coh], axis=1)].ravel()] = True
    # a vertex next to a seam cell of another rank is off too: sum the marks over ranks
    m = dp.V.vertex_mask
    marks = dp.V.local_vec()
    marks.zeroEntries()
    marks.getArray()[dp.V.vdof[m][off[m]].ravel()] = 1.0
    g = dp.V.global_vec()
    dp.V.to_global(marks, g)
    summed = dp.V.local_vec()
    summed.zeroEntries()
    dp.V.to_local(g, summed)
    off[m] |= summed.getArray()[dp.V.vdof[m]].max(axis=1) > 0
    comm = lm.comm

    def force_off_seam(g):
        y = g.duplicate()
        dp.A.mult(g, y)
        loc = dp.V.local_vec()
        loc.zeroEntries()
        dp.V.to_local(y, loc)
        f = np.abs(loc.getArray()[dp.V.vdof[dp.V.vertex_mask]])
        inner = f[~off[dp.V.vertex_mask]]
        return (comm.allreduce(float(inner.max()) if inner.size else 0.0, op=MPI.MAX)
                / comm.allreduce(float(f.max()) if f.size else 0.0, op=MPI.MAX))

    modes = dp._rigid_modes().getVecs()
    assert len(modes) == 3
    gram = np.array([[a.dot(b) for b in modes] for a in modes])
    assert np.allclose(gram, np.eye(3), atol=1e-12)
    for v in modes:
        assert force_off_seam(v) < 1e-10
    x, m = lm.coords, dp.V.vertex_mask
    for fx, fy in ((x[m, 0], x[m, 1]), (x[m, 1], x[m, 0])):     # dilation, shear
        loc = dp.V.local_vec()
        a = loc.getArray()
        a[:] = 0.0
        a[dp.V.vdof[m, 0]], a[dp.V.vdof[m, 1]] = fx, fy
        g = dp.V.global_vec()
        dp.V.dm.localToGlobal(loc, g, addv=PETSc.InsertMode.INSERT_VALUES)
        assert force_off_seam(g) > 1e-3
