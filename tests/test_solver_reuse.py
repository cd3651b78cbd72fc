"""Reused preconditioners and the CSR element scatter, against the plain paths."""
import numpy as np
import pytest
from petsc4py import PETSc

from pfpetsc.fem.scatter import ElementScatter, add_element_matrices
from pfpetsc.solvers.reuse import PreconditionerReuse, keep
from scenes import cell_problem, damage_hessian_paths, mesh_of, params


def _scene():
    return params(**{"mesh.h_fine": 0.002, "mesh.h_coarse": 0.01})


def problem_with_options(options: dict, comm=None):
    """(DisplacementProblem, mesh) built while the PETSc `options` are set (the solvers read
    them when built); the options database is left as it was."""
    db = PETSc.Options()
    had = {k: db.getString(k) if db.hasName(k) else None for k in options}
    for k, v in options.items():
        db[k] = v
    try:
        sc = _scene()
        lm = mesh_of(sc, comm)
        P = cell_problem(lm, sc, comm)
    finally:
        for k, v in had.items():
            db.delValue(k)
            if v is not None:
                db[k] = v
    return P, lm


def _smooth_damage(P, lm, amp, kx=60.0, ky=50.0):
    """A damage field given per vertex (ghost copies agree): 0 <= d <= amp."""
    m = P.D.vertex_mask
    xy = lm.coords
    dv = 0.5 * amp * (1.0 + np.sin(kx * xy[:, 0]) * np.cos(ky * xy[:, 1]))
    P.d[P.D.vdof[m, 0]] = dv[m]


def _rel_diff(a: PETSc.Vec, b: PETSc.Vec) -> float:
    w = a.copy()
    w.axpy(-1.0, b)
    return w.norm() / b.norm()


def _upper(K):
    """(n, m, m) symmetric element matrices -> (m(m+1)/2, n) upper triangles."""
    I, J = np.triu_indices(K.shape[1])
    return np.ascontiguousarray(K[:, I, J].T)


def _sym(rng, n, m):
    K = rng.normal(size=(n, m, m))
    return K + K.transpose(0, 2, 1)


@pytest.mark.mpi
def test_element_scatter_adds_the_same_matrix_as_per_element_insertion():
    sc = _scene()
    lm = mesh_of(sc)
    P = cell_problem(lm, sc)
    rng = np.random.default_rng(3)
    b = P.bulk
    K = _sym(rng, len(b.dofs), 6)
    full = ElementScatter(b.dofs, b.nloc)
    A1, A2, A3 = P.A.duplicate(), P.A.duplicate(), P.A.duplicate()
    for A, add in ((A1, lambda A: add_element_matrices(A, b.dofs, K)),
                   (A2, lambda A: full.add(A, K)),
                   (A3, lambda A: b.scatter.add(A, _upper(K)))):
        A.zeroEntries()
        add(A)
        A.assemble()
    ref = A1.norm()
    assert ref > 0
    for A in (A2, A3):
        A.axpy(-1.0, A1)
        assert A.norm() <= 1e-13 * ref


@pytest.mark.parametrize("block", [None, 7])
def test_bulk_element_matrices_are_area_bt_c_b(block, monkeypatch):
    """The written-out upper triangles against the batched matmul of the definition, in
    one block of cells and in blocks of 7 (the last one shorter)."""
    if block is not None:
        import pfpetsc.fem.assembly as asm
        monkeypatch.setattr(asm, "_CELL_BLOCK", block)
    sc = _scene()
    lm = mesh_of(sc)
    b = cell_problem(lm, sc).bulk
    n = len(b.area)
    rng = np.random.default_rng(5)
    C = _sym(rng, n, 3)
    B = np.zeros((n, 3, 6))
    B[:, 0, 0::2] = b.gx.T
    B[:, 1, 1::2] = b.gy.T
    B[:, 2, 0::2] = b.gy.T
    B[:, 2, 1::2] = b.gx.T
    ref = np.matmul(np.matmul(B.transpose(0, 2, 1), C), B) * b.area[:, None, None]
    got = b.element_matrices(C)
    assert block is None or n % block and n > 3 * block
    assert np.abs(got - _upper(ref)).max() <= 1e-12 * np.abs(ref).max()


def test_element_scatter_drops_negative_dofs_like_set_values_local():
    dofs = np.array([[0, 1, -1], [1, 2, 3], [-1, 4, 0], [3, 4, 2]], dtype=PETSc.IntType)
    K = _sym(np.random.default_rng(0), 4, 3)
    lgm = PETSc.LGMap().create(np.arange(5, dtype=PETSc.IntType), comm=PETSc.COMM_SELF)
    dense = []
    for add in (lambda A: add_element_matrices(A, dofs, K),
                lambda A: ElementScatter(dofs, 5).add(A, K),
                lambda A: ElementScatter(dofs, 5, symmetric=True).add(A, _upper(K))):
        A = PETSc.Mat().createAIJ([5, 5], nnz=5, comm=PETSc.COMM_SELF)
        A.setLGMap(lgm, lgm)
        add(A)
        A.assemble()
        dense.append(A.convert("dense").getDenseArray().copy())
    assert np.abs(dense[0]).sum() > 0
    assert np.allclose(dense[0], dense[1], rtol=0, atol=1e-14)
    assert np.allclose(dense[0], dense[2], rtol=0, atol=1e-14)
    # a pattern with no entries is a no-op
    ElementScatter(np.full((3, 3), -1), 5).add(A, np.ones((3, 3, 3)))
    ElementScatter(np.full((3, 3), -1), 5, symmetric=True).add(A, np.ones((6, 3)))
    # the upper-triangle layout cannot represent a cell that repeats a dof
    with pytest.raises(ValueError, match="repeats a dof"):
        ElementScatter(np.array([[3, 3, 2]]), 5, symmetric=True)


