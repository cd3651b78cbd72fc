"""The sparse products of ElementScatter.add_weighted: for each SeqAIJ block of a matrix,
a fixed matrix of the block's stored entries by (term, cell) whose entries are the
element matrices' entries, so that the block's values are one product with the cell
weights (docs/solvers.md, "the g K0 Jacobian as one sparse product per block")."""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

INT = PETSc.IntType


def products(inv, bins, n, per_cell, Ks, orders, ghost, step):
    """Row j of a block's matrix holds the element entries that sum into its stored entry
    j (orders: the summed pair of each stored entry), their columns (term t, cell c) ->
    t * n + c in ascending order; `ghost` (indptr, cols, pairs) of the rows other ranks
    own gets one of its own. inv: the summed pair of each element entry of one term
    (`bins` of them); per_cell: None for the (m, n) upper layout (entry e is cell e % n),
    else the m*m entries per cell of the (n, m*m) one (cell e // m*m). Everything per
    entry is made `step` entries at a time from one sort of the entries by (pair, column),
    into arrays the matrices keep (createAIJWithArrays, no copy): besides the products,
    the sort's key and permutation are the only whole-size arrays (8 bytes per entry).
    Returns (block matrices, None for an empty block; the ghost rows' (indptr, cols,
    matrix) or None)."""
    T, L = len(Ks), len(inv)
    flat = (np.ascontiguousarray(Ks[0]).reshape(-1) if T == 1 else
            np.concatenate([np.ascontiguousarray(K).reshape(-1) for K in Ks]))

    def column(e):
        t, e = np.divmod(e, L)
        c = e % n if per_cell is None else e // per_cell
        c += t * n
        return c

    key = np.tile(inv, T).astype(np.int64, copy=False)
    key *= T * n
    for a in range(0, T * L, step):
        key[a:a + step] += column(np.arange(a, min(T * L, a + step), dtype=np.int64))
    perm = np.argsort(key, kind="stable")
    del key
    count = np.bincount(inv, minlength=bins + 1) * T
    first = np.concatenate([[0], np.cumsum(count)[:-1]])

    def rows_of(pairs):
        c = count[pairs]
        indptr = np.concatenate([[0], np.cumsum(c)]).astype(INT)
        cols = np.empty(int(indptr[-1]), dtype=INT)
        vals = np.empty(int(indptr[-1]))
        rows = max(1, step // 8)
        for r0 in range(0, len(pairs), rows):
            r1 = min(len(pairs), r0 + rows)
            a0, a1 = int(indptr[r0]), int(indptr[r1])
            ent = np.arange(a0, a1, dtype=np.int64)
            ent += np.repeat(first[pairs[r0:r1]] - indptr[r0:r1], c[r0:r1])
            e = perm[ent]
            vals[a0:a1] = flat[e]
            cols[a0:a1] = column(e)
        return PETSc.Mat().createAIJWithArrays((len(pairs), T * n), (indptr, cols, vals),
                                               comm=PETSc.COMM_SELF)

    blocks = [rows_of(np.asarray(o, dtype=np.int64)) if len(o) else None for o in orders]
    if ghost is not None:
        indptr, cols, src = ghost
        ghost = (indptr, cols, rows_of(np.asarray(src, dtype=np.int64)))
    return blocks, ghost
