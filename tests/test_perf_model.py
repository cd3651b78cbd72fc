"""scripts/bench/perf_model.py (the scaling model of the AMG u-solve): its limits are exact
(no network: perfect strong scaling; one rank: no communication), its halo term is the
stated formula, communication grows with the ranks, and bad input is one message."""
import importlib.util
import math
import os
import subprocess
import sys

import pytest

from cli_helpers import ROOT, env

SCRIPT = os.path.join(ROOT, "scripts", "bench", "perf_model.py")
spec = importlib.util.spec_from_file_location("perf_model", SCRIPT)
pm = importlib.util.module_from_spec(spec)
sys.modules["perf_model"] = pm    # dataclasses look their module up
spec.loader.exec_module(pm)

RANKS = [1, 2, 4, 16, 64, 256, 1024]


def test_without_a_network_strong_scaling_is_perfect():
    m = pm.Machine(alpha=0.0, beta=0.0, growth=0.0, growth_n=0.0)
    for r in pm.strong(4e6, RANKS, m):
        assert r["efficiency"] == pytest.approx(1.0, rel=1e-12)
        assert r["comm"] == 0.0
    for r in pm.weak(1e5, RANKS, m):       # no growth of the counts: flat weak scaling
        assert r["efficiency"] == pytest.approx(1.0, rel=1e-12)


def test_one_rank_has_no_communication_and_the_compute_is_the_formula():
    m = pm.Machine()
    it = pm.cg_iteration(1e6, 1, m)
    assert it["halo"] == it["reductions"] == it["coarse"] == 0.0
    assert it["compute"] == pytest.approx((1 + m.vcycle) * m.nnz_per_dof * 1e6 * m.t_nz)


def test_halo_term_is_the_square_subdomain_boundary():
    m = pm.Machine()
    local = 2e5 / 4
    want = m.neighbours * m.alpha + 4 * math.sqrt(local / 2) * 2 * 8 * m.beta
    assert pm.halo_time(2e5, 4, m) == pytest.approx(want, rel=1e-14)


def test_communication_share_grows_with_the_ranks_and_counts_with_growth():
    m = pm.Machine(growth=0.1, growth_n=0.2)
    rows = pm.strong(4e6, RANKS, m)
    comm = [r["comm"] for r in rows]
    assert comm == sorted(comm) and comm[0] == 0.0 and comm[-1] > 0.05
    assert [r["efficiency"] for r in rows] == sorted((r["efficiency"] for r in rows),
                                                     reverse=True)
    assert pm.iterations(m.n1, 1, m) == m.its1
    assert pm.iterations(4 * m.n1, 4, m) == pytest.approx(m.its1 * 1.2 * 1.4)


def test_cli_prints_both_tables():
    res = subprocess.run([sys.executable, SCRIPT, "--ranks", "1,64"], env=env(),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "**Strong scaling, 4e+06 u-dofs**" in res.stdout
    assert "**Weak scaling, 1e+05 u-dofs per rank**" in res.stdout
    assert res.stdout.count("\n| 64 |") == 2


@pytest.mark.parametrize("args,msg", [(["--ranks", "0,4"], "--ranks 0,4: comma"),
                                      (["--ranks", "a"], "--ranks a"),
                                      (["--t-nz", "0"], "--t-nz 0.0: must be positive"),
                                      (["--coarsening", "1"], "--coarsening 1.0"),
                                      (["--t-nz", "nan"], "--t-nz nan"),
                                      (["--n", "0"], "--n 0.0: must be positive")])
def test_bad_input_is_one_message(args, msg):
    res = subprocess.run([sys.executable, SCRIPT] + args, env=env(),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and msg in res.stderr and "Traceback" not in res.stderr
