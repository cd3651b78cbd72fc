"""Parallel HDF5 output (output/natural.py, output/checkpoint.py): every rank writes and
reads its own block of the natural numbering through PETSc's HDF5 viewer.

The reference is the gather to rank 0 (output/gather.py), an independent path: the
natural vectors, written and read back, must hold exactly what the gather gives, also on
a periodic cell's full mesh (each full point a copy of its vertex, the displacement
unfolded by the macro gradient). Checkpoints written on any number of ranks must read
back to the same rows, and one written in the older h5py-only layout (int8 flags, damage
as (N, 1)) must read as well. Marked `mpi`: also run on 2 and 4 ranks.
"""
import functools

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

h5py = pytest.importorskip("h5py")

from pfpetsc.mesh.build import build_mesh  # noqa: E402
from pfpetsc.output.checkpoint import (KIND, CheckpointError,  # noqa: E402
                                       read_checkpoint, write_checkpoint)
from pfpetsc.output.gather import (gather_cell_field, gather_cohesive_field,  # noqa: E402
                                   gather_vertex_field, serial_counts)
from pfpetsc.output.natural import NaturalLayout  # noqa: E402
from pfpetsc.output.xdmf import FieldWriter  # noqa: E402

from scenes import params  # noqa: E402
from test_periodic import local_mesh, small_mesh  # noqa: E402

COMM = PETSc.COMM_WORLD
MC = COMM.tompi4py()
RANK = MC.Get_rank()


@functools.lru_cache(maxsize=None)
def mesh(kind):
    if kind == "periodic":
        return local_mesh(small_mesh())
    p = params(geometry__symmetry=kind, mesh__h_fine=0.003, mesh__h_coarse=0.02)
    return build_mesh(p.geometry, p.mesh, COMM)


def fields(lm):
    """Functions of the mesh that are the same in any numbering, per kind, and tell rows
    apart: the two copies of a split interface vertex differ (the positive side's carries
    +100), and each cohesive cell has its own value (its edge's midpoint)."""
    x, y = lm.coords[:, 0], lm.coords[:, 1]
    plus = np.zeros(len(x))
    plus[lm.coh[:, 2:].ravel()] = 100.0
    c = lm.coords[lm.tri].mean(axis=1)
    m = lm.cell_coords(lm.coh[:, :2]).mean(axis=1)
    return {"vertex": np.stack([x + 3 * y + plus, x * y - 1.0], axis=1),
            "cell": c[:, 0] - 2 * c[:, 1] + 10.0 * lm.tri_material,
            "interface": np.stack([m[:, 0] + lm.coh_fiber, m[:, 1] - 2.0 * lm.coh_fiber],
                                  axis=1)}


def to_zero(vec):
    """The whole of a natural Vec on rank 0 as (N, k) (None elsewhere): test-only gather."""
    sc, z = PETSc.Scatter().toZero(vec)
    sc.scatter(vec, z, addv=PETSc.InsertMode.INSERT_VALUES, mode=PETSc.ScatterMode.FORWARD)
    out = z.getArray().reshape(-1, vec.getBlockSize()).copy() if RANK == 0 else None
    sc.destroy()
    z.destroy()
    return out


def verdict(fn):
    """fn() on rank 0 (it may raise); every rank asserts its outcome."""
    res = (True, "")
    if RANK == 0:
        try:
            fn()
        except Exception as e:  # noqa: BLE001 - every rank must learn of it
            res = (False, f"{type(e).__name__}: {e}")
    ok, msg = MC.bcast(res, root=0)
    assert ok, msg


GATHER = {"vertex": gather_vertex_field, "cell": gather_cell_field,
          "interface": gather_cohesive_field}


@pytest.mark.mpi
@pytest.mark.parametrize("kind_of_mesh", ["quarter", "full", "periodic"])
def test_natural_vectors_hold_what_the_gather_gives(kind_of_mesh):
    lm = mesh(kind_of_mesh)
    lay = NaturalLayout(lm)
    for kind, vals in fields(lm).items():
        ref = GATHER[kind](lm, vals)
        nat = lay.to_natural(kind, vals)
        got = to_zero(nat)
        verdict(lambda: np.testing.assert_array_equal(got, np.asarray(ref).reshape(got.shape)))
        # and back to every local row (ghost vertices too)
        back = lay.from_natural(kind, nat)
        assert MC.allreduce(bool(np.array_equal(back, np.asarray(vals).reshape(back.shape))),
                            op=MPI.LAND)
    lay.destroy()


