"""From raw mesh arrays (as gmsh gives them) to a validated `MeshData`.

`build_mesh_data` compacts nodes, orients triangles counter-clockwise, checks the
interfaces, orients interface edges with the fiber on their left, assigns them to fibers
(exact circles of a generator, or circles fitted to each interface loop of a user mesh)
and labels fiber regions. All of it is vectorised: ~500k triangles take well under a
second.
"""
from __future__ import annotations

from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from .edges import EdgeTable, edge_keys, has_directed_edge
from .meshdata import MeshData, MeshError, fmt_xy, signed_areas

def build_mesh_data(points: np.ndarray,
                    triangles: np.ndarray,
                    tri_material: np.ndarray,
                    materials: Sequence[str],
                    interface_edges: np.ndarray,
                    interface_group: np.ndarray,
                    interface_group_names: Sequence[str],
                    boundary: Dict[str, np.ndarray],
                    fibers: Optional[Sequence[Tuple[float, float, float]]] = None,
                    h_fine: Optional[float] = None,
                    h_coarse: Optional[float] = None,
                    source: str = "mesh") -> MeshData:
    """Validate raw mesh arrays and assemble a `MeshData`.

    ``points`` may contain unused nodes (e.g. geometry points); triangles and
    edges index into it.  ``fibers`` gives the exact fiber circles for
    generated meshes; when None they are fitted to the interface loops.
    Raises MeshError with a message naming ``source``.
    """
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    tri_material = np.asarray(tri_material, dtype=np.int64)
    interface_group = np.asarray(interface_group, dtype=np.int64)
    materials = list(materials)
    if triangles.shape[0] == 0:
        raise MeshError(f"{source}: no triangles in the 2D physical groups")
    pts, tri, iface, bnd = _compact(source, points, triangles, interface_edges, boundary)

    xmin, ymin = pts.min(axis=0)
    xmax, ymax = pts.max(axis=0)
    bounds = (float(xmin), float(xmax), float(ymin), float(ymax))
    tol = 1e-9 * max(xmax - xmin, ymax - ymin)

    # Orientation does not change the edge set, so one table serves all the
    # queries below and the final check.
    table = EdgeTable(tri, pts.shape[0])
    groups = [interface_group_names[g] for g in interface_group]
    iface = _oriented_interface(source, pts, tri, tri_material, materials, iface, groups,
                                table, bounds, tol)
    fibers, iface_fiber = _assign_fibers(source, pts, iface, fibers, bounds)
    cell_region = _fiber_regions(table, tri_material, materials, iface, iface_fiber)
    _check_boundary(source, pts, table, bnd, bounds, tol)

    mesh = MeshData(points=pts, triangles=tri, materials=materials,
                    cell_material=tri_material, cell_region=cell_region,
                    interface_edges=np.ascontiguousarray(iface, dtype=np.int64),
                    interface_fiber=iface_fiber, fibers=list(fibers),
                    boundary={k: np.ascontiguousarray(v) for k, v in bnd.items()},
                    bounds=bounds, h_fine=h_fine, h_coarse=h_coarse, source=source)
    try:
        return mesh._check(table)
    except MeshError as e:
        raise MeshError(f"{source}: {e}") from None


