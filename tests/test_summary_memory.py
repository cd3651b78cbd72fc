"""summary.json's "memory": the ranks' peak resident sets, checked against the kernel's
own record (/proc/self/status VmHWM) and against a known allocation."""
import numpy as np
import pytest
from mpi4py import MPI

from pfpetsc.problem.summary import memory_summary, peak_rss_mib


def vm_hwm_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    pytest.skip("no VmHWM in /proc/self/status")


def test_peak_rss_is_the_kernels_high_water_mark_and_sees_an_allocation():
    before = peak_rss_mib()
    assert abs(before - vm_hwm_mib()) < 1.0
    # 256 MiB more than the peak so far, touched (np.ones writes every page)
    block = np.ones(int((256 + before) * 2 ** 17))
    after = peak_rss_mib()
    assert abs(after - vm_hwm_mib()) < 1.0
    assert after >= before + 255.0, (before, after)
    del block


@pytest.mark.mpi
def test_memory_summary_sums_the_ranks():
    comm = MPI.COMM_WORLD
    mesh = {"cells": {"matrix": 1000, "fiber": 24}, "cohesive_cells": 0}
    m = memory_summary(comm, mesh)
    mine = comm.allgather(vm_hwm_mib())
    assert abs(m["peak_rss_mib_max_rank"] - max(mine)) < 1.0 + 0.01 * max(mine)
    assert abs(m["peak_rss_mib_all_ranks"] - sum(mine)) < comm.size * (1.0 + 0.01 * max(mine))
    assert m["kib_per_cell"] == pytest.approx(m["peak_rss_mib_all_ranks"] * 1024 / 1024, rel=1e-3)
    assert memory_summary(comm, {"cells": 0})["kib_per_cell"] is None