@pytest.mark.parametrize("symmetric", [False, True])
def test_element_scatter_adds_blocks_of_cells_like_the_whole_array(symmetric):
    """add_blocks, with the cells in uneven blocks, gives the matrix of add: through
    setValuesLocalCSR (not yet assembled), then in place; an empty block changes nothing."""
    rng = np.random.default_rng(7)
    n_cells, n = 11, 9
    dofs = np.array([rng.choice(n, 3, replace=False) for _ in range(n_cells)])
    dofs[2, 1] = dofs[6, 0] = -1                  # dropped entries on constrained dofs
    dofs = dofs.astype(PETSc.IntType)
    K = _sym(rng, n_cells, 3)
    Kl = _upper(K) if symmetric else K
    ref = _reference(dofs, K, n)
    sc = ElementScatter(dofs, n, symmetric=symmetric)
    cuts = [0, 4, 4, 5, 9, 11]

    def blocks():
        for a, b in zip(cuts[:-1], cuts[1:]):
            c = slice(a, b)
            yield c, (Kl[:, c] if symmetric else Kl[c])

    A = PETSc.Mat().createAIJ([n, n], nnz=n, comm=PETSc.COMM_SELF)
    lgm = PETSc.LGMap().create(np.arange(n, dtype=PETSc.IntType), comm=PETSc.COMM_SELF)
    A.setLGMap(lgm, lgm)
    sc.add_blocks(A, blocks())                    # not assembled: the general path
    A.assemble()
    assert A.handle not in sc._mat_orders
    assert np.abs(ref).sum() > 0
    assert np.allclose(_dense(A), ref, rtol=0, atol=1e-14)
    A.zeroEntries()
    sc.add_blocks(A, blocks())                    # assembled: in place
    A.assemble()
    assert sc._mat_order(A) is not None
    assert np.allclose(_dense(A), ref, rtol=0, atol=1e-14)


@pytest.mark.parametrize("symmetric", [False, True])
def test_weighted_sum_in_place_equals_per_element_insertion(symmetric):
    """add_weighted (sum_c w_c K_c through a sparse product per block of the matrix) gives
    the matrix of per-element insertion of w_c K_c, constrained dofs dropped; it adds
    (twice: twice the matrix), follows new weights, rebuilds for another K, drops the
    pairs and the order it replaces (and `add` on the same matrix still works), sums two
    terms (K_t, w_t) and takes them from a callable under a key. A matrix not written in
    place takes `add`; a non-symmetric layout with a cell that repeats a dof is refused
    (one matrix entry could not hold its two entries)."""
    rng = np.random.default_rng(11)
    n_cells, n = 13, 9
    dofs = np.array([rng.choice(n, 3, replace=False) for _ in range(n_cells)])
    dofs[2, 1] = dofs[6, 0] = -1
    dofs = dofs.astype(PETSc.IntType)
    K = _sym(rng, n_cells, 3)
    Kl = _upper(K) if symmetric else K
    sc = ElementScatter(dofs, n, symmetric=symmetric)
    A = _on_pattern(sc, n)
    sc.add(A, Kl)                                  # decides the in-place path
    A.assemble()
    assert sc._mat_order(A) is not None
    for w in (rng.uniform(0.1, 2.0, n_cells), rng.uniform(0.1, 2.0, n_cells)):
        ref = _reference(dofs, K * w[:, None, None], n)
        assert np.abs(ref).sum() > 0
        A.zeroEntries()
        sc.add_weighted(A, Kl, w)
        A.assemble()
        assert sc._mat_order(A).weighted is not None
        assert np.allclose(_dense(A), ref, rtol=0, atol=1e-13)
    sc.add_weighted(A, Kl, w)
    A.assemble()
    assert np.allclose(_dense(A), 2.0 * ref, rtol=0, atol=1e-13)
    K2 = 3.0 * Kl                                  # another array: built anew
    A.zeroEntries()
    sc.add_weighted(A, K2, w)
    A.assemble()
    assert sc._mat_order(A).weighted[0] is K2
    # the product replaced the entries' pairs and the matrix's order (memory); `add`
    # on the same matrix decides its order again, from rebuilt pairs
    assert sc.inv is None and sc._mat_order(A).orders is None
    sc.add(A, Kl)
    A.assemble()
    assert sc._mat_order(A).orders is not None and sc.inv is not None
    assert np.allclose(_dense(A), 3.0 * ref + _reference(dofs, K, n), rtol=0, atol=1e-12)
    # two terms: sum_t sum_c w_t[c] K_t,c, one product
    K3 = _sym(rng, n_cells, 3)
    w3 = rng.uniform(0.1, 2.0, n_cells)
    ref2 = ref + _reference(dofs, K3 * w3[:, None, None], n)
    A.zeroEntries()
    sc.add_weighted(A, (Kl, _upper(K3) if symmetric else K3), (w, w3))
    A.assemble()
    assert len(sc._mat_order(A).weighted[0]) == 2
    assert np.allclose(_dense(A), ref2, rtol=0, atol=1e-12)
    # the terms from a callable under a key: called once, for the product
    calls = []

    def terms():
        calls.append(1)
        return Kl, _upper(K3) if symmetric else K3
    for _ in range(2):
        A.zeroEntries()
        sc.add_weighted(A, terms, (w, w3), key="hessian")
        A.assemble()
        assert np.allclose(_dense(A), ref2, rtol=0, atol=1e-12)
    assert len(calls) == 1
    Z = PETSc.Mat().createAIJ([n, n], nnz=n, comm=PETSc.COMM_SELF)   # not assembled
    ident = PETSc.LGMap().create(np.arange(n, dtype=PETSc.IntType), comm=PETSc.COMM_SELF)
    Z.setLGMap(ident, ident)
    sc.add_weighted(Z, Kl, w)
    Z.assemble()
    assert np.allclose(_dense(Z), ref, rtol=0, atol=1e-13)
    Z.zeroEntries()
    sc.add_weighted(Z, (Kl, _upper(K3) if symmetric else K3), (w, w3))
    Z.assemble()
    assert np.allclose(_dense(Z), ref2, rtol=0, atol=1e-12)
    if not symmetric:
        rep = np.array([[0, 1, 0], [1, 2, 3]], dtype=PETSc.IntType)
        sr = ElementScatter(rep, 4)
        B = _on_pattern(sr, 4)
        with pytest.raises(ValueError, match="repeats a dof"):
            sr.add_weighted(B, np.ones((2, 3, 3)), np.ones(2))


