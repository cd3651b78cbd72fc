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
    # 256 MiB above the peak so far, touched (np.ones writes every page)
    block = np.ones(int((before - status_mib("VmRSS") + 256) * 2 ** 17))
    after = peak_rss_mib()
    assert abs(after - status_mib("VmHWM")) < 1.0
    assert after >= before + 255.0, (before, after)
    del block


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
