"""Mesh and fields for ParaView: heavy data in HDF5 (h5py, rank 0), light data in XDMF 3.

Everything is written in the natural numbering of the split serial mesh (rank 0's
`LocalMesh.serial`): the points include the positive-side copies of the interface
vertices, so fields that jump across the interface (displacement, damage) show their
jump. Per-rank arrays are gathered to rank 0 (`gather.py`); only rank 0 touches files.
All public functions and methods are collective over `lm.comm`, and an I/O error on
rank 0 raises the same `OutputError` on every rank.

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

from .gather import (gather_cell_field, gather_cohesive_field, gather_vertex_field,
                     serial_counts)

__all__ = ["OutputError", "write_mesh", "FieldWriter"]


class OutputError(RuntimeError):
    """Writing the output files failed (raised on every rank)."""


# ------------------------------------------------------------------------ small helpers
_NAME_OK = re.compile(r"^[A-Za-z0-9_.+\-]+$")


def _number_type(dtype) -> tuple[str, str]:
    dt = np.dtype(dtype)
    if dt.kind == "f":
        return "Float", str(dt.itemsize)
    if dt.kind == "i":
        return "Int", str(dt.itemsize)
    if dt.kind == "u":
        return "UInt", str(dt.itemsize)
    raise TypeError(f"cannot write arrays of dtype {dt} to XDMF")


def _prepare(values: np.ndarray) -> tuple[np.ndarray, str]:
    """Array as stored (bools as int8, scalars 1-D, 2-vectors padded to 3) and its
    XDMF AttributeType."""
    a = np.asarray(values)
    if a.dtype == bool:
        a = a.astype(np.int8)
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0]
    if a.ndim == 1:
        return np.ascontiguousarray(a), "Scalar"
    k = a.shape[1]
    if k == 2:
        a = np.concatenate([a, np.zeros((a.shape[0], 1), dtype=a.dtype)], axis=1)
        k = 3
    kind = {3: "Vector", 6: "Tensor6", 9: "Tensor"}.get(k, "Matrix")
    return np.ascontiguousarray(a), kind


def _data_item(parent, h5name: str, path: str, shape, dtype) -> ET.Element:
    nt, prec = _number_type(dtype)
    di = ET.SubElement(parent, "DataItem", Dimensions=" ".join(str(int(s)) for s in shape),
                       NumberType=nt, Precision=prec, Format="HDF")
    di.text = f"{h5name}:{path}"
    return di


def _attribute(grid, name: str, kind: str, center: str, h5name: str, path: str,
               shape, dtype) -> None:
    at = ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center=center)
    _data_item(at, h5name, path, shape, dtype)


def _geometry(grid, h5name: str, n_points: int) -> None:
    geo = ET.SubElement(grid, "Geometry", GeometryType="XY")
    _data_item(geo, h5name, "/mesh/geometry", (n_points, 2), np.float64)


def _bulk_grid(parent, h5name: str, n_points: int, n_tri: int) -> ET.Element:
    grid = ET.SubElement(parent, "Grid", Name="mesh", GridType="Uniform")
    top = ET.SubElement(grid, "Topology", TopologyType="Triangle",
                        NumberOfElements=str(n_tri), NodesPerElement="3")
    _data_item(top, h5name, "/mesh/topology", (n_tri, 3), np.int64)
    _geometry(grid, h5name, n_points)
    return grid


def _interface_grid(parent, h5name: str, n_points: int, n_seg: int) -> ET.Element:
    grid = ET.SubElement(parent, "Grid", Name="interface", GridType="Uniform")
    top = ET.SubElement(grid, "Topology", TopologyType="Polyline",
                        NumberOfElements=str(n_seg), NodesPerElement="2")
    _data_item(top, h5name, "/interface/topology", (n_seg, 2), np.int64)
    _geometry(grid, h5name, n_points)
    return grid


def _mesh_attributes(grid, h5name: str, n_tri: int, skip=()) -> None:
    for name in ("material", "region"):
        if name not in skip:
            _attribute(grid, name, "Scalar", "Cell", h5name, f"/mesh/{name}", (n_tri,),
                       np.int64)


def _interface_attributes(grid, h5name: str, n_seg: int, skip=()) -> None:
    if "fiber" not in skip:
        _attribute(grid, "fiber", "Scalar", "Cell", h5name, "/interface/fiber", (n_seg,),
                   np.int64)


def _new_document():
    root = ET.Element("Xdmf", Version="3.0")
    return root, ET.SubElement(root, "Domain")


def _write_xml(path: str, root: ET.Element) -> None:
    """Write atomically: readers never see a half-written file."""
    ET.indent(root)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(b'<?xml version="1.0" encoding="utf-8"?>\n')
        f.write(ET.tostring(root, encoding="utf-8"))
        f.write(b"\n")
    os.replace(tmp, path)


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


def _unfold(lm, name: str, values: np.ndarray, macro) -> np.ndarray:
    """Rank 0: a gathered vertex field of a periodic cell on every point of the full mesh;
    the displacement of a point a lattice vector a away from its vertex is u + H a (H the
    macro displacement gradient [[exx, 0], [gxy, eyy]])."""
    per = getattr(lm, "periodicity", None)
    if per is None:
        return values
    out = values[per.master]
    if name == "displacement" and macro is not None:
        exx, eyy, gxy = map(float, macro)
        out = out + per.shift @ np.array([[exx, 0.0], [gxy, eyy]]).T
    return out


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
        root, domain = _new_document()
        grid = _bulk_grid(domain, h5name, n_points, n_tri)
        _mesh_attributes(grid, h5name, n_tri)
        _write_xml(xdmf_path, root)
        if n_seg:
            root, domain = _new_document()
            grid = _interface_grid(domain, h5name, n_points, n_seg)
            _interface_attributes(grid, h5name, n_seg)
            _write_xml(iface_path, root)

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
                    fields[kind] = [(name, _prepare(np.asarray(sub[name]))[1], sub[name].shape,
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
        gathers = {"vertex": gather_vertex_field, "cell": gather_cell_field,
                   "interface": gather_cohesive_field}
        data = {kind: {} for kind in groups}
        for kind in ("vertex", "cell", "interface"):
            for name in sorted(groups[kind]):
                g = gathers[kind](self.lm, np.asarray(groups[kind][name]))
                if g is not None:
                    if kind == "vertex":
                        g = _unfold(self.lm, name, g, macro)
                    data[kind][name] = _prepare(g)
        step = self._count

        def work():
            import h5py
            for fields in data.values():          # fail before touching the files
                for arr, _ in fields.values():
                    _number_type(arr.dtype)
            with h5py.File(self.h5_path, "a") as h5:
                steps = h5.require_group("steps")
                if str(step) in steps:            # left over from a write that failed
                    del steps[str(step)]
                grp = steps.create_group(str(step))
                grp.attrs["time"] = float(time)
                for k, v in (attrs or {}).items():
                    grp.attrs[k] = v
                for kind, fields in data.items():
                    sub = grp.create_group(kind)
                    for name, (arr, _) in fields.items():
                        sub.create_dataset(name, data=arr)
            self._steps.append({
                "time": float(time),
                "fields": {kind: [(name, kind_, arr.shape, arr.dtype.str)
                                  for name, (arr, kind_) in fields.items()]
                           for kind, fields in data.items()}})
            try:
                self._write_xdmf()
            except Exception:
                self._steps.pop()
                raise

        _run_on_root(self.comm, work)
        self._count += 1
        return step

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
        root, domain = _new_document()
        coll = ET.SubElement(domain, "Grid", Name="fields", GridType="Collection",
                             CollectionType="Temporal")
        for i, st in enumerate(self._steps):
            grid = _bulk_grid(coll, h5name, N, M)
            ET.SubElement(grid, "Time", Value=repr(st["time"]))
            for kind, center in (("vertex", "Node"), ("cell", "Cell")):
                for name, akind, shape, dt in st["fields"][kind]:
                    _attribute(grid, name, akind, center, h5name, f"/steps/{i}/{kind}/{name}",
                               shape, dt)
            _mesh_attributes(grid, h5name, M, skip={n for n, *_ in st["fields"]["cell"]})
        _write_xml(self.xdmf_path, root)
        if not self.has_interface:
            return
        root, domain = _new_document()
        coll = ET.SubElement(domain, "Grid", Name="interface_fields", GridType="Collection",
                             CollectionType="Temporal")
        for i, st in enumerate(self._steps):
            grid = _interface_grid(coll, h5name, N, K)
            ET.SubElement(grid, "Time", Value=repr(st["time"]))
            for name, akind, shape, dt in st["fields"]["vertex"]:
                _attribute(grid, name, akind, "Node", h5name, f"/steps/{i}/vertex/{name}",
                           shape, dt)
            for name, akind, shape, dt in st["fields"]["interface"]:
                _attribute(grid, name, akind, "Cell", h5name, f"/steps/{i}/interface/{name}",
                           shape, dt)
            _interface_attributes(grid, h5name, K,
                                  skip={n for n, *_ in st["fields"]["interface"]})
        _write_xml(self.interface_path, root)