@pytest.mark.parametrize("split", ["spectral", "hybrid"])
def test_bulk_jacobian_in_blocks_equals_the_whole_array_sum(split, monkeypatch):
    """Above LARGE_CELLS the bulk Jacobian is summed in blocks of cells: the same
    matrix (to round-off) as the whole-array sum, for a split with element matrices
    B^T C B and one with g K0 (above WEIGHTED_CELLS, where its sparse product is not
    used)."""
    import pfpetsc.fem.assembly as asm
    import pfpetsc.fem.scatter as scatter_mod
    sc = params(**{"mesh.h_fine": 0.002, "mesh.h_coarse": 0.01, "model.split": split})
    lm = mesh_of(sc)
    P = cell_problem(lm, sc)
    _smooth_damage(P, lm, 0.8)
    b = P.bulk
    assert b.split == split
    u = np.random.default_rng(2).normal(scale=1e-3, size=b.nloc)
    mats = []
    for limit, block in ((10 ** 9, None), (0, 5)):
        monkeypatch.setattr(scatter_mod, "LARGE_CELLS", limit)
        monkeypatch.setattr(scatter_mod, "WEIGHTED_CELLS", 0)   # not the g K0 product
        if block is not None:
            monkeypatch.setattr(asm, "_CELL_BLOCK", block)
        b._last = None
        A = P.A.duplicate()
        A.zeroEntries()
        b.add_jacobian(A, u, P.d)
        A.assemble()
        mats.append(A)
    ref = mats[0].norm()
    assert ref > 0 and len(b.area) > 10 * 5
    mats[1].axpy(-1.0, mats[0])
    assert mats[1].norm() <= 1e-13 * ref


def _reference(dofs, K, n):
    A = PETSc.Mat().createAIJ([n, n], nnz=n, comm=PETSc.COMM_SELF)
    lgm = PETSc.LGMap().create(np.arange(n, dtype=PETSc.IntType), comm=PETSc.COMM_SELF)
    A.setLGMap(lgm, lgm)
    add_element_matrices(A, dofs, K)
    A.assemble()
    return _dense(A)


def _dense(A):
    """A's entries as a numpy array (Mat.convert without `out` converts A itself)."""
    return A.copy().convert("dense").getDenseArray().copy()


def _on_pattern(sc, n, perm=None):
    """An assembled SeqAIJ matrix on the scatter's own CSR pattern (zeros), local =
    global numbering, or a local-to-global map `perm`."""
    A = PETSc.Mat().createAIJ([n, n], csr=(sc.indptr, sc.cols, np.zeros(sc.nnz)),
                              comm=PETSc.COMM_SELF)
    idx = np.arange(n, dtype=PETSc.IntType) if perm is None else perm.astype(PETSc.IntType)
    lgm = PETSc.LGMap().create(idx, comm=PETSc.COMM_SELF)
    A.setLGMap(lgm, lgm)
    A.assemble()
    return A