def _compact(source, points, triangles, interface_edges, boundary):
    """Keep only the nodes triangles use (edge nodes outside that set would be dangling
    edges: reported, not dropped) and orient every triangle counter-clockwise (gmsh keeps
    the orientation of the underlying surface, which is arbitrary for user files)."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    if triangles.min() < 0 or triangles.max() >= points.shape[0]:
        raise MeshError(f"{source}: triangles reference unknown nodes")
    mask = np.zeros(points.shape[0], dtype=bool)   # O(N), cheaper than np.unique
    mask[triangles.ravel()] = True
    used = np.flatnonzero(mask)
    remap = np.full(points.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    pts = points[used]
    tri = remap[triangles]

    def remap_edges(what, e):
        e = np.asarray(e, dtype=np.int64).reshape(-1, 2)
        out = remap[e]
        if np.any(out < 0):
            i = int(np.flatnonzero((out < 0).any(axis=1))[0])
            raise MeshError(f"{source}: {what} has edges whose nodes belong to no triangle, "
                            f"e.g. at {fmt_xy(points[e[i]].mean(0))}")
        return out

    iface = remap_edges("interface", interface_edges)
    bnd = {nm: remap_edges(f"group {nm!r}", e) for nm, e in boundary.items()}
    cw = signed_areas(pts, tri) < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    return pts, tri, iface, bnd


def _oriented_interface(source, pts, tri, tri_material, materials, iface, groups, table,
                        bounds, tol):
    """Check that every interface edge separates two triangles of different materials and
    orient it with the fiber-side triangle on its left, so edges run CCW around each
    fiber: the non-matrix side, or the side with the larger material index when neither
    side is "matrix"."""
    if not iface.size:
        return iface
    count, t0, t1 = table.neighbours(iface)
    mid = pts[iface].mean(axis=1)
    none = count == 0
    if np.any(none):
        i = int(np.flatnonzero(none)[0])
        raise MeshError(f"{source}: interface group {groups[i]!r}: {int(none.sum())} edge(s) "
                        f"are not edges of any triangle, e.g. at {fmt_xy(mid[i])}")
    one = count == 1
    if np.any(one):
        _one_sided(source, pts, iface, one, groups, mid, bounds, tol)
    more = count > 2
    if np.any(more):
        i = int(np.flatnonzero(more)[0])
        raise MeshError(f"{source}: interface edge at {fmt_xy(mid[i])} is shared by "
                        f"{int(count[i])} triangles (overlapping surfaces?)")
    same = tri_material[t0] == tri_material[t1]
    if np.any(same):
        i = int(np.flatnonzero(same)[0])
        raise MeshError(f"{source}: interface group {groups[i]!r}: {int(same.sum())} edge(s) "
                        f"have material {materials[tri_material[t0[i]]]!r} on both sides, e.g. "
                        f"at {fmt_xy(mid[i])}; an interface must separate two different materials")
    rank = tri_material.copy()
    if "matrix" in materials:
        rank[tri_material == materials.index("matrix")] = -1
    fiber_side = np.where(rank[t0] > rank[t1], t0, t1)
    left = has_directed_edge(tri[fiber_side], iface)
    return np.where(left[:, None], iface, iface[:, ::-1])


def _one_sided(source, pts, iface, one, groups, mid, bounds, tol):
    """Raise the clearest error for interface edges with a triangle on one side only."""
    on_outer = _on_bounds(mid, bounds, tol) & one
    if np.any(on_outer):
        i = int(np.flatnonzero(on_outer)[0])
        raise MeshError(f"{source}: interface group {groups[i]!r}: {int(on_outer.sum())} "
                        f"edge(s) lie on the outer boundary, e.g. at {fmt_xy(mid[i])}; an "
                        "interface must separate two materials")
    dup = _duplicated_nodes(pts, tol)
    i = int(np.flatnonzero(one)[0])
    if np.any(dup[iface[one]]):
        raise MeshError(f"{source}: the interface is not conforming: nodes are duplicated on "
                        f"its two sides (e.g. at {fmt_xy(mid[i])}, group {groups[i]!r}); fiber "
                        "and matrix must share the interface curve (gmsh: occ.fragment / "
                        "BooleanFragments, or Coherence) so that both sides use the same nodes")
    raise MeshError(f"{source}: interface group {groups[i]!r}: {int(one.sum())} edge(s) have a "
                    f"triangle on one side only, e.g. at {fmt_xy(mid[i])}: the interface is not "
                    "conforming (the two sides do not share nodes) or a material is missing there")


def _assign_fibers(source, pts, iface, fibers, bounds):
    """(fibers, fiber index of each interface edge): the given circles (generated meshes),
    each edge to the nearest, or circles fitted to the interface loops (user meshes)."""
    if fibers is None:
        return _fit_fibers(pts, iface, bounds)
    fibers = [tuple(float(v) for v in f) for f in fibers]
    if not iface.size:
        return fibers, np.zeros(0, dtype=np.int64)
    if not fibers:
        raise MeshError(f"{source}: interface edges but no fibers given")
    # Nearest circle: |distance to centre - R| is ~h^2/(8R) on the
    # right fiber and at least the fiber gap on any other.
    return fibers, nearest_circle(pts[iface].mean(axis=1), np.asarray(fibers, dtype=np.float64))


def _circle_distance(p: np.ndarray, c: np.ndarray) -> np.ndarray:
    """|distance from points p to the centres c - R|, elementwise (broadcasting)."""
    return np.abs(np.hypot(p[..., 0] - c[..., 0], p[..., 1] - c[..., 1]) - c[..., 2])


def nearest_circle(points: np.ndarray, circles: np.ndarray, block: int = 4096) -> np.ndarray:
    """For each point, the index of the circle (cx, cy, R) minimising |distance to the
    centre - R|, the lowest index on ties: what np.argmin over the (points x circles)
    distance matrix gives, without that matrix (at 4000 fibers it held 196k x 4k doubles
    three times over and was most of the 20.9 GB peak of the mesh build, issue 17).

    Candidates are the centres in the 3 x 3 cells of a grid of side g = 2 max R around
    each point. A centre outside them is at least g away, so its circle is at least
    g - max R from the point: a best candidate below that (less a margin for the rounding
    of the cell index) is the global minimum. The points whose best is not (far from
    every circle: in the gaps of a packing) get the same search on a grid twice as
    coarse, up to 4 times, and the rest a search over all circles, in blocks."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    n = len(points)
    arg = np.full(n, -1, dtype=np.int64)
    if n == 0 or len(circles) == 0:
        return arg
    rmax = float(circles[:, 2].max())
    g = 2.0 * rmax if rmax > 0 else 1.0
    unsure = np.arange(n)
    for _ in range(5):
        a, best = _grid_nearest(points[unsure], circles, g)
        arg[unsure] = a
        unsure = unsure[best >= (g - rmax) * (1.0 - 1e-9)]
        if not len(unsure):
            return arg
        g *= 2.0
    for s in range(0, len(unsure), block):
        rows = unsure[s:s + block]
        arg[rows] = np.argmin(_circle_distance(points[rows, None, :], circles[None, :, :]),
                              axis=1)
    return arg


