"""Element matrices into PETSc matrices: per element (`add_element_matrices`) or through a
local CSR pattern computed once (`ElementScatter`), written in place into the matrix's
value arrays (one SeqAIJ, or an MPIAIJ's two blocks and the rows other ranks own through
setValues)."""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from .weighted_sum import products
from ..capi import (mpiaij_blocks, nonzero_state, release_free_memory, seqaij_row_ij,
                    seqaij_values)

ADD = PETSc.InsertMode.ADD_VALUES
INT = PETSc.IntType
_CHUNK = 1 << 19      # entries per block of the in-place paths
# Above this many cells a scatter trades time for memory, where memory is what limits a
# run: the bulk sums its element matrices block by block (add_blocks; 168 bytes per cell
# less at the Jacobian's peak, about 5 % more time per Jacobian) and the in-place order is
# int32 (4 bytes per matrix entry less, 0.12 KiB per cell for the bulk; its gathers take
# about 45 % longer). Measured on rve-tension, docs/rve.md ("The first step's peak").
LARGE_CELLS = 500_000
# Up to this many cells per rank the `g K0` bulk and the damage Hessian are summed by
# add_weighted's sparse products: 0.35 KiB per cell more held than the blocked sum (the
# products replace the entries' pairs and the matrices' orders), about 1 KiB per cell
# more while the first is built, for 2.4-3.8x less time per Jacobian (docs/solvers.md,
# "the g K0 Jacobian as one sparse product per block").
WEIGHTED_CELLS = 1_000_000


def add_element_matrices(A: PETSc.Mat, dofs: np.ndarray, K: np.ndarray) -> None:
    """One batched call; petsc4py 3.18 divides by the batch size, so skip empty batches."""
    if len(dofs):
        dofs = np.ascontiguousarray(dofs)    # petsc4py takes C-ordered index arrays only
        A.setValuesLocalRCV(dofs, dofs, K.reshape(len(dofs), -1), addv=ADD)