@pytest.mark.parametrize("chunk", [None, 1])
@pytest.mark.parametrize("symmetric", [False, True])
def test_element_scatter_adds_in_place_on_its_own_pattern(symmetric, chunk, monkeypatch):
    """On one rank, into a matrix with exactly its CSR pattern, the scatter adds into the
    matrix's value array: the same matrix as per-element insertion, and a factor of the
    matrix is rebuilt after the change (the restored array marks it changed). Through a
    map that permutes and drops dofs, into a larger pattern, too. With chunk=1 the order
    is found one matrix row at a time and added one entry at a time."""
    if chunk is not None:            # and the large-scatter paths (int32 order)
        import pfpetsc.fem.scatter as scatter_mod
        monkeypatch.setattr(scatter_mod, "_CHUNK", chunk)
        monkeypatch.setattr(scatter_mod, "LARGE_CELLS", 0)
    dofs = np.array([[0, 1, -1], [1, 2, 3], [-1, 4, 0], [3, 4, 2]], dtype=PETSc.IntType)
    K = _sym(np.random.default_rng(1), 4, 3)
    Kl = _upper(K) if symmetric else K
    ref = _reference(dofs, K, 5)
    sc = ElementScatter(dofs, 5, symmetric=symmetric)
    A = _on_pattern(sc, 5)
    sc.add(A, Kl)
    A.assemble()
    assert sc._mat_order(A) is not None
    # int32 (4 bytes per matrix entry) on a large scatter only
    assert sc._mat_order(A).orders[0].dtype == (np.int32 if chunk == 1 else np.intp)
    assert sc.cols is None               # the order replaced the local CSR
    assert np.allclose(_dense(A), ref, rtol=0, atol=1e-14)
    sc.add(A, Kl)                        # ADD_VALUES: twice the matrix
    A.assemble()
    assert np.allclose(_dense(A), 2.0 * ref, rtol=0, atol=1e-14)
    # a factor built before the in-place change is rebuilt by the next solve
    A.shift(10.0)
    ksp = PETSc.KSP().create(comm=PETSc.COMM_SELF)
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    b, x = A.createVecs()
    b.set(1.0)
    ksp.solve(b, x)
    A.zeroEntries()
    sc.add(A, Kl)
    A.assemble()
    A.shift(10.0)
    ksp.solve(b, x)
    r = b.duplicate()
    A.mult(x, r)
    r.axpy(-1.0, b)
    assert r.norm() <= 1e-12 * b.norm()
    # another matrix, not yet assembled: the local CSR comes back, the same matrix
    Z = PETSc.Mat().createAIJ([5, 5], nnz=5, comm=PETSc.COMM_SELF)
    ident = PETSc.LGMap().create(np.arange(5, dtype=PETSc.IntType), comm=PETSc.COMM_SELF)
    Z.setLGMap(ident, ident)
    sc.add(Z, Kl)
    Z.assemble()
    assert sc.cols is not None
    assert np.allclose(_dense(Z), ref, rtol=0, atol=1e-14)
    # a map that permutes the dofs and drops one (-1, a constrained dof), into a matrix
    # with an entry the pattern lacks: in place too, through the matrix's order
    perm = np.array([1, 0, -1, 3, 4])
    sc2 = ElementScatter(dofs, 5, symmetric=symmetric)
    B = PETSc.Mat().createAIJ([5, 5], nnz=5, comm=PETSc.COMM_SELF)
    lgm = PETSc.LGMap().create(perm.astype(PETSc.IntType), comm=PETSc.COMM_SELF)
    B.setLGMap(lgm, lgm)
    B.setValue(2, 2, 7.0, addv=PETSc.InsertMode.ADD_VALUES)   # no local entry maps there
    sc2.add(B, Kl)                       # not assembled yet: the general path
    B.assemble()
    assert B.handle not in sc2._mat_orders
    B.zeroEntries()
    sc2.add(B, Kl)
    B.assemble()
    assert sc2._mat_order(B) is not None
    T = np.zeros((5, 5))                 # global = perm[local], local 2 dropped
    for loc, glob in enumerate(perm):
        if glob >= 0:
            T[glob, loc] = 1.0
    extra = np.zeros((5, 5))
    extra[2, 2] = 7.0
    assert np.allclose(_dense(B), T @ ref @ T.T, rtol=0, atol=1e-14)  # zeroed: no 7
    B.setValue(2, 2, 7.0, addv=PETSc.InsertMode.ADD_VALUES)
    B.assemble()
    sc2.add(B, Kl)                       # adds, and keeps what others added
    B.assemble()
    assert np.allclose(_dense(B), 2.0 * T @ ref @ T.T + extra, rtol=0, atol=1e-14)
    # a matrix that cannot hold an entry of the pattern: the general path decides
    C = PETSc.Mat().createAIJ([5, 5], csr=(np.arange(6, dtype=PETSc.IntType),
                                           np.arange(5, dtype=PETSc.IntType), np.zeros(5)),
                              comm=PETSc.COMM_SELF)
    C.setLGMap(lgm, lgm)
    C.assemble()
    assert sc2._mat_order(C) is None
    # a map that joins two local dofs into one global: the general path, which sums them
    join = np.array([0, 1, 2, 3, 3])
    sc3 = ElementScatter(dofs, 5, symmetric=symmetric)
    E = PETSc.Mat().createAIJ([4, 4], nnz=4, comm=PETSc.COMM_SELF)
    lgj = PETSc.LGMap().create(join.astype(PETSc.IntType), comm=PETSc.COMM_SELF)
    E.setLGMap(lgj, lgj)
    sc3.add(E, Kl)
    E.assemble()
    E.zeroEntries()
    sc3.add(E, Kl)
    E.assemble()
    assert sc3._mat_order(E) is None
    J = np.zeros((4, 5))
    J[join, np.arange(5)] = 1.0
    assert np.allclose(_dense(E), J @ ref @ J.T, rtol=0, atol=1e-14)


def test_reuse_policy_rebuilds_when_krylov_slows_down():
    A = PETSc.Mat().createAIJ([4, 4], nnz=1, comm=PETSc.COMM_SELF)
    for i in range(4):
        A.setValue(i, i, 1.0 + i)
    A.assemble()
    opts = PETSc.Options()
    opts["tst_ksp_type"] = "cg"
    opts["tst_pc_rebuild_its"] = 3
    try:
        pc = PreconditionerReuse(A, "tst_")
    finally:
        opts.delValue("-tst_ksp_type")
        opts.delValue("-tst_pc_rebuild_its")
    assert pc.enabled and pc.P is A          # no copy: PETSc keeps the preconditioner
    assert pc.update(A, 0)                  # nothing built yet
    assert not pc.update(A, 2)              # 2 iterations on the fresh one: the base
    assert not pc.update(A, 5)              # base + 3 is still fine
    assert pc.update(A, 6)                  # base + 4: rebuild
    assert not pc.update(A, 1)              # new base 1
    pc.invalidate()
    assert pc.update(A, 1)
    pc.always = True
    assert pc.update(A, 1) and pc.update(A, 1)
    assert (pc.builds, pc.updates) == (5, 8)
    # preonly (or a negative threshold) disables reuse: P is A itself
    opts["tst2_ksp_type"] = "preonly"
    try:
        assert PreconditionerReuse(A, "tst2_").P is A
    finally:
        opts.delValue("-tst2_ksp_type")


