"""From a scene's geometry and mesh sections to the distributed cohesive mesh.

gmsh runs on rank 0 only; its errors are broadcast so every rank raises the same
`MeshError` (no rank is left waiting in a collective).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from .cell import GEOMETRIES
from .cohesive import check_cohesive, split_interfaces
from .meshdata import MeshData, MeshError
from .ordering import renumber_split_mesh
from .periodic import identify
from .plex import LocalMesh, distribute


class _Generated:
    """A geometry built from the geometry parameters (`cell.GEOMETRIES`), meshed by gmsh."""

    def __init__(self, kind: str):
        self.kind = kind

    def __call__(self, gp, mp) -> MeshData:
        from .mesher import mesh_geometry
        geometry = GEOMETRIES[self.kind](gp)
        return mesh_geometry(geometry, mp.h_fine, mp.h_coarse, mp.fine_band, mp.fine_strip,
                             mp.grading, h_interface=mp.h_interface)


def _user_mesh(gp, mp) -> MeshData:
    from .gmsh_reader import read_msh
    md = read_msh(gp.msh)
    md.periodic = gp.symmetry == "periodic"
    return md


def rve_packing(gp):
    """The packing of an rve geometry: the explicit list, or the random packing of (n_fibers,
    vf) or (vf, cell); shifted by `shift`, then tiled `tile` x `tile` (MeshError naming the
    keys if the request cannot be met)."""
    from .packing import PackingError, from_list, pack, shift, tile
    try:
        if gp.fibers:
            p = from_list(gp.fibers, gp.cell, min_gap=gp.min_gap)
        else:
            size = {"n_fibers": gp.n_fibers} if gp.n_fibers > 0 else {"cell": gp.cell}
            p = pack(vf=gp.vf, radius=gp.radius, radius_std=gp.radius_std,
                     min_gap=gp.min_gap, seed=gp.seed, **size)
        if any(gp.shift):
            p = shift(p, *gp.shift)
        if gp.tile > 1:
            p = tile(p, gp.tile)
    except PackingError as e:
        raise MeshError(f"geometry (kind = \"rve\"): {e}") from None
    return p


def _rve(gp, mp) -> MeshData:
    from .rve_mesher import mesh_packing
    md = mesh_packing(rve_packing(gp), mp.h_fine, mp.h_coarse, mp.h_interface, mp.grading)
    md.periodic = True
    return md


# geometry.kind -> (geometry parameters, mesh parameters) -> the serial mesh (rank 0)
GENERATORS = {"single_fiber": _Generated("single_fiber"), "two_fibers": _Generated("two_fibers"),
              "rve": _rve, "msh": _user_mesh}


def generate(gp, mp) -> MeshData:
    """Serial mesh of the scene's geometry (rank 0)."""
    if gp.kind not in GENERATORS:
        raise MeshError(f"geometry.kind = {gp.kind!r}: must be one of {', '.join(GENERATORS)}")
    return GENERATORS[gp.kind](gp, mp)


def build_mesh(gp, mp, comm=PETSc.COMM_WORLD) -> LocalMesh:
    """Generate the mesh of the geometry and mesh parameters (rank 0), then
    `distribute_mesh`."""
    md = None
    err = ""
    if comm.getRank() == 0:
        try:
            md = generate(gp, mp)
        except MeshError as e:
            err = str(e)
    err = comm.tompi4py().bcast(err, root=0)
    if err:
        raise MeshError(err)
    return distribute_mesh(md, comm)


def distribute_mesh(md: MeshData | None, comm=PETSc.COMM_WORLD) -> LocalMesh:
    """Split the interfaces of rank 0's mesh, number it along a Hilbert curve (memory
    locality, mesh/ordering.py), build the plex, distribute, check (collective; `md` is
    only read on rank 0)."""
    mcomm = comm.tompi4py()
    sm = per = None
    err = ""
    if comm.getRank() == 0:
        try:
            sm = renumber_split_mesh(split_interfaces(md))
            if md.periodic:
                check_cohesive(sm.points, sm.triangles, sm.cohesive, sm.cohesive_neg_cell,
                               sm.cohesive_pos_cell)
                sm, per = identify(sm, md.bounds)
        except MeshError as e:
            err = str(e)
    err = mcomm.bcast(err, root=0)
    if err:
        raise MeshError(err)
    meta = mcomm.bcast((md.materials, [tuple(map(float, f)) for f in md.fibers],
                        md.fiber_materials(), tuple(map(float, md.bounds)),
                        None if per is None else per.period, md.packing_stats, md.fiber_ids)
                       if comm.getRank() == 0 else None, root=0)
    materials, fibers, fiber_materials, bounds, period, packing, fiber_ids = meta
    lm = distribute(sm, materials, fibers, bounds, comm, period=period)
    lm.fiber_materials = list(fiber_materials)
    lm.periodicity = per
    lm.packing_stats = packing
    lm.fiber_ids = fiber_ids
    return lm


def mesh_summary(lm: LocalMesh, dof_counts: dict | None = None) -> dict:
    """Global counts (collective): vertices, cells per material, cohesive cells, interface
    length, element sizes, dofs, ranks."""
    comm = lm.comm
    owned = lm.vertex_owned
    nverts = comm.allreduce(int(owned.sum()))
    cells = {}
    for i, name in enumerate(lm.materials):
        cells[name] = comm.allreduce(int(np.sum(lm.tri_material == i)))
    if len(lm.tri):
        x = lm.cell_coords(lm.tri)
        e = np.concatenate([np.linalg.norm(x[:, j] - x[:, (j + 1) % 3], axis=1)
                            for j in range(3)])
        hmin, hmax = float(e.min()), float(e.max())
    else:
        hmin, hmax = np.inf, 0.0
    xc = lm.cell_coords(lm.coh)
    ilen = float(np.linalg.norm(xc[:, 1] - xc[:, 0], axis=1).sum()) if len(lm.coh) else 0.0
    out = {
        "vertices": nverts,
        "cells": cells,
        "cohesive_cells": comm.allreduce(len(lm.coh)),
        "interface_length": comm.allreduce(ilen),
        "h_min": comm.allreduce(hmin, op=_mpi_min()),
        "h_max": comm.allreduce(hmax, op=_mpi_max()),
        "ranks": comm.Get_size(),
        "fibers": [[float(v) for v in f[:3]] for f in lm.fibers],
    }
    if lm.packing_stats is not None:
        out["packing"] = lm.packing_stats
    if dof_counts is not None:
        out["dofs"] = dof_counts
    return out


def _mpi_min():
    from mpi4py import MPI
    return MPI.MIN


def _mpi_max():
    from mpi4py import MPI
    return MPI.MAX