@pytest.mark.mpi
def test_the_full_mesh_of_a_periodic_cell_copies_and_unfolds():
    lm = mesh("periodic")
    lay = NaturalLayout(lm, full=True)
    vals = fields(lm)["vertex"]
    macro = (2e-3, -1e-3, 5e-4)
    ref = gather_vertex_field(lm, vals)
    disp = to_zero(lay.to_natural("vertex", vals, macro=macro, unfold_as_displacement=True))
    plain = to_zero(lay.to_natural("vertex", vals))
    n_vertices = serial_counts(lm)[0]

    def check():
        per = lm.periodicity
        assert len(per.master) > n_vertices                    # the seams are repeated
        np.testing.assert_array_equal(plain, ref[per.master])
        H = np.array([[macro[0], 0.0], [macro[2], macro[1]]])
        np.testing.assert_allclose(disp, ref[per.master] + per.shift @ H.T, rtol=0,
                                   atol=1e-15)
        assert np.abs(disp - plain).max() > 1e-5               # the unfolding did act

    verdict(check)
    lay.destroy()


def _rows(lm):
    """A checkpoint's rows of every kind, from the mesh functions."""
    f = fields(lm)
    return {"u": f["vertex"], "d": f["vertex"][:, :1] ** 2, "history": f["cell"],
            "broken": (f["interface"] > 1).astype(np.int8),
            "closed": (f["interface"] < -2).astype(np.int8)}, \
        {"free_strain": np.array([1e-3, 2e-3, -3e-4])}, {"load": 0.5, "dissipated": 1.25}


def _written(kind_of_mesh, tmp_path, run_state="{}"):
    """A checkpoint of `_rows` written on all ranks: (mesh, layout, counts, folder, rows)."""
    lm = mesh(kind_of_mesh)
    lay = NaturalLayout(lm)
    counts = serial_counts(lm)
    folder = MC.bcast(str(tmp_path), root=0)
    rows, extra, scalars = _rows(lm)
    write_checkpoint(folder, lay, rows, extra, scalars, run_state, counts)
    return lm, lay, counts, folder, rows


@pytest.mark.mpi
@pytest.mark.parametrize("kind_of_mesh", ["quarter", "periodic"])
def test_a_checkpoint_reads_back_the_rows_it_was_written_from(kind_of_mesh, tmp_path):
    lm, lay, counts, folder, rows = _written(kind_of_mesh, tmp_path, '{"version": 2}')
    _, extra, scalars = _rows(lm)
    refs = {k: GATHER[KIND[k]](lm, v) for k, v in rows.items()}

    def on_disk():
        with h5py.File(f"{folder}/state.h5", "r") as h5:
            for k, ref in refs.items():
                np.testing.assert_array_equal(np.asarray(h5["arrays"][k]).reshape(ref.shape),
                                              ref)
            assert h5.attrs["run_state"] == '{"version": 2}'
            assert h5["scalars"].attrs["dissipated"] == 1.25

    verdict(on_disk)
    got, ex, sc, text = read_checkpoint(folder, lay, counts, arrays=tuple(rows))
    assert text == '{"version": 2}' and sc == scalars
    assert np.array_equal(ex["free_strain"], extra["free_strain"])
    for k, v in rows.items():
        assert np.array_equal(got[k], np.asarray(v, dtype=float).reshape(got[k].shape)), k
    # another mesh is refused, on every rank
    with pytest.raises(CheckpointError, match="written for a mesh of"):
        read_checkpoint(folder, lay, (counts[0] + 1,) + tuple(counts[1:]))
    lay.destroy()


@pytest.mark.mpi
def test_a_checkpoint_written_on_all_ranks_reads_on_one(tmp_path):
    """Written on the ranks of the run, read on rank 0 alone from the same scene's mesh
    built serially: the rows are the same functions of that mesh."""
    lm = mesh("quarter")
    folder = MC.bcast(str(tmp_path), root=0)
    rows, extra, scalars = _rows(lm)
    write_checkpoint(folder, NaturalLayout(lm), rows, extra, scalars, "{}",
                     serial_counts(lm))

    def read_alone():
        p = params(geometry__symmetry="quarter", mesh__h_fine=0.003, mesh__h_coarse=0.02)
        one = build_mesh(p.geometry, p.mesh, PETSc.COMM_SELF)
        got, _, _, _ = read_checkpoint(folder, NaturalLayout(one), serial_counts(one),
                                       arrays=tuple(rows))
        want, _, _ = _rows(one)
        for k, v in want.items():
            np.testing.assert_array_equal(got[k], np.asarray(v, float).reshape(got[k].shape))

    verdict(read_alone)