def test_kept_preconditioner_is_the_one_built_before_the_operator_changed():
    """`keep`: a factor built from A, then A changed in place: kept, CG needs several
    iterations on the old factor; rebuilt, one."""
    n = 30
    A = PETSc.Mat().createAIJ([n, n], nnz=3, comm=PETSc.COMM_SELF)
    for i in range(n):
        A.setValue(i, i, 4.0)
        if i:
            A.setValue(i, i - 1, -1.0)
            A.setValue(i - 1, i, -1.0)
    A.assemble()
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setType("cg")
    ksp.getPC().setType("cholesky")
    ksp.setTolerances(rtol=1e-12)
    ksp.setOperators(A, A)
    b, x = A.createVecs()
    b.set(1.0)

    def its():
        x.zeroEntries()
        ksp.solve(b, x)
        assert ksp.getConvergedReason() > 0
        return ksp.getIterationNumber()

    assert its() == 1
    A.shift(3.0)                       # in place, as an assembly does
    keep(ksp.getPC(), rebuild=False)
    assert its() > 1                   # on the factor of the old A
    keep(ksp.getPC(), rebuild=True)
    assert its() == 1


def _solve_sequence(P, lm, always: bool):
    """Staggered-like sequence: load steps, damage changed between the u-solves."""
    P.solver.pc.always = always
    P.x.zeroEntries()
    out = []
    for k, (load, amp) in enumerate([(1e-3, 0.0), (1e-3, 0.2), (2e-3, 0.3), (2e-3, 0.6),
                                     (3e-3, 0.9)]):
        _smooth_damage(P, lm, amp, kx=60.0 + 5 * k)
        P.set_load(load)
        P.solver.solve(P.x)
        out.append(P.x.copy())
    P.solver.pc.always = False
    P.solver.pc.invalidate()
    return out


@pytest.mark.mpi
def test_reused_factor_gives_the_plain_newton_solutions():
    sc = _scene()
    lm = mesh_of(sc)
    P = cell_problem(lm, sc)
    s = P.solver
    b0, u0 = s.pc.builds, s.pc.updates
    reused = _solve_sequence(P, lm, always=False)
    builds, updates = s.pc.builds - b0, s.pc.updates - u0
    assert builds < updates                  # it did reuse
    plain = _solve_sequence(P, lm, always=True)
    for a, b in zip(reused, plain):
        assert _rel_diff(a, b) < 1e-8


@pytest.mark.mpi
def test_failure_on_a_stale_factor_is_retried_with_fresh_ones():
    """CG limited to 2 iterations: enough on a fresh factor, not on an old one after the
    damage changed a lot; the solve must still succeed (retried fresh) and agree."""
    P, lm = problem_with_options({"u_ksp_max_it": 2})
    s = P.solver
    P.set_load(2e-3)
    s.solve(P.x)                              # fresh factor
    _smooth_damage(P, lm, 0.95)
    r0 = s.stats["retries"]
    s.solve(P.x)                              # stale factor: CG needs more than 2
    assert s.stats["retries"] == r0 + 1
    x_retry = P.x.copy()
    s.pc.always = True
    P.x.zeroEntries()
    s.solve(P.x)
    assert _rel_diff(x_retry, P.x) < 1e-8


@pytest.mark.mpi
@pytest.mark.parametrize("ksp_type", ["cg", "preonly"])
def test_tangent_solve_after_a_damage_change_solves_the_current_jacobian(ksp_type):
    """tangent_solve keeps the last Newton step's preconditioner for CG and rebuilds it
    for preonly (no Krylov method to make up for an old factor): either way y solves the
    Jacobian at the new damage."""
    P, lm = problem_with_options({"u_ksp_type": ksp_type})
    s = P.solver
    P.set_load(2e-3)
    s.solve(P.x)                              # a factor of the undamaged Jacobian
    _smooth_damage(P, lm, 0.9)
    b, y = P.x.duplicate(), P.x.duplicate()
    b.setArray(np.linspace(1.0, 2.0, b.getLocalSize()))
    builds = s.pc.builds
    s.tangent_solve(P.x, b, y)
    J = P.A.duplicate()
    P.jacobian(P.x, J)
    r = b.duplicate()
    J.mult(y, r)
    r.axpy(-1.0, b)
    # CG stops at the tangent's own tolerance (true residual); preonly is a direct solve
    tol = s.tangent_rtol if ksp_type == "cg" else 1e-10
    assert r.norm() <= tol * b.norm()
    assert s.pc.builds == builds              # decided by PETSc's flag, not a rebuild count


