"""summary.json's "memory": the ranks' peak resident sets, checked against the kernel's
own record (/proc/self/status) and against a known allocation."""
import mmap
import os

import numpy as np
import pytest
from mpi4py import MPI

from pfpetsc.problem.summary import memory_summary, peak_rss_mib, reset_peak_rss

pytestmark = pytest.mark.skipif(not os.path.exists("/proc/self/status"),
                                reason="needs Linux /proc/self/status")


def status_mib(field: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
    pytest.skip(f"no {field} in /proc/self/status")


def test_peak_rss_is_the_kernels_high_water_mark_and_sees_an_allocation():
    before = peak_rss_mib()
    assert abs(before - status_mib("VmHWM")) < 1.0
    # 256 MiB above the peak so far, in an anonymous mapping with every page touched: fresh
    # pages, whatever the allocator holds. (A numpy array of that size came partly from
    # freed heap memory that was still resident: in the whole suite the resident set grew
    # by 205 MiB of 256, with no page reclaimed or split, /proc/vmstat; 2026-12-17.)
    size = int(before - status_mib("VmRSS") + 256) * 2 ** 20
    block = mmap.mmap(-1, size)
    try:
        for i in range(0, size, 4096):
            block[i] = 1
        after = peak_rss_mib()
    finally:
        block.close()
    assert abs(after - status_mib("VmHWM")) < 1.0
    assert after >= before + 255.0, (before, after)


def test_reset_starts_the_peak_afresh():
    # an anonymous mapping is returned to the kernel on close (a freed numpy array may
    # stay in the allocator)
    block = mmap.mmap(-1, 128 * 2 ** 20)
    for i in range(0, len(block), 4096):
        block[i] = 1                              # touch every page
    high = peak_rss_mib()
    block.close()
    assert status_mib("VmRSS") < high - 100.0
    reset_peak_rss()
    now = peak_rss_mib()
    assert now < high - 100.0 and abs(now - status_mib("VmRSS")) < 4.0, (high, now)


@pytest.mark.mpi
def test_memory_summary_sums_the_ranks():
    comm = MPI.COMM_WORLD
    mesh = {"cells": {"matrix": 1000, "fiber": 24}, "cohesive_cells": 0}
    m = memory_summary(comm, mesh)
    mine = comm.allgather(status_mib("VmHWM"))
    assert abs(m["peak_rss_mib_max_rank"] - max(mine)) < 1.0 + 0.01 * max(mine)
    assert abs(m["peak_rss_mib_all_ranks"] - sum(mine)) < comm.size * (1.0 + 0.01 * max(mine))
    assert m["kib_per_cell"] == pytest.approx(m["peak_rss_mib_all_ranks"] * 1024 / 1024, rel=1e-3)
    assert memory_summary(comm, {"cells": 0})["kib_per_cell"] is None


def test_setup_memory_bench_reports_every_stage(tmp_path):
    """scripts/bench/setup_memory.py on a coarse cell (a subprocess: it wraps the set-up
    functions): one line per stage in set-up order, the first step's last, with numpy's
    traced memory."""
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    r = subprocess.run([sys.executable, os.path.join(root, "scripts", "bench", "setup_memory.py"),
                        "single-fiber", "mesh.h_fine=0.003", "--trace", "--peaks"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    # --peaks: the methods' rises after the stages, each with a number
    k = next(i for i, ln in enumerate(lines) if ln.startswith("high-water mark rises"))
    rises = [ln.split() for ln in lines[k + 1:]]
    assert all(len(x) == 2 and "." in x[0] and float(x[1]) >= 0.5 for x in rises)
    lines = lines[:k]
    stages = [ln.split()[2] for ln in lines]
    assert stages[0] == "start" and stages[-2] == "Simulation" and stages[-1] == "first"
    order = ["build.generate", "build.split_interfaces", "build.distribute",
             "displacement.make_spaces", "displacement.BulkOperator",
             "displacement.NewtonSolver", "simulation.DamageProblem"]
    assert [s for s in stages if s in order] == order
    assert all("RSS" in ln and "HWM" in ln and "numpy" in ln for ln in lines)
