"""The XDMF 3 light data of pfpetsc's output: the XML elements that point into the HDF5
file (grids, topology, geometry, attributes) and the atomic write of a document. The
HDF5 side and the file layout are in xdmf.py."""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np


def number_type(dtype) -> tuple[str, str]:
    dt = np.dtype(dtype)
    if dt.kind == "f":
        return "Float", str(dt.itemsize)
    if dt.kind == "i":
        return "Int", str(dt.itemsize)
    if dt.kind == "u":
        return "UInt", str(dt.itemsize)
    raise TypeError(f"cannot write arrays of dtype {dt} to XDMF")


def attribute_kind(shape) -> str:
    """XDMF AttributeType of a stored dataset's shape (2-vectors are stored padded to 3)."""
    if len(shape) == 1 or shape[1] == 1:
        return "Scalar"
    return {3: "Vector", 6: "Tensor6", 9: "Tensor"}.get(int(shape[1]), "Matrix")


def data_item(parent, h5name: str, path: str, shape, dtype) -> ET.Element:
    nt, prec = number_type(dtype)
    di = ET.SubElement(parent, "DataItem", Dimensions=" ".join(str(int(s)) for s in shape),
                       NumberType=nt, Precision=prec, Format="HDF")
    di.text = f"{h5name}:{path}"
    return di


def attribute(grid, name: str, kind: str, center: str, h5name: str, path: str,
               shape, dtype) -> None:
    at = ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center=center)
    data_item(at, h5name, path, shape, dtype)


def geometry(grid, h5name: str, n_points: int) -> None:
    geo = ET.SubElement(grid, "Geometry", GeometryType="XY")
    data_item(geo, h5name, "/mesh/geometry", (n_points, 2), np.float64)


def _grid(parent, name: str, kind: str, h5name: str, n_points: int, n_cells: int,
          nodes: int) -> ET.Element:
    """A uniform grid `name` of `n_cells` cells of `kind` (topology /<name>/topology) on
    the mesh's points."""
    grid = ET.SubElement(parent, "Grid", Name=name, GridType="Uniform")
    top = ET.SubElement(grid, "Topology", TopologyType=kind,
                        NumberOfElements=str(n_cells), NodesPerElement=str(nodes))
    data_item(top, h5name, f"/{name}/topology", (n_cells, nodes), np.int64)
    geometry(grid, h5name, n_points)
    return grid


def bulk_grid(parent, h5name: str, n_points: int, n_tri: int) -> ET.Element:
    return _grid(parent, "mesh", "Triangle", h5name, n_points, n_tri, 3)


def interface_grid(parent, h5name: str, n_points: int, n_seg: int) -> ET.Element:
    return _grid(parent, "interface", "Polyline", h5name, n_points, n_seg, 2)


def mesh_attributes(grid, h5name: str, n_tri: int, skip=()) -> None:
    for name in ("material", "region"):
        if name not in skip:
            attribute(grid, name, "Scalar", "Cell", h5name, f"/mesh/{name}", (n_tri,),
                       np.int64)


def interface_attributes(grid, h5name: str, n_seg: int, skip=()) -> None:
    if "fiber" not in skip:
        attribute(grid, "fiber", "Scalar", "Cell", h5name, "/interface/fiber", (n_seg,),
                   np.int64)


def new_document():
    root = ET.Element("Xdmf", Version="3.0")
    return root, ET.SubElement(root, "Domain")


def write_xml(path: str, root: ET.Element) -> None:
    """Write atomically: readers never see a half-written file."""
    ET.indent(root)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(b'<?xml version="1.0" encoding="utf-8"?>\n')
        f.write(ET.tostring(root, encoding="utf-8"))
        f.write(b"\n")
    os.replace(tmp, path)