@pytest.mark.mpi
def test_a_checkpoint_in_the_older_h5py_layout_reads(tmp_path):
    lm = mesh("quarter")
    lay = NaturalLayout(lm)
    counts = serial_counts(lm)
    folder = MC.bcast(str(tmp_path), root=0)
    rows, extra, scalars = _rows(lm)
    gathered = {"u": gather_vertex_field(lm, rows["u"]),
                "d": gather_vertex_field(lm, rows["d"]),
                "history": gather_cell_field(lm, rows["history"]),
                "broken": gather_cohesive_field(lm, rows["broken"]),
                "closed": gather_cohesive_field(lm, rows["closed"])}
    if RANK == 0:                       # what write_checkpoint wrote before this change
        with h5py.File(f"{folder}/state.h5", "w") as h5:
            g = h5.create_group("arrays")
            for k, v in gathered.items():
                g.create_dataset(k, data=v)
            g.create_dataset("free_strain", data=extra["free_strain"])
            s = h5.create_group("scalars")
            for k, v in scalars.items():
                s.attrs[k] = v
            h5.attrs["run_state"] = "{}"
            h5.attrs["mesh_counts"] = np.asarray(counts, dtype=np.int64)
        assert h5py.File(f"{folder}/state.h5")["arrays/broken"].dtype == np.int8
        assert h5py.File(f"{folder}/state.h5")["arrays/d"].shape[1] == 1
    MC.Barrier()
    got, _, _, _ = read_checkpoint(folder, lay, counts, arrays=tuple(rows))
    for k, v in rows.items():
        assert np.array_equal(got[k], np.asarray(v, dtype=float).reshape(got[k].shape)), k
    lay.destroy()


@pytest.mark.mpi
def test_a_non_finite_field_in_a_checkpoint_is_refused(tmp_path):
    _, lay, counts, folder, rows = _written("quarter", tmp_path)
    if RANK == 0:
        with h5py.File(f"{folder}/state.h5", "a") as h5:
            h5["arrays/history"][-1] = np.nan        # the last rank's block
    MC.Barrier()
    with pytest.raises(CheckpointError, match="history holds values that are not finite"):
        read_checkpoint(folder, lay, counts, arrays=tuple(rows))
    lay.destroy()


@pytest.mark.mpi
def test_field_files_of_a_periodic_cell_hold_the_full_mesh(tmp_path):
    """FieldWriter: the displacement on the full mesh's points is the vertex's plus H a."""
    lm = mesh("periodic")
    prefix = MC.bcast(str(tmp_path), root=0) + "/f"
    vals = fields(lm)["vertex"]
    macro = (1e-3, 2e-3, -1e-3)
    ref = gather_vertex_field(lm, vals)
    with FieldWriter(lm, prefix) as fw:
        fw.write(0.5, vertex_fields={"displacement": vals, "other": vals}, macro=macro)

    def check():
        per = lm.periodicity
        H = np.array([[macro[0], 0.0], [macro[2], macro[1]]])
        with h5py.File(prefix + ".h5", "r") as h5:
            u = np.asarray(h5["steps/0/vertex/displacement"])
            o = np.asarray(h5["steps/0/vertex/other"])
            assert len(h5["mesh/geometry"]) == len(per.master) == len(u)
        np.testing.assert_allclose(u[:, :2], ref[per.master] + per.shift @ H.T, atol=1e-15,
                                   rtol=0)
        np.testing.assert_array_equal(o[:, :2], ref[per.master])
        assert np.all(u[:, 2] == 0)

    verdict(check)


@pytest.mark.mpi
@pytest.mark.parametrize("name, shape", [("u", "rows+1"), ("u", (None, 3)),
                                         ("broken", (None,))])
def test_a_field_of_the_wrong_shape_is_refused(tmp_path, name, shape):
    _, lay, counts, folder, rows = _written("quarter", tmp_path)
    if RANK == 0:
        with h5py.File(f"{folder}/state.h5", "a") as h5:
            a = np.asarray(h5["arrays"][name])
            del h5["arrays"][name]
            if shape == "rows+1":
                a = np.concatenate([a, a[:1]])
            elif shape[1:] == (3,):
                a = np.concatenate([a, a[:, :1]], axis=1)
            else:
                a = a[:, 0]
            h5["arrays"].create_dataset(name, data=a)
    MC.Barrier()
    with pytest.raises(CheckpointError, match=f"/arrays/{name} has shape .* the mesh needs"):
        read_checkpoint(folder, lay, counts, arrays=tuple(rows))
    lay.destroy()
