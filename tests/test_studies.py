"""`pfpetsc study`: bad study files refused before any run, the SLURM array it writes, and
--resume after a kill -9 in the middle of a study giving the uninterrupted study.csv."""
import csv
import os
import re
import shlex
import signal
import subprocess
import sys
import time

import pytest

from cli_helpers import COARSE, cli, env


def test_builtin_studies_are_listed_and_valid():
    from pfpetsc.studies.spec import builtin_studies, check_runs, load_study
    names = builtin_studies()
    assert names == ["biaxial", "one-vs-two-debonds", "size-effect", "two-fibers-angle",
                     "two-fibers-distance"]
    for n in names:
        s = load_study(n)
        assert s.runs and check_runs(s) == [], n
    assert len(load_study("size-effect").runs) == 7 and len(load_study("biaxial").runs) == 9


@pytest.mark.parametrize("text, fragment", [
    ('scene = "single-fiber"\nvary = {"mesh.h_fine" = [0.004]}\nnosuch = 1\n',
     "nosuch: unknown study key"),
    ('scene = "single-fiber"\n[vary]\n', "vary: empty"),
    ('[vary]\n"mesh.h_fine" = []\n', "must be a non-empty list"),
    ('[vary]\nmode = "zip"\n"mesh.h_fine" = [0.004, 0.003]\n"mesh.h_coarse" = [0.02]\n',
     'mode = "zip" needs lists of one length'),
    ('[vary]\n"mesh.h_fine" = [0.004, -1.0]\n', "run h_fine=-1: mesh.h_fine = -1.0: must be > 0"),
    ('[vary]\n"mesh.h_fin" = [0.004]\n', "unknown key mesh.h_fin"),
    ('[[runs]]\nid = "a b"\nset = {}\n', "letters, digits"),
    ('[vary]\n"mesh.h_fine" = [0.004]\n[[runs]]\nid = "x"\n', "exactly one of [vary] and [[runs]]"),
    ('plot = "pie"\n[vary]\n"mesh.h_fine" = [0.004]\n', 'plot = \'pie\': must be one of'),
    ('[vary\n', "TOML syntax error"),
    ('ffm = "yes"\n[vary]\n"mesh.h_fine" = [0.004]\n', "ffm = 'yes': must be true or false"),
])
def test_a_bad_study_file_gives_one_line_before_any_run(tmp_path, text, fragment):
    (tmp_path / "s.toml").write_text(text)
    res = cli(["study", "s.toml", "--out", "st"], tmp_path, timeout=60)
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("pfpetsc: error:")]
    assert any(fragment in ln for ln in lines), lines
    assert "Traceback" not in res.stderr and not (tmp_path / "st").exists()


def test_slurm_writes_a_valid_job_array(tmp_path):
    res = cli(["study", "biaxial", "--out", "st", "--slurm", "--np", "4"] + COARSE, tmp_path,
              timeout=600)
    assert res.returncode == 0, res.stderr
    st = tmp_path / "st"
    text = (st / "study.sbatch").read_text()
    directives = dict(re.findall(r"^#SBATCH --([a-z-]+)=(\S+)", text, re.M))
    assert directives["array"] == "0-8" and directives["ntasks"] == "4"
    assert "requeue" in text and "--restart" in text
    lines = (st / "runs.txt").read_text().splitlines()
    assert len(lines) == 9
    for ln in lines:
        words = shlex.split(ln)
        assert words[0] == "run" and words[2] == "--out" and "--set" in words
        assert words[3].startswith(str(st / "runs"))
    ffm = (st / "ffm.txt").read_text().splitlines()      # biaxial asks for FFM onsets
    assert len(ffm) == 9
    for ln, run in zip(ffm, lines):
        words, run_words = shlex.split(ln), shlex.split(run)
        assert words[:5] == ["ffm", run_words[1], "--json", "--out",
                             os.path.join(run_words[3], "ffm.json")]
        assert words[5:] == run_words[5:]                # the same --set words
    assert "ffm.txt" in text
    for name in ("study.sbatch", "collect.sbatch", "submit.sh"):
        chk = subprocess.run(["bash", "-n", str(st / name)], capture_output=True, text=True)
        assert chk.returncode == 0, (name, chk.stderr)
    assert "study --collect" in (st / "collect.sbatch").read_text()
    assert "--dependency=afterany" in (st / "submit.sh").read_text()
    assert not (st / "runs").exists()            # nothing ran


def rows_without_times(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("wall_time_s")
    return rows


def test_resume_after_a_kill_gives_the_same_study(tmp_path):
    (tmp_path / "s.toml").write_text('name = "tiny"\nscene = "single-fiber"\n'
                                     '[set]\n"mesh.h_fine" = 0.004\n"mesh.h_coarse" = 0.02\n'
                                     '"output.checkpoint_every" = 2\n'
                                     '[vary]\n"loading.onset_tol" = [0.001, 0.002, 0.004]\n')
    whole = cli(["study", "s.toml", "--out", "whole"], tmp_path, timeout=600)
    assert whole.returncode == 0, whole.stderr
    p = subprocess.Popen([sys.executable, "-m", "pfpetsc.cli.main", "study", "s.toml", "--out",
                          "cut"], cwd=tmp_path, env=env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    second = tmp_path / "cut" / "runs" / "onset_tol=0.002" / "checkpoint" / "state.h5"
    t0 = time.time()
    while not second.exists() and time.time() - t0 < 300:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGKILL)              # the study and the run it is in
    p.wait()
    assert not (tmp_path / "cut" / "study.csv").exists()
    res = cli(["study", "s.toml", "--out", "cut", "--resume"], tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "onset_tol=0.001: finished earlier, kept" in res.stdout
    assert rows_without_times(tmp_path / "cut" / "study.csv") == \
        rows_without_times(tmp_path / "whole" / "study.csv")


def test_kink_stress_is_the_load_the_kink_happened_under():
    from pfpetsc.studies.collect import kink_stress
    rows = [{"step": i + 1, "stress_x": sx, "stress_y": 0.5 * sx}
            for i, sx in enumerate([10.0, 20.0, 30.0, 33.0, 5.0])]
    # a kink in a later step that drops the stress: the stress carried before it
    assert kink_stress({"events": {"onset": 3}, "onset_stress": 31.0}, rows, 5) == (33.0, 16.5)
    # a kink without a drop: the stress at its end
    assert kink_stress({"events": {"onset": 2}, "onset_stress": 21.0}, rows, 4) == (33.0, 16.5)
    # a kink in the onset step (the unstable debond ran into the matrix): the located onset,
    # with the intact branch's stress ratio
    assert kink_stress({"events": {"onset": 5}, "onset_stress": 34.0}, rows, 5) == (34.0, 17.0)