class ElementScatter:
    """Adds element matrices into a Mat through a local CSR pattern computed once.

    The element entries are summed per (row, column) with one bincount and handed to
    PETSc row by row (MatSetValuesLocal per row, in C): about half the time of one
    MatSetValuesLocal per element (docs/bench/code_decisions.md).
    Entries on negative (constrained) dofs are dropped, as MatSetValuesLocal does.

    Two layouts of the element matrices:
    - ``symmetric=False``: K (n, m, m), every entry;
    - ``symmetric=True``: K (m (m + 1) / 2, n), the upper triangles only, component-major
      in the order of ``np.triu_indices(m)``. Each unordered dof pair is summed once
      and copied to both (r, c) and (c, r), which saves 40 % of the element work.
    """

    def __init__(self, dofs: np.ndarray, nloc: int, symmetric: bool = False):
        self._args = (np.asarray(dofs), nloc, symmetric)   # a reference, not a copy
        self._mat_orders: dict = {}     # Mat handle -> (Mat, its order; None: setValues)
        self._build(*self._args)

    def _build(self, dofs: np.ndarray, nloc: int, symmetric: bool) -> None:
        # Built one element-matrix entry position (a column of `dofs` pairs) at a time:
        # the whole-array version held ~10 int64 arrays of 21 entries per cell at once,
        # about 2 KiB per cell, the peak of an RVE's set-up (docs/rve.md).
        n, m = dofs.shape
        stride = np.int64(max(nloc, 1))
        if symmetric:
            I, J = np.triu_indices(m)
        else:
            I, J = np.repeat(np.arange(m), m), np.tile(np.arange(m), m)
        self.shape = (len(I) * n,)
        self.entries_per_cell, self.symmetric, self.ncells = len(I), symmetric, n
        # entries on a negative dof go to one extra bin, dropped after the sum: no gather
        # of the kept entries at every assembly
        keys, dropped = [], False
        for a, b in zip(I, J):
            key, ok = self._keys(dofs, a, b, stride, symmetric)
            if symmetric and a != b and np.any(ok & (dofs[:, a] == dofs[:, b])):
                raise ValueError("ElementScatter(symmetric=True): a cell repeats a dof")
            dropped |= not ok.all()
            keys.append(np.unique(key[ok]))
        upair = _unique_inplace(np.concatenate(keys) if keys else np.zeros(0, np.int64))
        del keys
        self.npairs = len(upair)
        self.inv = np.empty(self.shape, dtype=np.intp)
        # the element matrices' layout: (pair, cell) upper triangles or (cell, m, m)
        inv = self.inv.reshape(len(I), n) if symmetric else self.inv.reshape(n, len(I)).T
        for k, (a, b) in enumerate(zip(I, J)):
            key, ok = self._keys(dofs, a, b, stride, symmetric)
            inv[k] = np.searchsorted(upair, key)
            inv[k][~ok] = self.npairs
        self.bins = self.npairs + 1 if dropped else self.npairs
        rows, cols = (upair // stride).astype(INT), (upair % stride).astype(INT)
        del upair
        if symmetric:
            # upper entries (lo, hi) in row lo, in the pairs' (row, column) order; lower
            # ones (hi, lo) in row hi, by a stable sort on hi (lo ascending within a row)
            # and before the row's upper entries (lo < hi): the CSR of both orientations
            off = np.flatnonzero(rows != cols).astype(INT)
            lower = off[np.argsort(cols[off], kind="stable")]
            del off
            n_up = np.bincount(rows, minlength=nloc)
            n_low = np.bincount(cols[lower], minlength=nloc)
            self.indptr = np.concatenate([[0], np.cumsum(n_up + n_low)]).astype(INT)
            self.nnz = int(self.indptr[-1])
            self.src = np.empty(self.nnz, dtype=np.intp)   # CSR entry -> summed pair
            self.cols = np.empty(self.nnz, dtype=INT)
            start = self.indptr[:-1]
            # each entry's place: its row's start, after the lower run for an upper entry,
            # plus its rank within its run
            pos = np.arange(self.npairs, dtype=np.int64)
            pos -= (np.cumsum(n_up) - n_up)[rows]
            pos += start[rows]
            pos += n_low[rows]
            self.src[pos] = np.arange(self.npairs)
            self.cols[pos] = cols
            low_rows = cols[lower]
            pos = np.arange(len(lower), dtype=np.int64)
            pos -= (np.cumsum(n_low) - n_low)[low_rows]
            pos += start[low_rows]
            self.src[pos] = lower
            self.cols[pos] = rows[lower]
        else:
            self.src = None
            self.nnz = self.npairs
            self.cols = cols
            self.indptr = np.concatenate(
                [[0], np.cumsum(np.bincount(rows, minlength=nloc))]).astype(INT)

    @staticmethod
    def _keys(dofs, a, b, stride, symmetric):
        """The (row, column) keys of the entries (a, b) of every cell (the unordered pair
        in the upper layout), and where both dofs are kept."""
        r, c = dofs[:, a].astype(np.int64), dofs[:, b].astype(np.int64)
        ok = (r >= 0) & (c >= 0)
        if symmetric:
            r, c = np.minimum(r, c), np.maximum(r, c)
        return r * stride + c, ok

    def values(self, K: np.ndarray) -> np.ndarray:
        """The summed CSR values of the local pattern (rows, then columns, ascending)."""
        self._ensure_pattern()
        return self._csr_values(self._summed_whole(K, self.bins))

    def add(self, A: PETSc.Mat, K: np.ndarray) -> None:
        """Add the element matrices K (the layout of the class docstring) into A."""
        self._add_summed(A, lambda nbins: self._summed_whole(K, nbins))

    def add_weighted(self, A: PETSc.Mat, K, w, key=None) -> None:
        """Add sum_c w[c] K_c into A, for fixed element matrices K (this layout) and cell
        weights w; K and w may also be tuples of such terms (sum_t sum_c w_t[c] K_t,c),
        and K a callable that returns them, called only when they are needed. `key`: what
        says the K's are the same as at the last call (default: the K objects themselves).
        On a matrix written in place, one sparse product per block of A: a matrix of A's
        stored entries by (term, cell) whose entries are the K's (built once per A and
        key: m*m entries of 12 bytes per cell and term, 432 bytes for a triangle's 6
        u-dofs), applied to the weights and added into the value array. That is one pass
        over the K's values in A's order, where `add` writes K * w, sums it per pair with
        a bincount into random bins and gathers the sums in A's order: 2.7x less time at
        437k cells per rank (docs/solvers.md). Once every matrix in use has its product,
        the entries' pairs and the matrices' orders are dropped (about what the products
        hold; rebuilt if another path needs them). Any other matrix: `add`."""
        ws = tuple(w) if isinstance(w, (tuple, list)) else (w,)
        plan = self._mat_order(A)
        if plan is None:
            Ks = self._terms(K)
            self.add(A, sum(Kt * (wt if self.symmetric else wt[:, None, None])
                            for Kt, wt in zip(Ks, ws)))
            return
        key = K if key is None else key
        if plan.weighted is None or plan.weighted[0] is not key:
            if plan.orders is None:      # dropped for an earlier product: decided again
                del self._mat_orders[A.handle]
                plan = self._mat_order(A)
            Ks = self._terms(K)
            plan.weighted = (key, *self._weighted_sum(plan, Ks))
            plan.orders = None          # the product replaces them (add re-plans)
            if all(o is not None and o.weighted is not None and m.handle == h
                   for h, (m, o) in self._mat_orders.items()):
                self.inv = None
            del Ks
            release_free_memory()       # the build's temporaries (capi)
        _, blocks, ghost = plan.weighted
        wv = PETSc.Vec().createWithArray(
            np.concatenate(ws).astype(float) if len(ws) > 1 else
            np.ascontiguousarray(ws[0], dtype=float), comm=PETSc.COMM_SELF)
        for handle, M in zip(plan.handles(A), blocks):
            if M is None:
                continue
            with seqaij_values(handle, M.getSize()[0]) as a:
                av = PETSc.Vec().createWithArray(a, comm=PETSc.COMM_SELF)
                M.multAdd(wv, av, av)
                av.destroy()
        if ghost is not None:
            indptr, cols, M = ghost
            A.setValuesLocalCSR(indptr, cols, _mult(M, wv), addv=ADD)
        wv.destroy()

    @staticmethod
    def _terms(K) -> tuple:
        K = K() if callable(K) else K
        return tuple(K) if isinstance(K, (tuple, list)) else (K,)

    def _weighted_sum(self, plan: "InPlace", Ks: tuple):
        """The per-block matrices of add_weighted (weighted_sum.products)."""
        if not self.symmetric:
            # a cell that repeats a kept dof puts two entries in one pair: one matrix entry
            # would keep only one of them (the upper layout refuses such cells already)
            d = np.sort(self._args[0], axis=1)
            if np.any((d[:, 1:] == d[:, :-1]) & (d[:, 1:] >= 0)):
                raise ValueError("ElementScatter.add_weighted: a cell repeats a dof")
            del d
        self._ensure_inv()
        per_cell = None if self.symmetric else self.entries_per_cell
        return products(self.inv, self.bins, self.ncells, per_cell, Ks, plan.orders,
                        plan.ghost, _CHUNK)

    @property
    def large(self) -> bool:
        """More than LARGE_CELLS cells: the memory-saving paths."""
        return self.ncells > LARGE_CELLS

    def add_blocks(self, A: PETSc.Mat, blocks) -> None:
        """Add element matrices given per block of cells: `blocks` yields (cells, K_b),
        cells a slice of the cells and K_b their matrices in this layout ((m(m+1)/2,
        len) or (len, m, m)). The blocks are summed into one array of the pattern's
        entries (np.add.at), so the whole K is never held: 168 bytes per cell less at the
        Jacobian's peak for the bulk, for about 25 % more time in the sum (LARGE_CELLS)."""
        def summed(nbins):
            out = np.zeros(nbins)
            for cells, Kb in blocks:
                np.add.at(out, self._inv_of(cells), np.ascontiguousarray(Kb).ravel())
            return out
        self._add_summed(A, summed)

    def _inv_of(self, cells: slice) -> np.ndarray:
        """The summed pair of each element entry of `cells`, in the layout's order."""
        self._ensure_inv()
        m = self.entries_per_cell
        if self.symmetric:
            return self.inv.reshape(m, -1)[:, cells].ravel()
        return self.inv.reshape(-1, m)[cells].ravel()

    def _summed_whole(self, K: np.ndarray, nbins: int) -> np.ndarray:
        self._ensure_inv()
        w = np.ascontiguousarray(K).reshape(self.shape)
        return np.bincount(self.inv, weights=w, minlength=nbins)

    def _csr_values(self, summed: np.ndarray) -> np.ndarray:
        return summed[:self.nnz] if self.src is None else summed[self.src]

    def _add_summed(self, A: PETSc.Mat, summed_of) -> None:
        """summed_of(nbins): the element entries summed per pair, `nbins` long."""
        if self.nnz == 0:
            return
        plan = self._mat_order(A)
        if plan is not None and plan.orders is None:    # dropped for a weighted product
            del self._mat_orders[A.handle]
            plan = self._mat_order(A)
        if plan is not None:
            # add straight into the matrix's value arrays, in their CSR order, instead of
            # setValuesLocalCSR (docs/bench/same_problem.md); the rows other ranks own go
            # through setValues, and A's assembly sends them
            summed = summed_of(self.bins + 1)
            for handle, order in zip(plan.handles(A), plan.orders):
                if len(order) == 0:
                    continue
                with seqaij_values(handle, len(order)) as a:
                    for s in range(0, len(order), _CHUNK):    # no nnz-long gathered copy
                        a[s:s + _CHUNK] += summed[order[s:s + _CHUNK]]
            if plan.ghost is not None:
                indptr, cols, src = plan.ghost
                A.setValuesLocalCSR(indptr, cols, summed[src], addv=ADD)
            return
        self._ensure_pattern()
        A.setValuesLocalCSR(self.indptr, self.cols, self._csr_values(summed_of(self.bins)),
                            addv=ADD)

    def _ensure_inv(self) -> None:
        """The entries' pairs, dropped while every matrix in use has its weighted
        product (add_weighted): rebuilt, with the local CSR, when another path needs them."""
        if self.inv is None:
            self._build(*self._args)

    def _ensure_pattern(self) -> None:
        """The local CSR pattern (indptr, cols, src), dropped while every matrix in use
        is written in place, and the entries' pairs (inv), dropped while every one has its
        weighted product: rebuilt when another path needs them."""
        if self.cols is None or self.inv is None:
            self._build(*self._args)

    def _mat_order(self, A: PETSc.Mat) -> "InPlace | None":
        """For an assembled AIJ matrix whose pattern holds every kept entry of this one
        (through A's local-to-global maps, which drop the entries they map to -1), where
        each summed pair goes in A's value arrays (InPlace). None for any other matrix:
        the general path. Decided once per matrix, and again if its pattern changed."""
        if A.getType() not in (PETSc.Mat.Type.SEQAIJ, PETSc.Mat.Type.MPIAIJ):
            return None
        known = self._mat_orders.get(A.handle)
        # the matrix it was decided for, kept alive here: a destroyed one has handle 0, so
        # a new matrix at the same address is decided afresh
        if known is not None and known[0].handle == A.handle and (
                known[1] is None or known[1].state == nonzero_state(A)):
            return known[1]
        if not A.assembled:
            return None       # not decided yet: its pattern is not final
        self._ensure_pattern()
        plan = self._plan_in(A)
        self._mat_orders[A.handle] = (A, plan)
        if all(o is not None and m.handle == h for h, (m, o) in self._mat_orders.items()):
            # the local CSR is not needed while only these matrices are assembled into:
            # the order replaces it (about the same memory for u, 0.17 KiB per cell)
            self.indptr = self.cols = self.src = None
        return plan

    def _plan_in(self, A: PETSc.Mat) -> "InPlace | None":
        rmap, cmap = (m.getIndices() for m in A.getLGMap())
        nloc = len(self.indptr) - 1
        if len(rmap) < nloc or len(cmap) < nloc:
            return None
        rmap, cmap = rmap[:nloc], cmap[:nloc]
        if not (_injective(rmap) and _injective(cmap)):
            return None       # a map that joins dofs: setValues sums what lands together
        nrow, ncol = A.getSize()
        if rmap.max(initial=-1) >= nrow or cmap.max(initial=-1) >= ncol:
            return None
        r0, r1 = A.getOwnershipRange()
        c0, c1 = A.getOwnershipRangeColumn()
        owned = (rmap >= r0) & (rmap < r1)
        local_row = np.full(r1 - r0, -1, dtype=np.int64)   # A's owned row -> local row
        local_row[rmap[owned] - r0] = np.flatnonzero(owned)
        if A.getType() == PETSc.Mat.Type.SEQAIJ:
            blocks = [(A.getRowIJ, ncol, lambda gc: gc)]
        else:
            # the diagonal block's columns are A's owned ones less c0; the off-diagonal
            # block's are numbered in the order of their global columns (garray)
            ad, ao, garray = mpiaij_blocks(A)

            def diagonal(gc):
                return np.where((gc >= c0) & (gc < c1), gc - c0, -1)

            def off_diagonal(gc):
                out = np.full(len(gc), -1, dtype=np.int64)
                there = (gc >= 0) & ((gc < c0) | (gc >= c1))
                pos = np.searchsorted(garray, gc[there])
                if np.any(pos >= len(garray)) or not np.array_equal(
                        garray[np.minimum(pos, len(garray) - 1)], gc[there]):
                    return None   # a column A cannot hold
                out[there] = pos
                return out
            blocks = [(lambda: seqaij_row_ij(ad), c1 - c0, diagonal),
                      (lambda: seqaij_row_ij(ao), len(garray), off_diagonal)]
        orders = []
        for row_ij, nbcol, block_col in blocks:
            ai, aj = row_ij()
            order = self._block_order(ai, aj, local_row, cmap, np.int64(nbcol), block_col)
            if order is None:
                return None
            orders.append(order)
            del ai, aj
        return InPlace(orders, self._ghost_rows((rmap >= 0) & ~owned), nonzero_state(A))

    def _block_order(self, ai, aj, local_row, cmap, ncol, block_col):
        """The summed pair of each stored entry of one SeqAIJ block (CSR ai, aj), whose
        row i is the local row local_row[i] (-1: none) and whose column of a global
        column gc is block_col(gc) (-1: another block's; None: no block holds it)."""
        nrow = len(ai) - 1
        # int32 on a large scatter (LARGE_CELLS), where the pairs fit
        small = self.large and self.bins < np.iinfo(np.int32).max
        order = np.full(len(aj), self.bins, dtype=np.int32 if small else np.intp)
        count = np.diff(self.indptr)
        # blocks of A's rows with the local entries that land there: the transient arrays
        # stay a few MiB at any size (a whole-matrix key array was 0.85 KiB per cell, the
        # first assembly's peak on an RVE; docs/rve.md)
        step = max(1, _CHUNK // max(1, int(np.diff(ai).max(initial=1))))
        for r0 in range(0, nrow, step):
            r1 = min(nrow, r0 + step)
            lr = local_row[r0:r1]
            has = np.flatnonzero(lr >= 0)
            rows, cnt = lr[has], count[lr[has]]
            first = np.cumsum(cnt) - cnt
            ent = np.arange(int(cnt.sum()), dtype=np.int64)
            ent += np.repeat(self.indptr[rows] - first, cnt)   # the local CSR entries
            key = np.repeat(has.astype(np.int64), cnt) * ncol
            bc = block_col(cmap[self.cols[ent]])
            if bc is None:
                return None
            ok = bc >= 0
            key = key[ok] + bc[ok]
            a0, a1 = int(ai[r0]), int(ai[r1])
            akey = np.repeat(np.arange(r1 - r0, dtype=np.int64), np.diff(ai[r0:r1 + 1]))
            akey *= ncol
            akey += aj[a0:a1]
            pos = np.searchsorted(akey, key)
            if np.any(pos >= len(akey)) or not np.array_equal(
                    akey[np.minimum(pos, len(akey) - 1)], key):
                return None   # an entry A cannot hold: setValues would fail on it too
            ent = ent[ok]
            order[a0 + pos] = ent if self.src is None else self.src[ent]
        return order

    def _ghost_rows(self, ghost: np.ndarray):
        """The local CSR (indptr, cols, summed pair) of the local rows in `ghost` (rows
        other ranks own), the others empty; None if there are none."""
        rows = np.flatnonzero(ghost)
        if len(rows) == 0:
            return None
        count = np.diff(self.indptr)
        cnt = np.where(ghost, count, 0)
        indptr = np.concatenate([[0], np.cumsum(cnt)]).astype(INT)
        c = count[rows]
        ent = np.arange(int(c.sum()), dtype=np.int64)
        ent += np.repeat(self.indptr[rows] - (np.cumsum(c) - c), c)
        return indptr, self.cols[ent].copy(), (ent if self.src is None else self.src[ent])


class InPlace:
    """Where one scatter's summed pairs go in one matrix's value arrays: for each SeqAIJ
    block of it (the matrix itself on one rank, its diagonal and off-diagonal blocks on
    several), the pair of each stored entry (a zero bin where none lands); the local CSR
    of the rows other ranks own (`ghost`, added through setValues), and the matrix's
    nonzero state when this was decided (a new pattern is decided afresh)."""

    def __init__(self, orders: list, ghost, state: int):
        self.orders = orders
        self.nblocks = len(orders)
        self.ghost = ghost
        self.state = state
        self.weighted = None    # (the K's, block matrices, ghost rows') of add_weighted

    def handles(self, A: PETSc.Mat) -> list:
        """The blocks' handles, looked up at every use (the MPIAIJ's own)."""
        return [A.handle] if self.nblocks == 1 else list(mpiaij_blocks(A)[:2])


def _mult(M: PETSc.Mat, x: PETSc.Vec) -> np.ndarray:
    y = M.createVecLeft()
    M.mult(x, y)
    return y.getArray()


def _injective(m: np.ndarray) -> bool:
    """No two entries of the map give the same (kept) global index."""
    k = m[m >= 0]
    return len(np.unique(k)) == len(k)


def _unique_inplace(a: np.ndarray) -> np.ndarray:
    """np.unique(a), sorting `a` itself (np.unique sorts a copy: one array less at the
    peak of ElementScatter's set-up)."""
    a.sort()
    if len(a) == 0:
        return a
    keep = np.empty(len(a), dtype=bool)
    keep[0] = True
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    return a[keep]