def test_snes_preconditioner_lag_keeps_or_rebuilds():
    """capi.snes_set_lag_preconditioner from the Jacobian callback: -1 keeps the factor of
    the first Jacobian (CG then needs several iterations per Newton step), -2 rebuilds it
    at every one (1 iteration each)."""
    from pfpetsc.capi import snes_set_lag_preconditioner
    n = 30
    A = PETSc.Mat().createAIJ([n, n], nnz=3, comm=PETSc.COMM_SELF)
    A.setUp()

    def residual(snes, x, f):
        u = x.getArray(readonly=True)
        r = 4.0 * u + u ** 3 - 1.0
        r[1:] -= u[:-1]
        r[:-1] -= u[1:]
        f.setArray(r)

    lag = {"value": -2}

    def jacobian(snes, x, J, P):
        u = x.getArray(readonly=True)
        J.zeroEntries()
        for i in range(n):
            J.setValue(i, i, 4.0 + 3.0 * u[i] ** 2)
            if i:
                J.setValue(i, i - 1, -1.0)
                J.setValue(i - 1, i, -1.0)
        J.assemble()
        snes_set_lag_preconditioner(snes, lag["value"])

    snes = PETSc.SNES().create(PETSc.COMM_SELF)
    snes.setFunction(residual, A.createVecLeft())
    snes.setJacobian(jacobian, A, A)
    snes.getKSP().setType("cg")
    snes.getKSP().getPC().setType("cholesky")
    snes.getKSP().setTolerances(rtol=1e-12)
    snes.setTolerances(rtol=1e-12, atol=1e-14)
    counts = {}
    for value in (-2, -1, -2):
        lag["value"] = value
        x = A.createVecRight()
        x.zeroEntries()
        snes.solve(None, x)
        assert snes.getConvergedReason() > 0
        counts.setdefault(value, []).append(
            (snes.getIterationNumber(), snes.getLinearSolveIterations()))
    newton, linear = counts[-2][0]
    assert linear == newton and counts[-2][1] == counts[-2][0]
    newton, linear = counts[-1][0]
    assert linear > 2 * newton


def test_damage_default_options_pick_the_factor_only_where_it_pays():
    from pfpetsc.solvers.bounded import DAMAGE_DIRECT_MIN, damage_default_options
    assert damage_default_options(DAMAGE_DIRECT_MIN - 1, 1)["pc_type"] == "jacobi"
    for n in (1, 2):     # CHOLMOD's factor with pfpetsc's sweeps (and interface, on 2)
        big = damage_default_options(DAMAGE_DIRECT_MIN, n)
        assert (big["pc_type"], big["pc_python_type"]) == (
            "python", "pfpetsc.solvers.schur_factor.SchurFactor")
    assert damage_default_options(DAMAGE_DIRECT_MIN - 1, 2)["pc_type"] == "jacobi"
    assert damage_default_options(10 * DAMAGE_DIRECT_MIN, 3)["pc_type"] == "jacobi"


@pytest.mark.mpi
def test_damage_solve_on_a_reused_factor_matches_jacobi():
    """The AT2 history solve with CG on a reused CHOLMOD factor (large meshes: on 1 rank, or
    the whole factor on rank 0 of 2, as the defaults) against CG + Jacobi, over history fields that change a
    lot between solves."""
    from pfpetsc.problem.damage import DamageProblem
    from pfpetsc.solvers.bounded import LinearDamageSolver
    comm = PETSc.COMM_WORLD
    sc = _scene()
    lm = mesh_of(sc, comm)
    D = DamageProblem(cell_problem(lm, sc, comm), sc)
    opts = PETSc.Options()
    new = {"dfac_ksp_type": "cg", "dfac_ksp_rtol": 1e-10, "dfac_ksp_norm_type": "unpreconditioned"}
    if comm.getSize() == 1:
        new.update({"dfac_pc_type": "cholesky", "dfac_pc_factor_mat_solver_type": "cholmod"})
    else:
        from pfpetsc.solvers.newton import factor_options
        new.update({"dfac_" + k: v for k, v in factor_options(comm.getSize()).items()})
    for k, v in new.items():
        opts[k] = v
    try:
        fac = LinearDamageSolver(comm, D.A, prefix="dfac_")
    finally:
        for k in new:
            opts.delValue("-" + k)
    assert fac.pc.enabled and fac.ksp.getPC().getType() == new["dfac_pc_type"]
    rng = np.random.default_rng(7)
    x_jac, x_fac = D.x.duplicate(), D.x.duplicate()
    x_jac.zeroEntries()
    x_fac.zeroEntries()
    psi = np.zeros(len(D.cells))
    for k in range(5):
        psi = psi + rng.random(len(psi)) * 10.0 ** (k - 3)   # grows, by orders of magnitude
        D.A.zeroEntries()
        D.op.add_hessian(D.A, psi)
        D.A.assemble()
        D._work.setArray(D.op.rhs_history(psi))
        D.b.zeroEntries()
        D.D.dm.localToGlobal(D._work, D.b, addv=PETSc.InsertMode.ADD_VALUES)
        D.solver.solve(D.b, x_jac)
        fac.solve(D.b, x_fac)
        assert x_jac.norm() > 0
        assert _rel_diff(x_fac, x_jac) < 1e-8
    assert fac.pc.builds < fac.pc.updates   # it did reuse the factor