def _grid_nearest(points: np.ndarray, circles: np.ndarray, g: float):
    """(index, distance) of the nearest circle among the centres in the 3 x 3 cells of a
    grid of side g around each point (index -1, distance inf where there are none)."""
    n = len(points)
    arg = np.full(n, -1, dtype=np.int64)
    best = np.full(n, np.inf)
    lo = np.minimum(circles[:, :2].min(axis=0), points.min(axis=0))
    cell_c = np.floor((circles[:, :2] - lo) / g).astype(np.int64) + 1
    cell_p = np.floor((points - lo) / g).astype(np.int64) + 1
    width = int(max(cell_c[:, 0].max(), cell_p[:, 0].max())) + 2
    key = cell_c[:, 0] + width * cell_c[:, 1]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    per_cell = int(np.unique(sorted_key, return_counts=True)[1].max())  # not a dense grid
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            q = (cell_p[:, 0] + dx) + width * (cell_p[:, 1] + dy)
            first = np.searchsorted(sorted_key, q, "left")
            end = np.searchsorted(sorted_key, q, "right")
            for j in range(per_cell):
                ok = first + j < end
                if not ok.any():
                    continue
                k = order[np.minimum(first + j, len(order) - 1)]
                d = _circle_distance(points, circles[k])
                better = ok & ((d < best) | ((d == best) & (k < arg)))
                best[better] = d[better]
                arg[better] = k[better]
    return arg, best


