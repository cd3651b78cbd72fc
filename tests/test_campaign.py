"""The SLURM scaling campaign (scripts/slurm/scaling_campaign.sh) and its tables
(scripts/bench/campaign_table.py): what it submits, and a local run on 1 and 2 ranks whose
tables are checked against the runs' own files."""
import json
import os
import re
import shutil
import subprocess
import sys

import pytest

from cli_helpers import ROOT, env

CAMPAIGN = os.path.join(ROOT, "scripts", "slurm", "scaling_campaign.sh")
TABLE = os.path.join(ROOT, "scripts", "bench", "campaign_table.py")


def campaign(tmp_path, **kw):
    e = dict(env(), OUT=str(tmp_path / "camp"),
             PFPETSC=os.path.join(os.path.dirname(sys.executable), "pfpetsc"), **kw)
    return subprocess.run(["bash", CAMPAIGN], env=e, capture_output=True, text=True,
                          timeout=900)


def test_dry_run_submits_one_job_per_mode_and_rank_count(tmp_path):
    res = campaign(tmp_path, DRY="1", RANKS="1 4 16", STRONG_FIBERS="300",
                   FIBERS_PER_RANK="25", TAG="_gamg")
    assert res.returncode == 0, res.stderr
    jobs = [ln for ln in res.stdout.splitlines() if ln.startswith("sbatch ")]
    got = sorted((re.search(r"--job-name=pf-(\w+)-", j).group(1),
                  int(re.search(r"--ntasks=(\d+)", j).group(1)),
                  int(re.search(r"FIBERS=(\d+)", j).group(1))) for j in jobs)
    assert got == sorted([("strong", r, 300) for r in (1, 4, 16)]
                         + [("weak", r, 25 * r) for r in (1, 4, 16)])
    assert all(f"OUT={tmp_path}/camp/" in j and "_gamg" in j for j in jobs)
    for name in ("scaling_campaign.sh", "scaling_job.sbatch"):
        chk = subprocess.run(["bash", "-n", os.path.join(ROOT, "scripts", "slurm", name)],
                             capture_output=True, text=True)
        assert chk.returncode == 0, (name, chk.stderr)


@pytest.mark.parametrize("key,value", [("RANKS", "1 two"), ("STRONG_FIBERS", "0"),
                                       ("FIBERS_PER_RANK", "-3"), ("STEPS", "2.5")])
def test_bad_campaign_input_is_one_message(tmp_path, key, value):
    res = campaign(tmp_path, DRY="1", **{key: value})
    assert res.returncode == 2 and key in res.stderr and repr(value)[1:-1] in res.stderr
    assert "sbatch" not in res.stdout


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun")
def test_local_campaign_gives_tables_that_match_its_runs(tmp_path):
    kw = dict(LOCAL="1", RANKS="1 2", STRONG_FIBERS="4", FIBERS_PER_RANK="2", STEPS="3",
              SETS="--set mesh.h_fine=0.0012 --set mesh.h_coarse=0.002")
    res = campaign(tmp_path, **kw)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "failed" not in res.stdout, res.stdout
    camp = tmp_path / "camp"
    runs = {}
    for name in ("strong-np1", "strong-np2", "weak-np1", "weak-np2"):
        with open(camp / name / "summary.json") as f:
            runs[name] = s = json.load(f)
        assert s["completed"] and s["steps"] == 3 and s["ranks"] == int(name[-1])
        assert len(s["fibers"]) >= (4 if name.startswith("strong") else 2 * int(name[-1]))
    # the same packing on both rank counts; the weak one doubles
    assert runs["strong-np1"]["mesh"]["cells"] == runs["strong-np2"]["mesh"]["cells"]
    assert runs["weak-np2"]["mesh"]["vertices"] > 1.5 * runs["weak-np1"]["mesh"]["vertices"]

    again = campaign(tmp_path, **kw)             # finished runs are not repeated
    assert again.returncode == 0 and again.stdout.count("done already") == 4
    (camp / "weak-np4.out").write_text("srun: error\n")   # a job that died before pfpetsc

    md = tmp_path / "tables.md"
    tab = subprocess.run([sys.executable, TABLE, str(camp), "--md", str(md)], env=env(),
                         capture_output=True, text=True, timeout=120)
    assert tab.returncode == 0, tab.stderr
    assert md.read_text() == tab.stdout

    saved = list(sys.path)
    sys.path.insert(0, os.path.dirname(TABLE))
    try:
        import campaign_table
    finally:
        sys.path[:] = saved
    rows = campaign_table.collect(str(camp), "")
    for mode in rows:
        campaign_table.add_scaling(rows[mode], mode)
    t = {r["run"]: r for mode in rows for r in rows[mode]}

    def t_stag(name):                            # from history.csv, by hand
        with open(camp / name / "history.csv") as f:
            lines = [ln.split(",") for ln in f.read().splitlines()]
        head = lines[0]
        w, st = head.index("wall_time_s"), head.index("staggered")
        return (float(lines[-1][w]) - float(lines[1][w])) / sum(int(r[st]) for r in lines[2:])

    for name, s in runs.items():
        cells = sum(s["mesh"]["cells"].values()) + s["mesh"]["cohesive_cells"]
        assert t[name]["cells"] == cells
        assert t[name]["t_stag_s"] == pytest.approx(t_stag(name), rel=1e-12)
        assert t[name]["kib_per_cell"] == s["memory"]["kib_per_cell"]
    assert t["strong-np1"]["speedup"] == 1.0
    assert t["strong-np2"]["speedup"] == pytest.approx(t_stag("strong-np1") / t_stag("strong-np2"))
    assert t["strong-np2"]["efficiency"] == pytest.approx(t["strong-np2"]["speedup"] / 2)
    c1, c2 = t["weak-np1"]["cells"], t["weak-np2"]["cells"] / 2
    assert t["weak-np2"]["efficiency"] == pytest.approx(
        (t_stag("weak-np1") / c1) / (t_stag("weak-np2") / c2))
    # every completed run is a row of its table; the dead job is listed
    assert tab.stdout.count("\n| 1 |") == 2 and tab.stdout.count("\n| 2 |") == 2
    assert re.search(r"Not completed .*: weak-np4\n", tab.stdout)
    assert "Warning" not in tab.stdout


def test_table_of_a_folder_without_runs_is_one_message(tmp_path):
    for folder in (tmp_path, tmp_path / "missing"):
        res = subprocess.run([sys.executable, TABLE, str(folder)], env=env(),
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2 and "campaign_table:" in res.stderr
        assert "Traceback" not in res.stderr
