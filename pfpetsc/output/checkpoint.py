"""Restart checkpoints: the accepted state of the fields in the natural numbering, and the
run state.

``<run>/checkpoint/state.h5``: datasets /arrays/<name> (the Simulation's STATE: u, d,
history, broken, closed), attributes /scalars (load, dissipated), the run state as a JSON
string attribute ``run_state`` (problem/state.py; it carries its format version), and the
mesh size it belongs to (points, triangles, cohesive cells) for a consistency check.
Written to a temporary file and renamed, so a crash during the write leaves the previous
checkpoint intact. Independent of the number of ranks: a run may continue on another.
"""
from __future__ import annotations

import os

import numpy as np

FILE = "state.h5"


class CheckpointError(RuntimeError):
    pass


def write_checkpoint(folder, snap: dict, run_state: str, mesh_counts) -> None:
    """Rank 0 only (`snap` from Simulation.snapshot, `run_state` RunState.to_json())."""
    import h5py
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, FILE)
    tmp = path + ".tmp"
    with h5py.File(tmp, "w") as h5:
        g = h5.create_group("arrays")
        for k, v in snap["arrays"].items():
            g.create_dataset(k, data=np.asarray(v))
        s = h5.create_group("scalars")
        for k, v in snap["scalars"].items():
            s.attrs[k] = float(v)
        h5.attrs["run_state"] = run_state
        h5.attrs["mesh_counts"] = np.asarray(mesh_counts, dtype=np.int64)
    os.replace(tmp, path)


def read_checkpoint(folder, mesh_counts, arrays=("u", "broken", "closed"),
                    scalars=("load", "dissipated")) -> tuple[dict, str]:
    """Rank 0 only: (snap, run state JSON). CheckpointError if it is missing, damaged,
    of an older format or of another mesh."""
    import h5py
    path = os.path.join(folder, FILE)
    if not os.path.isfile(path):
        raise CheckpointError(f"{path}: no checkpoint to restart from")
    try:
        with h5py.File(path, "r") as h5:
            if "run_state" not in h5.attrs:
                raise CheckpointError(f"{path}: checkpoint format version 1 (written by an "
                                      "older pfpetsc): continue the run with the pfpetsc that "
                                      "wrote it, or start it again")
            have = tuple(int(x) for x in h5.attrs["mesh_counts"])
            if have != tuple(int(x) for x in mesh_counts):
                raise CheckpointError(
                    f"{path}: written for a mesh of {have[0]} points, {have[1]} triangles, "
                    f"{have[2]} cohesive cells; this scene's mesh has {mesh_counts[0]}, "
                    f"{mesh_counts[1]}, {mesh_counts[2]} (geometry or mesh keys changed?)")
            missing = [f"/arrays/{k}" for k in arrays if k not in h5.get("arrays", {})] + \
                [f"/scalars:{k}" for k in scalars if k not in h5.get("scalars", {}).attrs]
            if missing:
                raise CheckpointError(f"{path}: damaged, {', '.join(missing)} missing")
            snap = {"arrays": {k: np.asarray(v) for k, v in h5["arrays"].items()},
                    "scalars": {k: float(v) for k, v in h5["scalars"].attrs.items()}}
            text = h5.attrs["run_state"]
        _check_shapes(path, snap, mesh_counts)
    except CheckpointError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:
        raise CheckpointError(f"{path}: damaged or not a checkpoint "
                              f"({type(e).__name__}: {e})") from None
    return snap, text.decode() if isinstance(text, bytes) else str(text)


def _check_shapes(path, snap, mesh_counts) -> None:
    """Every field has the rows of the mesh it belongs to, and finite values."""
    n, m, k = (int(c) for c in mesh_counts)
    rows = {"u": n, "d": n, "d_prev": n, "history": m, "broken": k, "closed": k}
    for name, a in snap["arrays"].items():
        want = rows.get(name)
        if want is not None and (a.ndim == 0 or a.shape[0] != want):
            raise CheckpointError(f"{path}: damaged, /arrays/{name} has shape {a.shape}, "
                                  f"the mesh needs {want} rows")
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise CheckpointError(f"{path}: damaged, /arrays/{name} holds values that are "
                                  "not finite")
    for name, v in snap["scalars"].items():
        if not np.isfinite(v):
            raise CheckpointError(f"{path}: damaged, the scalar {name} = {v}")
