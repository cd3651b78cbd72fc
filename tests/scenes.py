"""Small scenes for tests: coarse meshes, the reference paper's materials, and custom
displacement constraints for the tests of the lower layers."""
import numpy as np

from pfpetsc.fem.constraints import ResolvedSet
from pfpetsc.problem.loading import Loading
from pfpetsc.scene import scene_from_dict
from pfpetsc.scene.params import Params

# coarse sizes: the tests mesh in well under a second
BASE = {"mesh.h_fine": 0.002, "mesh.h_coarse": 0.01}

# eps_xx = load, nothing else prescribed: custom constraint sets carry their values per
# unit load in the eps_xx column of their coefficients
UNIAXIAL = Loading((1.0, 0.0, 0.0), (True, False, False))


def params(base: dict | None = None, **kw) -> Params:
    """Parameters of a validated scene: the defaults, BASE, `base`, then `kw` (dotted keys
    or keyword-friendly ones, "mesh__h_fine")."""
    sets = dict(BASE)
    sets.update(base or {})
    sets.update({k.replace("__", "."): v for k, v in kw.items()})
    return Params.from_scene(scene_from_dict({}, overrides=sets))


def sets_per_unit_load(spec) -> list:
    """Constraint sets from [(local vertices, component, values at unit load)]."""
    out = []
    for i, (v, c, values) in enumerate(spec):
        v = np.asarray(v, dtype=np.int64)
        coeff = np.zeros((len(v), 3))
        coeff[:, 0] = values
        out.append(ResolvedSet(f"test{i}", v, c, coeff))
    return out


def cell_problem(lm, p, comm=None):
    """The displacement problem of the scene's own cell constraints and loading (as a
    Simulation builds it)."""
    from pfpetsc.problem.displacement import DisplacementProblem
    from pfpetsc.problem.simulation import cell_setup
    _, loading, sets = cell_setup(lm, p)
    return DisplacementProblem(lm, p, sets, loading, comm)


def shared_dir(tmp_path_factory, name):
    """One folder name on every rank (rank 0's temporary directory)."""
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    d = str(tmp_path_factory.mktemp(name)) if comm.Get_rank() == 0 else None
    return comm.bcast(d, root=0)


def damage_hessian_paths(D, rng):
    """A random history field, the damage Hessian assembled twice into D.A (the first
    assembly decides the in-place path, the second writes in place), and the same Hessian
    through setValuesLocalCSR into a copy: (D.A, that copy)."""
    D._psi = rng.uniform(0.0, 1.0, size=len(D.cells))
    for _ in range(2):
        D.hessian(D.x, D.A)
    general = D.A.duplicate()
    general.zeroEntries()
    D.op.scatter._mat_orders[general.handle] = (general, None)   # the setValues path
    D.op.add_hessian(general, D._psi)
    general.assemble()
    return D.A, general


def mesh_of(p, comm=None):
    from petsc4py import PETSc
    from pfpetsc.mesh.build import build_mesh
    return build_mesh(p.geometry, p.mesh, PETSc.COMM_WORLD if comm is None else comm)