def test_displacement_default_solver_per_size_and_rank_count():
    from pfpetsc.solvers.newton import FACTOR_MAX_RANKS, default_options, direct_limit
    # each rank's block factored, the interface through its Schur complement (on one rank
    # the whole factor with pfpetsc's own triangular sweeps)
    for n in (1, FACTOR_MAX_RANKS):
        opts = default_options(1000, 1e-9, n)
        assert (opts["pc_type"], opts["pc_python_type"]) == (
            "python", "pfpetsc.solvers.schur_factor.SchurFactor")
    many = default_options(1000, 1e-9, FACTOR_MAX_RANKS + 1)
    assert (many["pc_type"], many["pc_factor_mat_solver_type"]) == ("cholesky", "mumps")
    for n in (1, 2, 8):
        assert default_options(direct_limit(n) + 1, 1e-9, n)["pc_type"] == "gamg"
        assert default_options(direct_limit(n), 1e-9, n)["pc_type"] != "gamg"
        assert default_options(1000, 1e-9, n)["ksp_norm_type"] == "unpreconditioned"
    # the energy line search picks the step and `basic` takes it; bt without it
    assert default_options(1000, 1e-9, 1)["snes_linesearch_type"] == "basic"
    assert default_options(1000, 1e-9, 1, energy_linesearch=False)["snes_linesearch_type"] == "bt"


def test_two_ranks_fall_back_to_the_factor_on_rank_0_without_the_native_library(monkeypatch):
    """Without libpfschur.so (no compiler at set-up) 1 rank takes PETSc's CHOLMOD factor, 2
    ranks the whole CHOLMOD factor on rank 0, and the library's absence is an error that
    says how to build it."""
    from pfpetsc.solvers import schur_factor
    from pfpetsc.solvers.newton import factor_options
    assert schur_factor.available()          # scripts/setup.sh built it here
    monkeypatch.setattr(schur_factor, "LIBRARY", "/nonexistent/libpfschur.so")
    schur_factor._lib.cache_clear()
    try:
        assert not schur_factor.available()
        with pytest.raises(schur_factor.NativeMissing, match="make setup"):
            schur_factor._lib()
        one = factor_options(1)
        assert (one["pc_type"], one["pc_factor_mat_solver_type"]) == ("cholesky", "cholmod")
        two = factor_options(2)
        assert (two["pc_type"], two["pc_telescope_reduction_factor"], two["telescope_pc_type"],
                two["telescope_pc_factor_mat_solver_type"]) == (
                    "telescope", 2, "cholesky", "cholmod")
    finally:
        monkeypatch.undo()
        schur_factor._lib.cache_clear()
    assert schur_factor.available()


def test_direct_limit_is_what_fits_in_the_memory_share_never_below_one_million():
    from pfpetsc.solvers.newton import (DIRECT_KIB_RUN, DIRECT_LIMIT,
                                        DIRECT_MEMORY_SHARE, default_options, direct_limit,
                                        physical_memory)
    from pfpetsc.solvers.own_options import check
    gib = 2 ** 30
    share = DIRECT_MEMORY_SHARE * 64 * gib / 1024                 # KiB on a 64 GiB node
    assert direct_limit(1, 64 * gib) == int(share / DIRECT_KIB_RUN)      # one factor set
    # on 2 ranks rank 0 holds the one factor set: the job needs no more than on 1 rank
    assert direct_limit(2, 64 * gib) == direct_limit(1, 64 * gib)
    # the measured job of 2.62M u-dofs on one factor set (11.8 GiB) gets the factor on
    # 23.5 GiB, the memory of the machine it was measured on
    assert direct_limit(1, int(23.5 * gib)) > 2_620_000
    assert direct_limit(1, 4 * gib) == DIRECT_LIMIT               # a small node: 1M
    assert direct_limit(1, 0) == DIRECT_LIMIT                     # memory unknown
    assert direct_limit(3, 10 ** 6 * gib) == DIRECT_LIMIT         # MUMPS: not measured
    assert physical_memory() > gib
    n = 2_000_000
    assert default_options(n, 1e-9, 1, limit=direct_limit(1, 64 * gib))["pc_type"] == "python"
    assert default_options(n, 1e-9, 1, limit=direct_limit(1, 4 * gib))["pc_type"] == "gamg"
    assert check(["-u_direct_limit", "2e6"]) == ["-u_direct_limit '2e6': expected an integer >= 0"]
    assert check(["-u_direct_limit", "-5"]) == ["-u_direct_limit '-5': expected an integer >= 0"]
    assert check(["-u_direct_limit", "0"]) == []


def test_direct_limit_option_picks_the_u_preconditioner():
    """-u_direct_limit 0: AMG even on a small problem; a large limit: the factor; the d_
    spelling is no option of the damage solver (reported unused by the run, not read)."""
    from pfpetsc.solvers.own_options import own_names
    P, _ = problem_with_options({"u_direct_limit": "0"})
    assert P.solver.snes.getKSP().getPC().getType() == "gamg"
    P, _ = problem_with_options({"u_direct_limit": "100000000"})
    assert P.solver.snes.getKSP().getPC().getType() in ("cholesky", "python")
    assert "u_direct_limit" in own_names() and "d_direct_limit" not in own_names()


def test_kept_stress_and_tangent_follow_in_place_changes_of_u_and_d():
    """The bulk operator keeps the last (sigma, C); the arrays it is given are views
    that the caller changes in place, so a change of either must be seen."""
    sc = _scene()
    lm = mesh_of(sc, PETSc.COMM_SELF)
    P = cell_problem(lm, sc, PETSc.COMM_SELF)
    from pfpetsc.problem.damage import DamageProblem
    DamageProblem(P, sc)                       # gives P its damage array
    b = P.bulk
    P.set_load(2e-3)
    P.solver.solve(P.x)
    P._to_local(P.x)

    def fresh():
        keep, b._last = b._last, None
        try:
            return b.residual(P.u, P.d)
        finally:
            b._last = keep

    r0 = b.residual(P.u, P.d)
    assert np.array_equal(b.residual(P.u, P.d), r0)          # kept: same point
    _smooth_damage(P, lm, 0.5)                                 # d changed in place
    r1 = b.residual(P.u, P.d)
    assert not np.allclose(r1, r0) and np.array_equal(r1, fresh())
    P.u *= 1.1                                                 # u changed in place
    r2 = b.residual(P.u, P.d)
    assert not np.allclose(r2, r1) and np.array_equal(r2, fresh())