def nearest_circle_periodic(points: np.ndarray, circles: np.ndarray, period) -> np.ndarray:
    """nearest_circle on a periodic cell (period (Lx, Ly), None: not periodic): the
    distance to each circle through its nearest lattice image (as
    periodic.minimum_image gives it), from the circles' 3 x 3 images. Points and centres
    lie within a period of each other (a cell's points and its fibers), so the nearest
    image is among them. Ties go to the lowest circle index, as without a period."""
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    if period is None or len(circles) == 0:
        return nearest_circle(points, circles)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(points) == 0:
        return np.full(0, -1, dtype=np.int64)
    L = np.asarray(period, dtype=np.float64)
    shifts = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], dtype=np.float64) * L
    images = np.repeat(circles, len(shifts), axis=0)       # circle-major: k * 9 + image
    images[:, :2] += np.tile(shifts, (len(circles), 1))
    owner = np.repeat(np.arange(len(circles)), len(shifts))
    # a nearest image is within half a period of its point in x and y: the others never win
    lo, hi = points.min(axis=0) - 0.5 * L, points.max(axis=0) + 0.5 * L
    keep = np.all((images[:, :2] >= lo) & (images[:, :2] <= hi), axis=1)
    arg = nearest_circle(points, images[keep])
    return np.where(arg >= 0, owner[keep][np.maximum(arg, 0)], -1)


def _on_bounds(xy: np.ndarray, bounds, tol) -> np.ndarray:
    xmin, xmax, ymin, ymax = bounds
    return ((np.abs(xy[:, 0] - xmin) <= tol) | (np.abs(xy[:, 0] - xmax) <= tol)
            | (np.abs(xy[:, 1] - ymin) <= tol) | (np.abs(xy[:, 1] - ymax) <= tol))



def _duplicated_nodes(points: np.ndarray, tol: float) -> np.ndarray:
    """Mask of nodes that coincide (within ~tol) with another node."""
    q = np.round(points / max(tol, np.finfo(float).tiny)).astype(np.int64)
    _, inv, counts = np.unique(q, axis=0, return_inverse=True, return_counts=True)
    return counts[inv.reshape(-1)] > 1



def connected_components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Component label (0..C-1) of n vertices joined by the edges (a[i], b[i]).

    Vectorised hook-and-compress (Shiloach--Vishkin style): each round hooks
    every root onto the smallest neighbouring root, then compresses paths by
    pointer jumping; it needs O(log n) rounds in practice, not O(diameter).
    """
    parent = np.arange(n, dtype=np.int64)
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    while True:
        pa, pb = parent[a], parent[b]
        diff = pa != pb
        if not np.any(diff):
            break
        pa, pb = pa[diff], pb[diff]
        lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
        np.minimum.at(parent, hi, lo)          # hook larger root under smaller
        while True:                            # compress to roots
            gp = parent[parent]
            if np.array_equal(gp, parent):
                break
            parent = gp
    _, labels = np.unique(parent, return_inverse=True)
    return labels.reshape(-1).astype(np.int64)



def _fit_circle(xy: np.ndarray) -> Tuple[float, float, float]:
    """Algebraic (Kasa) least-squares circle through points.

    For a closed, evenly meshed loop this agrees with "centre = mean of the
    nodes, R = mean distance"; unlike the mean it also gives the right centre
    for an arc (a fiber cut by a symmetry line or the cell edge).  Falls back
    to the mean for (near) collinear points.
    """
    c0 = xy.mean(axis=0)
    p = xy - c0
    A = np.column_stack([2.0 * p, np.ones(len(p))])
    rhs = np.sum(p * p, axis=1)
    sol, _, rank, sv = np.linalg.lstsq(A, rhs, rcond=None)
    if rank == 3 and sv[-1] > 1e-8 * sv[0]:
        c = c0 + sol[:2]
    else:
        c = c0
    r = float(np.mean(np.hypot(*(xy - c).T)))
    return float(c[0]), float(c[1]), r



def _fit_fibers(pts, iface, bounds):
    """Fibers of a user mesh: one per connected interface loop (or arc)."""
    if iface.size == 0:
        return [], np.zeros(0, dtype=np.int64)
    nodes, local = np.unique(iface, return_inverse=True)
    local = local.reshape(-1, 2)
    comp_of_node = connected_components(nodes.size, local[:, 0], local[:, 1])
    comp_of_edge = comp_of_node[local[:, 0]]
    ncomp = int(comp_of_node.max()) + 1
    fits = [_fit_circle(pts[nodes[comp_of_node == c]]) for c in range(ncomp)]
    # Deterministic order: the fiber closest to the cell centre first (the
    # convention of the generators: fiber 0 is the central one).
    cx, cy = 0.5 * (bounds[0] + bounds[1]), 0.5 * (bounds[2] + bounds[3])
    order = sorted(range(ncomp), key=lambda c: (round(np.hypot(fits[c][0] - cx, fits[c][1] - cy), 12),
                                                fits[c][0], fits[c][1]))
    rank = np.empty(ncomp, dtype=np.int64)
    rank[order] = np.arange(ncomp)
    return [fits[c] for c in order], rank[comp_of_edge]



def _fiber_regions(table, tri_material, materials, iface, iface_fiber):
    """0 for matrix; i+1 for the connected non-matrix region bounded by the
    interface of fiber i; -1 when a region touches no interface or several
    fibers' interfaces."""
    m = tri_material.shape[0]
    region = np.full(m, -1, dtype=np.int64)
    matrix = materials.index("matrix") if "matrix" in materials else -1
    is_matrix = tri_material == matrix
    region[is_matrix] = 0
    if np.all(is_matrix) or iface.size == 0:
        return region
    # Triangle adjacency within one material: consecutive equal keys in the
    # sorted edge table are the two triangles sharing an interior edge.
    ta, tb = table.interior_pairs()
    # Only non-matrix regions need labels; leaving the (large) matrix out of
    # the component search keeps it cheap.
    keep = (tri_material[ta] == tri_material[tb]) & ~is_matrix[ta]
    comp = connected_components(m, ta[keep], tb[keep])
    # Every non-matrix triangle on an interface edge votes for that fiber.
    _, t0, t1 = table.neighbours(iface)
    t = np.concatenate([t0, t1])
    f = np.concatenate([iface_fiber, iface_fiber])
    sel = ~is_matrix[t]
    c, f = comp[t[sel]], f[sel]
    ncomp = int(comp.max()) + 1
    fmin = np.full(ncomp, np.iinfo(np.int64).max)
    fmax = np.full(ncomp, -1)
    np.minimum.at(fmin, c, f)
    np.maximum.at(fmax, c, f)
    unique_vote = fmin == fmax                 # exactly one fiber voted
    label = np.where(unique_vote, fmax + 1, -1)
    region[~is_matrix] = label[comp[~is_matrix]]
    return region



