"""Restart checkpoints: the accepted state of the fields in the natural numbering, and the
run state.

``<run>/checkpoint/state.h5``: datasets /arrays/<name> (the Simulation's STATE: u, d,
history, broken, closed, in the natural numbering of the split serial mesh), attributes
/scalars (load, dissipated), the run state as a JSON string attribute ``run_state``
(problem/state.py; it carries its format version), and the mesh size it belongs to
(points, triangles, cohesive cells) for a consistency check. Independent of the number of
ranks: a run may continue on another.

The field arrays are written and read in parallel through PETSc's HDF5 viewer, every rank
its own block of rows (natural.py): no rank holds a whole field. The small metadata are
rank 0's, through h5py. A checkpoint is written to a temporary file and renamed, so a
crash during the write leaves the previous one intact. Checkpoints written by earlier
pfpetsc through h5py alone (int8 flags, (N, 1) damage) read the same; those written now
hold every field as float64 (the flags 0 and 1, the damage (N,)), chunked.

Both functions are collective over the layout's communicator and raise the same
CheckpointError on every rank for what rank 0 checks (the file, its metadata) and for
what PETSc reports on every rank. An HDF5 failure on one rank only is not recovered: the
CLI aborts the MPI job (cli/main.py).
"""
from __future__ import annotations

import os

import numpy as np
from petsc4py import PETSc

__all__ = ["CheckpointError", "write_checkpoint", "read_checkpoint", "FILE", "KIND", "WIDTH"]

FILE = "state.h5"
# which rows each field array has (natural.py's kinds)
KIND = {"u": "vertex", "d": "vertex", "d_prev": "vertex", "history": "cell",
        "broken": "interface", "closed": "interface"}
# and how many values each row holds (both points of a cohesive cell for its flags)
WIDTH = {"u": 2, "d": 1, "d_prev": 1, "history": 1, "broken": 2, "closed": 2}


class CheckpointError(RuntimeError):
    pass


def write_checkpoint(folder, layout, rows: dict, extra: dict, scalars: dict,
                     run_state: str, mesh_counts) -> None:
    """Collective. `rows`: name -> this rank's rows of a field of KIND (all local vertices,
    cells, cohesive cells); `extra`: small arrays held the same on every rank (written by
    rank 0); `scalars`: rank 0's values."""
    comm = layout.comm.tompi4py()
    path = os.path.join(folder, FILE)
    tmp = path + ".tmp"

    def head():
        import h5py
        os.makedirs(folder, exist_ok=True)
        with h5py.File(tmp, "w") as h5:
            g = h5.create_group("arrays")
            for k, v in extra.items():
                g.create_dataset(k, data=np.asarray(v))
            s = h5.create_group("scalars")
            for k, v in scalars.items():
                s.attrs[k] = float(v)
            h5.attrs["run_state"] = run_state
            h5.attrs["mesh_counts"] = np.asarray(mesh_counts, dtype=np.int64)

    _on_root(comm, head, "checkpoint")
    try:
        viewer = PETSc.ViewerHDF5().create(tmp, mode=PETSc.Viewer.Mode.APPEND,
                                           comm=layout.comm)
        try:
            viewer.pushGroup("/arrays")
            for name in sorted(rows):
                vec = layout.to_natural(KIND[name], rows[name])
                vec.setName(name)
                vec.view(viewer)
            viewer.popGroup()
        finally:
            viewer.destroy()
    except PETSc.Error as e:
        raise CheckpointError(f"checkpoint: writing {tmp} failed (PETSc error {e.ierr})") \
            from None
    _on_root(comm, lambda: os.replace(tmp, path), "checkpoint")


