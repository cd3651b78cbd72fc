"""Mesh and fields for ParaView: heavy data in HDF5, light data in XDMF 3.

Everything is written in the natural numbering of the split serial mesh (rank 0's
`LocalMesh.serial`): the points include the positive-side copies of the interface
vertices, so fields that jump across the interface (displacement, damage) show their
jump. The mesh is rank 0's and written once, by rank 0 through h5py. The fields of every
step are written in parallel through PETSc's HDF5 viewer, each rank its own block of
rows of the natural numbering (natural.py): no rank gathers a field. Rank 0 writes the
small things (step groups and their attributes, the XDMF). All public functions and
methods are collective over `lm.comm`, and an I/O error raises the same `OutputError` on
every rank (an HDF5 failure on one rank only is not recovered: the CLI aborts the job).

Files for a prefix P (e.g. ``run/fields``):

- ``P.h5``              one HDF5 file with the mesh and every time step:
  ``/mesh/geometry`` (N, 2) float64, ``/mesh/topology`` (M, 3) int64 (CCW triangles),
  ``/mesh/material``, ``/mesh/region`` (M,), ``/mesh/source_node`` (N,) (node of the
  unsplit mesh each point copies), ``/interface/topology`` (K, 2) (the negative-side edge
  a-b of each cohesive cell), ``/interface/fiber`` (K,), and for time step i of a
  `FieldWriter` ``/steps/<i>/{vertex,cell,interface}/<name>`` (attribute ``time``).
- ``P.xdmf``            the bulk triangles (Topology Triangle, Geometry XY) with cell
  attributes ``material`` and ``region``; for a `FieldWriter` a temporal collection
  (``GridType="Collection" CollectionType="Temporal"``) of such grids carrying the vertex
  and cell fields of each step.
- ``P_interface.xdmf``  the interface as line segments (Topology Polyline, 2 nodes) on
  the same points, with cell attribute ``fiber``; for a `FieldWriter` a temporal
  collection with the interface (per cohesive cell) fields, and the vertex fields as
  node attributes (their values at the segments' nodes are the negative side's).
  Not written when the mesh has no cohesive cells.

The interface is a separate XDMF file, not a second grid of ``P.xdmf``, so that every
file is a single grid / single collection that both ParaView and meshio (`meshio.read`,
`meshio.xdmf.TimeSeriesReader`, which accept one grid per domain) read. Open both files
in ParaView to see bulk and interface together.

Field values are stored as float64 (PETSc vectors are real; booleans become 0 and 1).
Field shapes: (n,) or (n, 1) -> Scalar; (n, 2) -> Vector, padded with a zero z-component
so ParaView shows arrows and glyphs; (n, 3) -> Vector; (n, 6) -> Tensor6; (n, 9) ->
Tensor; any other width -> Matrix. (A 2D stress in Voigt form, 3 columns, therefore shows
as a "vector" whose x, y, z are xx, yy, xy.)

The XDMF files are rewritten (to a temporary name, then renamed) after the HDF5 data of
every step is written and the HDF5 file is closed again, so after any `write` both are
complete and consistent: an interrupted run can still be opened. Existing files are
overwritten: whether that is allowed is the caller's (the run folder's) decision.
"""
from __future__ import annotations

import json
import os
import re
import xml.etree.ElementTree as ET

import numpy as np

from petsc4py import PETSc

from . import xdmf_xml as xx
from .gather import serial_counts
from .natural import NaturalLayout

__all__ = ["OutputError", "write_mesh", "FieldWriter"]


class OutputError(RuntimeError):
    """Writing the output files failed (raised on every rank)."""


# field and group names written into HDF5 paths and XDMF attributes
_NAME_OK = re.compile(r"^[A-Za-z0-9_.+\-]+$")


def _run_on_root(comm, fn):
    """Run fn() on rank 0; every rank raises OutputError if it failed there."""
    err, result = "", None
    if comm.Get_rank() == 0:
        try:
            result = fn()
        except Exception as e:  # noqa: BLE001 - reported collectively, with its type
            err = f"{type(e).__name__}: {e}"
    err = comm.bcast(err, root=0)
    if err:
        raise OutputError(err)
    return result


