"""scripts/bench/iterations.py (Krylov iteration counts per preconditioner and damage state)
on a small RVE: the counts are those of converged solves that agree with the direct one, a
solve that stops at its iteration limit is reported as a failure, never as a count, and bad
input is one message."""
import csv
import os
import shutil
import subprocess
import sys

import pytest

from cli_helpers import ROOT, env

SCRIPT = os.path.join(ROOT, "scripts", "bench", "iterations.py")
SMALL = ["--set", "geometry.n_fibers=6", "--set", "mesh.h_fine=0.0009",
         "--set", "mesh.h_coarse=0.002"]


def run(args, cwd, timeout=300):
    return subprocess.run([sys.executable, SCRIPT] + args, cwd=cwd, env=env(),
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("iterations")
    out = str(tmp / "np1.csv")
    res = run(SMALL + ["--states", "intact,cracked", "--u-pcs", "direct,gamg,bjacobi",
                       "--d-pcs", "direct,jacobi,gamg", "--csv", out], tmp)
    assert res.returncode == 0, res.stdout + res.stderr
    with open(out, newline="") as fh:
        return tmp, out, res.stdout, list(csv.DictReader(fh))


def test_counts_of_converged_solves_matching_the_direct_one(small_run):
    _, _, stdout, rows = small_run
    assert len(rows) == 2 * (3 + 3)
    assert "-- cracked: 1 fiber(s) debonded" in stdout and "max d 1.000" in stdout
    for r in rows:
        assert r["converged"] == "True" and int(r["reason"]) > 0, r
        assert r["ranks"] == "1" and int(r["dofs_u"]) > 0 and int(r["dofs_d"]) > 0
        if r["pc"] in ("direct", "bjacobi"):
            # a factor of the whole operator (one block on one rank): one iteration
            assert int(r["iterations"]) == 1, r
        else:
            assert int(r["iterations"]) > 1, r
        # the iterative solves reach the direct solution (CG to 1e-10 of the residual)
        assert float(r["rel_diff_direct"]) < 1e-5, r
    cracked = {(r["field"], r["pc"]): r for r in rows if r["state"] == "cracked"}
    intact = {(r["field"], r["pc"]): r for r in rows if r["state"] == "intact"}
    # the crack and the debond are in the measured systems: more u iterations for GAMG
    assert int(cracked["u", "gamg"]["iterations"]) > int(intact["u", "gamg"]["iterations"])


def test_table_has_a_column_per_rank_count_and_the_ratio(small_run):
    tmp, out, _, rows = small_run
    md = str(tmp / "table.md")
    res = run(["--table", out, "--md", md], tmp)
    assert res.returncode == 0, res.stderr
    text = open(md).read()
    assert "| dofs (u + d) | state | preconditioner | 1 rank | max / 1 rank |" in text
    n = int(rows[0]["dofs_u"]) + int(rows[0]["dofs_d"])
    assert f"| {n} | cracked | direct | 1 | – |" in text     # one rank count: no ratio
    assert text.count("\n| ") == 2 * (1 + 2 * 3)   # header + one row per (state, pc)


def test_a_solve_at_its_iteration_limit_is_a_failure(tmp_path):
    out = str(tmp_path / "limit.csv")
    res = run(SMALL + ["--states", "intact", "--u-pcs", "direct,gamg", "--d-pcs", "jacobi",
                       "--max-it", "3", "--csv", out], tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    rows = {(r["field"], r["pc"]): r for r in csv.DictReader(open(out, newline=""))}
    gamg = rows["u", "gamg"]
    assert gamg["converged"] == "False" and int(gamg["reason"]) == -3   # DIVERGED_ITS
    assert rows["u", "direct"]["converged"] == "True"
    res = run(["--table", out], tmp_path)
    assert "| gamg | fail (-3) | fails |" in res.stdout


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun")
def test_bddc_on_two_subdomains_reaches_the_direct_solution(tmp_path):
    """The subassembled (MATIS) Jacobian and BDDC on 2 ranks: converged, and the same
    solution as the factor, intact and with the crack; the reference runs first even when
    listed last."""
    out = str(tmp_path / "np2.csv")
    res = subprocess.run(["mpirun", "-n", "2", sys.executable, SCRIPT] + SMALL
                         + ["--states", "intact,cracked", "--u-pcs", "bddc-mumps,direct",
                            "--d-pcs", "direct", "--csv", out],
                         cwd=tmp_path, env=env(), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    rows = [r for r in csv.DictReader(open(out, newline="")) if r["field"] == "u"]
    assert [r["pc"] for r in rows] == ["direct", "bddc-mumps"] * 2
    for r in rows:
        assert r["ranks"] == "2" and r["converged"] == "True", r
        if r["pc"] == "bddc-mumps":
            assert int(r["iterations"]) > 1 and float(r["rel_diff_direct"]) < 1e-5, r


@pytest.mark.parametrize("args,msg", [(["--u-pcs", "direct,nope"], "--u-pcs: unknown nope"),
                                      (["--states", "broken"], "--states: unknown broken"),
                                      (["--debond", "0"], "--debond 0"),
                                      (["--max-it", "0"], "--max-it 0"),
                                      (["--rtol", "1"], "--rtol 1.0"),
                                      (["--table", "missing.csv"], "--table missing.csv: no such file")])
def test_bad_input_is_one_message(tmp_path, args, msg):
    res = run(args, tmp_path, timeout=120)
    assert res.returncode == 2 and msg in res.stderr and "Traceback" not in res.stderr