def _check_boundary(source, pts, table, bnd, bounds, tol):
    """Each named edge group lies on its bounding-box line and covers all of
    the mesh's free edges on that line (a partial "left" would silently give
    wrong boundary conditions)."""
    xmin, xmax, ymin, ymax = bounds
    n = pts.shape[0]
    free = table.free_edges()
    lines = {"left": (0, xmin), "right": (0, xmax), "bottom": (1, ymin), "top": (1, ymax)}
    for name, (axis, value) in lines.items():
        if name not in bnd:
            continue
        e = bnd[name]
        if e.size == 0:
            raise MeshError(f"{source}: edge group {name!r} has no line elements")
        off = np.abs(pts[e, axis] - value) > tol
        if np.any(off):
            i = int(np.flatnonzero(off.any(axis=1))[0])
            raise MeshError(f"{source}: edge group {name!r} has edges off the line "
                            f"{'xy'[axis]} = {value:.6g} (the cell's {name} edge), e.g. at "
                            f"{fmt_xy(pts[e[i]].mean(0))}")
        on_line = np.all(np.abs(pts[free, axis] - value) <= tol, axis=1)
        want = np.sort(edge_keys(free[on_line][:, 0], free[on_line][:, 1], n))
        have = np.unique(edge_keys(e[:, 0], e[:, 1], n))
        missing = np.setdiff1d(want, have, assume_unique=True)
        if missing.size:
            k = missing[0]
            at = pts[[k // n, k % n]].mean(0)
            raise MeshError(f"{source}: edge group {name!r} does not cover the whole cell edge "
                            f"{'xy'[axis]} = {value:.6g}: {missing.size} boundary edge(s) missing, "
                            f"e.g. at {fmt_xy(at)}")