def _paths(path_prefix) -> tuple[str, str, str]:
    prefix = os.fspath(path_prefix)
    return prefix + ".h5", prefix + ".xdmf", prefix + "_interface.xdmf"


def _write_mesh_datasets(h5, sm, materials, fibers) -> None:
    """h5: an open h5py.File (rank 0)."""
    g = h5.create_group("mesh")
    g.create_dataset("geometry", data=np.ascontiguousarray(sm.points, dtype=np.float64))
    g.create_dataset("topology", data=np.ascontiguousarray(sm.triangles, dtype=np.int64))
    g.create_dataset("material", data=np.asarray(sm.cell_material, dtype=np.int64))
    g.create_dataset("region", data=np.asarray(sm.cell_region, dtype=np.int64))
    g.create_dataset("source_node", data=np.asarray(sm.source_node, dtype=np.int64))
    g.attrs["materials"] = json.dumps(list(materials))
    g.attrs["fibers"] = json.dumps([list(map(float, f)) for f in fibers])
    gi = h5.create_group("interface")
    gi.create_dataset("topology", data=np.ascontiguousarray(sm.cohesive[:, :2], dtype=np.int64))
    gi.create_dataset("fiber", data=np.asarray(sm.cohesive_fiber, dtype=np.int64))
    gi.create_dataset("cohesive", data=np.ascontiguousarray(sm.cohesive, dtype=np.int64))


def _serial_mesh(lm):
    """The mesh the files show (rank 0): the split serial mesh, or for a periodic cell the
    full one, every seam cell at its place (mesh/periodic.py)."""
    per = getattr(lm, "periodicity", None)
    if per is not None:
        return per.full
    sm = lm.serial
    if sm is None:
        raise OutputError("rank 0 has no serial mesh (LocalMesh.serial is None)")
    return sm


# ------------------------------------------------------------------------------ the mesh
def write_mesh(lm, path_prefix) -> dict:
    """Collective: write ``<prefix>.h5``, ``<prefix>.xdmf`` (bulk triangles with cell
    attributes material and region) and, if the mesh has cohesive cells,
    ``<prefix>_interface.xdmf`` (negative-side edges as segments, attribute fiber).

    Returns {"h5": path, "xdmf": path, "interface_xdmf": path or None} on every rank.
    """
    h5_path, xdmf_path, iface_path = _paths(path_prefix)
    n_points, n_tri, n_seg = serial_counts(lm)
    h5name = os.path.basename(h5_path)

    def work():
        import h5py
        sm = _serial_mesh(lm)
        n_points = len(sm.points)
        with h5py.File(h5_path, "w") as h5:
            _write_mesh_datasets(h5, sm, lm.materials, lm.fibers)
        root, domain = xx.new_document()
        grid = xx.bulk_grid(domain, h5name, n_points, n_tri)
        xx.mesh_attributes(grid, h5name, n_tri)
        xx.write_xml(xdmf_path, root)
        if n_seg:
            root, domain = xx.new_document()
            grid = xx.interface_grid(domain, h5name, n_points, n_seg)
            xx.interface_attributes(grid, h5name, n_seg)
            xx.write_xml(iface_path, root)

    _run_on_root(lm.comm, work)
    return {"h5": h5_path, "xdmf": xdmf_path, "interface_xdmf": iface_path if n_seg else None}