def test_a_step_below_snes_stol_with_a_large_residual_is_a_failure():
    """snes_stol so large that the first Newton step counts as 'too short': SNES says
    CONVERGED_SNORM_RELATIVE after one iteration, the residual is still far from the
    tolerances, and the solver must report that as a failure, not as a solution."""
    from pfpetsc.solvers.petsc_opts import SolverError
    P, lm = problem_with_options({"u_snes_stol": 1e3}, PETSc.COMM_SELF)
    _smooth_damage(P, lm, 0.999)
    P.set_load(2e-2)
    P.x.zeroEntries()   # far from the solution: one Newton step does not reach atol
    with pytest.raises(SolverError, match="STALLED"):
        P.solver.solve(P.x)
    assert P.solver.snes.getConvergedReason() == PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE


def test_element_scatter_builds_within_a_kib_per_cell():
    """The pattern of a structured 2-component P1 mesh (80k triangles), upper layout: the
    set-up's peak of numpy memory stays below 1 KiB per cell (measured 0.6; the
    whole-array version it replaced peaked at 2.1, the top of an RVE's set-up), and the
    pattern is that of the mesh's vertex graph: 2 x 2 blocks on the diagonal and on each
    edge."""
    import tracemalloc
    nx = 201
    v = np.arange(nx * nx).reshape(nx, nx)
    a, b, c, d = v[:-1, :-1].ravel(), v[:-1, 1:].ravel(), v[1:, :-1].ravel(), v[1:, 1:].ravel()
    tri = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    dofs = np.stack([2 * tri, 2 * tri + 1], 2).reshape(len(tri), 6).astype(PETSc.IntType)
    tracemalloc.start()
    try:
        sc = ElementScatter(dofs, 2 * nx * nx, symmetric=True)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= 1024 * len(tri)
    edges = 3 * (nx - 1) ** 2 + 2 * (nx - 1)         # horizontal, vertical, diagonal
    assert sc.nnz == 4 * (nx * nx + 2 * edges)
    assert np.all(np.diff(sc.indptr) > 0)
    for r in (0, 2 * nx * nx // 2 + 1, 2 * nx * nx - 1):   # sorted, unique columns
        cols = sc.cols[sc.indptr[r]:sc.indptr[r + 1]]
        assert np.all(np.diff(cols) > 0) and r in cols


def _mpi_sum(value) -> int:
    from mpi4py import MPI
    return MPI.COMM_WORLD.allreduce(int(value))


@pytest.mark.mpi
@pytest.mark.parametrize("split", ["spectral", "hybrid"])
def test_jacobians_in_place_on_every_rank_equal_the_general_path(split):
    """On any number of ranks the u-Jacobian of a cell with cohesive cells and the damage
    Hessian are added in place (on several ranks into the MPIAIJ's diagonal and
    off-diagonal blocks, the rows other ranks own through setValues) and equal the
    matrices of setValuesLocalCSR; adding twice gives twice the matrix (ADD kept)."""
    from pfpetsc.problem.simulation import Simulation
    sim = Simulation(params(**{"mesh.h_fine": 0.002, "mesh.h_coarse": 0.01,
                               "model.split": split, "output.fields": False}))
    P, lm = sim.disp, sim.disp.lm
    _smooth_damage(P, lm, 0.8)
    x = P.A.createVecRight()
    rng = np.random.default_rng(3 + PETSc.COMM_WORLD.getRank())
    x.setArray(rng.normal(scale=1e-4, size=x.getLocalSize()))
    for _ in range(2):                   # the first assembly decides, the second writes
        P.jacobian(x, P.A)
    sc = P.bulk.scatter
    plan = sc._mat_order(P.A)
    assert plan is not None and sc.cols is None
    # the g K0 split through the sparse product per block (add_weighted)
    assert (plan.weighted is not None) == (split == "hybrid")
    nranks = PETSc.COMM_WORLD.getSize()
    assert plan.nblocks == (1 if nranks == 1 else 2)
    if nranks > 1:                       # rows owned elsewhere exist and are sent
        assert _mpi_sum(plan.ghost is not None) > 0
    general = P.A.duplicate()
    general.zeroEntries()
    sc._mat_orders[general.handle] = (general, None)     # the setValues path
    P.jacobian(x, general)
    ref = general.norm()
    assert ref > 0
    general.axpy(-1.0, P.A)
    assert general.norm() <= 1e-13 * ref
    twice = P.A.duplicate(copy=True)
    P.bulk.add_jacobian(twice, P.u, P.d)                 # in place, on top of J
    P.coh.add_jacobian(twice, P.u, P.d, P.broken, P.closed)
    twice.assemble()
    twice.axpy(-2.0, P.A)
    assert sc._mat_order(twice) is not None
    assert twice.norm() <= 1e-13 * ref
    D = sim.dmg
    _, general = damage_hessian_paths(D, rng)
    assert D.op.scatter._mat_order(D.A).weighted is not None   # its two fixed terms
    ref = general.norm()
    assert ref > 0
    general.axpy(-1.0, D.A)
    assert general.norm() <= 1e-13 * ref