def read_checkpoint(folder, layout, mesh_counts, arrays=("u", "broken", "closed"),
                    scalars=("load", "dissipated")) -> tuple[dict, dict, dict, str]:
    """Collective: (rows, extra, scalars, run state JSON) of the checkpoint in `folder`,
    rows as this rank's (n_local, k) arrays of every field array the file holds.
    CheckpointError if it is missing, damaged, of an older format or of another mesh."""
    comm = layout.comm.tompi4py()
    path = os.path.join(folder, FILE)
    head = _on_root(comm, lambda: _read_head(path, mesh_counts, arrays, scalars))
    if isinstance(head, str):
        raise CheckpointError(head)
    widths, extra, scal, text = head
    rows, bad = {}, []
    try:
        viewer = PETSc.ViewerHDF5().create(path, mode=PETSc.Viewer.Mode.READ,
                                           comm=layout.comm)
        try:
            viewer.pushGroup("/arrays")
            for name in sorted(widths):
                nat = layout.natural_vec(KIND[name], widths[name])
                nat.setName(name)
                nat.load(viewer)
                if not np.all(np.isfinite(nat.getArray())):
                    bad.append(name)
                rows[name] = layout.from_natural(KIND[name], nat)
                nat.destroy()
            viewer.popGroup()
        finally:
            viewer.destroy()
    except PETSc.Error as e:
        raise CheckpointError(f"{path}: damaged, its field arrays cannot be read (PETSc "
                              f"error {e.ierr})") from None
    bad = sorted(set(sum(comm.allgather(bad), [])))
    if bad:
        raise CheckpointError(f"{path}: damaged, /arrays/{bad[0]} holds values that are "
                              "not finite")
    return rows, extra, scal, text


# ---------------------------------------------------------------------------------------
def _on_root(comm, fn, what=None):
    """fn() on rank 0, its result broadcast; an error there becomes the same
    CheckpointError on every rank (`what` names it)."""
    res, err = None, ""
    if comm.Get_rank() == 0:
        try:
            res = fn()
        except Exception as e:  # noqa: BLE001 - reported on every rank, with its type
            err = str(e) if isinstance(e, OSError) else f"{type(e).__name__}: {e}"
    res, err = comm.bcast((res, err), root=0)
    if err:
        raise CheckpointError(f"{what}: {err}" if what else err)
    return res


def _read_head(path, mesh_counts, arrays, scalars):
    """Rank 0: (widths of the field arrays, extra arrays, scalars, run state text) or an
    error text. Only metadata and the small arrays are read here."""
    import h5py
    if not os.path.isfile(path):
        return f"{path}: no checkpoint to restart from"
    try:
        with h5py.File(path, "r") as h5:
            if "run_state" not in h5.attrs:
                return (f"{path}: checkpoint format version 1 (written by an older pfpetsc): "
                        "continue the run with the pfpetsc that wrote it, or start it again")
            have = tuple(int(x) for x in h5.attrs["mesh_counts"])
            if have != tuple(int(x) for x in mesh_counts):
                return (f"{path}: written for a mesh of {have[0]} points, {have[1]} triangles, "
                        f"{have[2]} cohesive cells; this scene's mesh has {mesh_counts[0]}, "
                        f"{mesh_counts[1]}, {mesh_counts[2]} (geometry or mesh keys changed?)")
            g = h5.get("arrays", {})
            missing = [f"/arrays/{k}" for k in arrays if k not in g] + \
                [f"/scalars:{k}" for k in scalars if k not in h5.get("scalars", {}).attrs]
            if missing:
                return f"{path}: damaged, {', '.join(missing)} missing"
            n, m, k = (int(c) for c in mesh_counts)
            want = {"vertex": n, "cell": m, "interface": k}
            widths, extra = {}, {}
            for name in g:
                ds = g[name]
                if name not in KIND:
                    extra[name] = np.asarray(ds)
                    continue
                width = 1 if ds.ndim == 1 else int(ds.shape[-1])
                if ds.ndim not in (1, 2) or ds.shape[0] != want[KIND[name]] \
                        or width != WIDTH[name]:
                    need = (want[KIND[name]],) + ((WIDTH[name],) if WIDTH[name] > 1 else ())
                    return (f"{path}: damaged, /arrays/{name} has shape {ds.shape}, the mesh "
                            f"needs {need}")
                widths[name] = width
            scal = {kk: float(v) for kk, v in h5["scalars"].attrs.items()}
            text = h5.attrs["run_state"]
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:
        return f"{path}: damaged or not a checkpoint ({type(e).__name__}: {e})"
    for name, v in scal.items():
        if not np.isfinite(v):
            return f"{path}: damaged, the scalar {name} = {v}"
    for name, a in extra.items():
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            return f"{path}: damaged, /arrays/{name} holds values that are not finite"
    return widths, extra, scal, text.decode() if isinstance(text, bytes) else str(text)