# ------------------------------------------------------------------------ time series
class FieldWriter:
    """Collective writer of a time series of fields on the split serial mesh.

    >>> fw = FieldWriter(lm, out / "fields")
    >>> fw.write(t, vertex_fields={"displacement": u_vertex},      # (nv, 2) local
    ...          cell_fields={"stress": s_cell},                   # (nt, k) local
    ...          interface_fields={"broken": b_coh})               # (nc, k) local
    >>> fw.close()

    Vertex fields are per local vertex (ghosts included, only owned ones are used), cell
    fields per local triangle (`lm.tri` order), interface fields per local cohesive cell
    (`lm.coh` order). Every rank must pass the same field names. Each step also carries
    the cell attributes material, region (bulk) and fiber (interface) unless a field of
    that name is given.
    """

    def __init__(self, lm, path_prefix, interface: bool = True, resume: int | None = None):
        """`resume=n`: continue the existing series of a restarted run, keeping its first n
        steps (those written up to the checkpoint) and dropping any later ones."""
        self.lm = lm
        self.comm = lm.comm
        self.h5_path, self.xdmf_path, self.interface_path = _paths(path_prefix)
        self._h5name = os.path.basename(self.h5_path)
        self.n_points, self.n_tri, self.n_seg = serial_counts(lm)
        self.has_interface = bool(interface) and self.n_seg > 0
        if not self.has_interface:
            self.interface_path = None
        self._steps: list[dict] = []      # rank 0: what each step holds, to rebuild the XML
        self._count = 0                   # steps written (every rank)
        self._closed = False
        self._layout = NaturalLayout(lm, full=True)

        def work():
            import h5py
            # the points the files hold (a periodic cell's full mesh has more than the
            # gathered fields' numbering)
            self.n_points = len(_serial_mesh(lm).points)
            if resume is not None:
                self._reopen(int(resume))
                return
            sm = _serial_mesh(lm)
            with h5py.File(self.h5_path, "w") as h5:
                _write_mesh_datasets(h5, sm, lm.materials, lm.fibers)
                h5.create_group("steps")
            self._write_xdmf()

        _run_on_root(self.comm, work)
        if resume is not None:
            self._count = int(resume)

    def _reopen(self, keep: int) -> None:
        """Rank 0: rebuild the step list from the HDF5 file, dropping steps >= keep."""
        import h5py
        if not os.path.isfile(self.h5_path):
            raise OutputError(f"{self.h5_path}: missing, cannot continue its time series")
        with h5py.File(self.h5_path, "a") as h5:
            steps = h5.require_group("steps")
            have = sorted(int(k) for k in steps.keys())
            if len([i for i in have if i < keep]) < keep:
                raise OutputError(f"{self.h5_path}: holds {len(have)} steps, the checkpoint "
                                  f"expects at least {keep}")
            for i in have:
                if i >= keep:
                    del steps[str(i)]
            for i in range(keep):
                grp = steps[str(i)]
                fields = {}
                for kind in ("vertex", "cell", "interface"):
                    sub = grp.get(kind, {})
                    fields[kind] = [(name, xx.attribute_kind(sub[name].shape), sub[name].shape,
                                     sub[name].dtype.str) for name in sorted(sub)]
                self._steps.append({"time": float(grp.attrs["time"]), "fields": fields})
        self._write_xdmf()

    @staticmethod
    def written_through(lm, path_prefix, last_step: int) -> list:
        """Collective: [(step, events)] of the leading steps of an existing series whose
        "step" attribute is at most `last_step` (what a run restarted at that step keeps;
        `len(...)` is the `resume` count)."""
        h5_path = _paths(path_prefix)[0]

        def work():
            import h5py
            if not os.path.isfile(h5_path):
                return []
            out = []
            with h5py.File(h5_path, "r") as h5:
                steps = h5.get("steps", {})
                for k in sorted(steps.keys(), key=int):
                    a = steps[k].attrs
                    if "time" not in a:           # a write that did not end
                        break
                    st = int(a.get("step", -1))
                    if st > last_step:
                        break
                    ev = a.get("events", "")
                    out.append((st, ev.decode() if isinstance(ev, bytes) else str(ev)))
            return out

        return lm.comm.bcast(_run_on_root(lm.comm, work), root=0)

    @property
    def n_steps(self) -> int:
        """Number of steps written so far (same on every rank, no communication)."""
        return self._count

    # -------------------------------------------------------------------------------------
    def write(self, time: float, vertex_fields: dict | None = None,
              cell_fields: dict | None = None, interface_fields: dict | None = None,
              attrs: dict | None = None, macro=None) -> int:
        """Collective: append one time step; returns its index. `attrs` (rank 0's values)
        become HDF5 attributes of the step group (e.g. step number, event names). `macro`:
        the macro strain (exx, eyy, gxy) of a periodic cell, for its displacement on the
        full mesh."""
        if self._closed:
            raise OutputError("FieldWriter.write after close()")
        groups = {"vertex": dict(vertex_fields or {}), "cell": dict(cell_fields or {}),
                  "interface": dict(interface_fields or {})}
        self._check_names(groups)
        local, widths = self._check_rows(groups)
        step = self._count
        shapes = {kind: {name: self._dataset_shape(kind, widths[(kind, name)])
                         for name in fields} for kind, fields in local.items()}

        def open_step():
            import h5py
            with h5py.File(self.h5_path, "a") as h5:
                steps = h5.require_group("steps")
                if str(step) in steps:            # left over from a write that failed
                    del steps[str(step)]
                grp = steps.create_group(str(step))
                for kind in local:
                    grp.create_group(kind)

        _run_on_root(self.comm, open_step)
        self._write_parallel(step, local, macro)

        def close_step():
            import h5py
            # the attributes last: a step without them is one whose write did not end
            # (`written_through` stops there)
            with h5py.File(self.h5_path, "a") as h5:
                grp = h5["steps"][str(step)]
                grp.attrs["time"] = float(time)
                for k, v in (attrs or {}).items():
                    grp.attrs[k] = v
            self._steps.append({
                "time": float(time),
                "fields": {kind: [(name, xx.attribute_kind(shape), shape,
                                   np.dtype(np.float64).str)
                                  for name, shape in sorted(fields.items())]
                           for kind, fields in shapes.items()}})
            try:
                self._write_xdmf()
            except Exception:
                self._steps.pop()
                raise

        _run_on_root(self.comm, close_step)
        self._count += 1
        return step

    def _dataset_shape(self, kind: str, k: int) -> tuple:
        n = self._layout.n_rows(kind)
        return (n,) if k == 1 else (n, k)

    def _check_rows(self, groups: dict) -> dict:
        """Collective: (every field as a float (n_local, k) array, 2-vectors padded to 3;
        {(kind, name): k} agreed by the ranks); the same OutputError on every rank if a
        rank's rows or the ranks' columns disagree."""
        lm = self.lm
        n_rows = {"vertex": len(lm.vertex_source), "cell": len(lm.tri_source),
                  "interface": len(lm.coh_source)}
        out, err, cols = {kind: {} for kind in groups}, "", {}
        for kind, fields in groups.items():
            for name in sorted(fields):
                a = np.asarray(fields[name])
                if a.ndim not in (1, 2) or a.shape[0] != n_rows[kind]:
                    err = err or (f"{kind} field {name!r}: expected {n_rows[kind]} rows "
                                  f"(shape ({n_rows[kind]},) or ({n_rows[kind]}, k)), got "
                                  f"shape {a.shape}")
                    continue
                if a.dtype.kind not in "biuf":
                    err = err or (f"{kind} field {name!r}: cannot write values of dtype "
                                  f"{a.dtype} (numbers or booleans only)")
                    continue
                a = a.astype(np.float64)
                if a.ndim == 1:
                    a = a[:, None]
                if a.shape[1] == 2:
                    a = np.concatenate([a, np.zeros((len(a), 1))], axis=1)
                out[kind][name] = a
                # a rank without rows has no say in the width (np.zeros(0) is 1-D)
                cols[(kind, name)] = a.shape[1] if len(a) else None
        everyone = self.comm.allgather((err, cols))
        errs = [f"rank {r}: {e}" for r, (e, _) in enumerate(everyone) if e]
        if not errs:
            for key in cols:
                widths = {c[key] for _, c in everyone if c.get(key) is not None}
                if len(widths) > 1:
                    errs = [f"{key[0]} field {key[1]!r}: ranks disagree on its columns "
                            f"{sorted(widths)}"]
                    break
        if errs:
            raise OutputError("; ".join(errs))
        # the width every rank writes with (1 if no rank has a row)
        widths = {key: max([c[key] for _, c in everyone if c.get(key) is not None],
                           default=1) for key in cols}
        return out, widths

    def _write_parallel(self, step: int, local: dict, macro) -> None:
        """Collective: the fields of one step through PETSc's HDF5 viewer, each rank its
        own rows of the natural numbering."""
        try:
            viewer = PETSc.ViewerHDF5().create(self.h5_path, mode=PETSc.Viewer.Mode.APPEND,
                                               comm=self.lm.dm.getComm())
            try:
                for kind in ("vertex", "cell", "interface"):
                    for name in sorted(local.get(kind, {})):
                        vec = self._layout.to_natural(
                            kind, local[kind][name], macro=macro,
                            unfold_as_displacement=(name == "displacement"))
                        vec.setName(name)
                        viewer.pushGroup(f"/steps/{step}/{kind}")
                        vec.view(viewer)
                        viewer.popGroup()
            finally:
                viewer.destroy()
        except PETSc.Error as e:
            raise OutputError(f"{self.h5_path}: writing step {step} failed "
                              f"(PETSc error {e.ierr})") from None

    def tag(self, index: int, attrs: dict) -> None:
        """Collective: add or replace attributes of step `index` (rank 0's values)."""
        def work():
            import h5py
            with h5py.File(self.h5_path, "a") as h5:
                grp = h5["steps"][str(int(index))]
                for k, v in attrs.items():
                    grp.attrs[k] = v
        _run_on_root(self.comm, work)

    def close(self) -> None:
        """Collective. The files are complete after every write; this only ends the series."""
        self._closed = True
        self._layout.destroy()
        self.comm.Barrier()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -------------------------------------------------------------------------------------
    def _check_names(self, groups: dict) -> None:
        mine = {k: sorted(map(str, v)) for k, v in groups.items()}
        err = ""
        for kind, names in mine.items():
            for nm in names:
                if not _NAME_OK.match(nm):
                    err = (f"{kind} field name {nm!r}: use letters, digits and _ . + - only "
                           "(it becomes an HDF5 dataset name)")
        if not self.has_interface and mine["interface"] and not err:
            err = "interface fields given, but this writer has no interface (no cohesive cells)"
        everyone = self.comm.allgather((err, mine))
        errs = [e for e, _ in everyone if e]
        if not errs and any(m != everyone[0][1] for _, m in everyone):
            errs = ["ranks pass different field names: "
                    + "; ".join(f"rank {r}: {m}" for r, (_, m) in enumerate(everyone))]
        if errs:
            raise OutputError(errs[0])

    def _write_xdmf(self) -> None:
        """Rank 0: rebuild the (small) XML of both collections from the step list."""
        h5name, N, M, K = self._h5name, self.n_points, self.n_tri, self.n_seg
        root, domain = xx.new_document()
        coll = ET.SubElement(domain, "Grid", Name="fields", GridType="Collection",
                             CollectionType="Temporal")
        for i, st in enumerate(self._steps):
            grid = xx.bulk_grid(coll, h5name, N, M)
            ET.SubElement(grid, "Time", Value=repr(st["time"]))
            for kind, center in (("vertex", "Node"), ("cell", "Cell")):
                for name, akind, shape, dt in st["fields"][kind]:
                    xx.attribute(grid, name, akind, center, h5name, f"/steps/{i}/{kind}/{name}",
                               shape, dt)
            xx.mesh_attributes(grid, h5name, M, skip={n for n, *_ in st["fields"]["cell"]})
        xx.write_xml(self.xdmf_path, root)
        if not self.has_interface:
            return
        root, domain = xx.new_document()
        coll = ET.SubElement(domain, "Grid", Name="interface_fields", GridType="Collection",
                             CollectionType="Temporal")
        for i, st in enumerate(self._steps):
            grid = xx.interface_grid(coll, h5name, N, K)
            ET.SubElement(grid, "Time", Value=repr(st["time"]))
            for name, akind, shape, dt in st["fields"]["vertex"]:
                xx.attribute(grid, name, akind, "Node", h5name, f"/steps/{i}/vertex/{name}",
                           shape, dt)
            for name, akind, shape, dt in st["fields"]["interface"]:
                xx.attribute(grid, name, akind, "Cell", h5name, f"/steps/{i}/interface/{name}",
                           shape, dt)
            xx.interface_attributes(grid, h5name, K,
                                  skip={n for n, *_ in st["fields"]["interface"]})
        xx.write_xml(self.interface_path, root)
