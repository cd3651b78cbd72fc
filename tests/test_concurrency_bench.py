"""scripts/bench/concurrency.py (the solver's kernels, one process alone against two at
once) on a small SPD matrix: it runs, reports every kernel, and refuses bad input."""
import os
import re
import shutil
import subprocess
import sys

import pytest
from petsc4py import PETSc

from cli_helpers import ROOT, env

SCRIPT = os.path.join(ROOT, "scripts", "bench", "concurrency.py")


def laplacian(path: str, m: int = 60) -> None:
    """The 5-point Laplacian on an m x m grid plus the identity (SPD), written in PETSc's
    binary format."""
    n = m * m
    A = PETSc.Mat().createAIJ([n, n], nnz=5, comm=PETSc.COMM_SELF)
    for i in range(m):
        for j in range(m):
            r = i * m + j
            A[r, r] = 5.0
            for ii, jj in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)):
                if 0 <= ii < m and 0 <= jj < m:
                    A[r, ii * m + jj] = -1.0
    A.assemble()
    v = PETSc.Viewer().createBinary(path, "w", comm=PETSc.COMM_SELF)
    A.view(v)
    v.destroy()


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun")
def test_concurrency_reports_every_kernel_alone_and_in_pairs(tmp_path):
    path = str(tmp_path / "A.bin")
    laplacian(path)
    res = subprocess.run([sys.executable, SCRIPT, path, "--reps", "2"], env=env(),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "3600 rows, 17760 nonzeros" in res.stdout
    rows = re.findall(r"^\| (\w+) \| ([\d.e+-]+) \| ([\d.e+-]+) \| ([\d.]+) \|$", res.stdout,
                      re.M)
    from pfpetsc.solvers import schur_factor
    sweeps = ["sweeps"] if schur_factor.available() else []
    assert [r[0] for r in rows] == ["matmult", "matsolve"] + sweeps + ["factor", "axpy_20M"]
    for name, alone, both, ratio in rows:
        alone, both, ratio = float(alone), float(both), float(ratio)
        assert alone > 0 and both > 0, name
        assert ratio == pytest.approx(both / alone, rel=0.02, abs=0.01), name


@pytest.mark.parametrize("args,msg", [(["missing.bin"], "no such file"),
                                      (["A.bin", "--reps", "0"], "--reps 0")])
def test_concurrency_bad_input_is_one_message(tmp_path, args, msg):
    laplacian(str(tmp_path / "A.bin"), m=4)
    res = subprocess.run([sys.executable, SCRIPT] + args, cwd=tmp_path, env=env(),
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and msg in res.stderr and "Traceback" not in res.stderr
