"""Shared helpers of the run-level benchmarks (speed_vs_error.py, scaling.py).

They drive the ``pfpetsc`` command line through ``subprocess`` (``mpirun -n N pfpetsc run``),
one run per folder under a work directory, and read the run's ``summary.json`` and
``history.csv``. Standard library only (numpy / matplotlib are used by the callers).

Rules kept here:

* A run folder that already holds a ``summary.json`` is reused (its result is read, the
  run is not repeated) unless ``force`` is given; a folder without one (an interrupted or
  failed run) is never overwritten without ``force`` and gives a failure row saying so.
* A run that exits non-zero, times out (killed with its whole process group) or leaves no
  summary gives a failure row with the last lines of its output; it never stops the study.
* The run's stdout/stderr go to ``<work>/<name>.log`` (next to the folder, because pfpetsc
  refuses a non-empty output folder), and ``<work>/<name>.status.json`` records the
  command, exit status, elapsed time and error of the last attempt.
* Peak memory per rank: every rank is wrapped in ``/usr/bin/time -f %M -o <file>.<rank>``
  (GNU time, maximum resident set size in KiB of that rank's process), when
  ``/usr/bin/time`` exists.
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
GNU_TIME = "/usr/bin/time"


def find_pfpetsc() -> str:
    for cand in (os.path.join(REPO, ".venv", "bin", "pfpetsc"), shutil.which("pfpetsc")):
        if cand and os.path.exists(cand):
            return cand
    sys.exit("cannot find the pfpetsc command (.venv/bin/pfpetsc or on PATH)")


def run_env() -> dict:
    env = dict(os.environ)
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    # one thread per rank: the ranks are the parallelism
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(k, "1")
    return env


def read_scene_toml(scene: str) -> dict:
    """The built-in scene's TOML (pfpetsc/scenes/NAME.toml) or a scene file, as a dict."""
    import tomllib
    path = scene if (scene.endswith(".toml") or "/" in scene) else \
        os.path.join(REPO, "pfpetsc", "scenes", f"{scene}.toml")
    with open(path, "rb") as f:
        return tomllib.load(f)


def sets_to_args(sets: dict) -> list:
    out = []
    for k, v in sets.items():
        out += ["--set", f"{k}={fmt_value(v)}"]
    return out


def fmt_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _tail(path: str, n: int = 12) -> str:
    try:
        with open(path, errors="replace") as f:
            lines = [ln.rstrip() for ln in f.readlines() if ln.strip()]
    except OSError:
        return ""
    return " | ".join(lines[-n:])


def mesh_info(scene: str, sets: dict, work: str, name: str, force: bool,
              timeout: float = 600.0) -> dict:
    """``pfpetsc mesh --json`` of a scene (1 rank) into <work>/<name>; returns mesh.json
    (reused when present unless force) or {"error": ...}."""
    out = os.path.join(work, name)
    js = os.path.join(out, "mesh.json")
    key = os.path.join(work, f"{name}.sets.json")  # the overrides the cached mesh was built with
    want = {"scene": scene, "sets": {k: fmt_value(v) for k, v in sets.items()}}
    if os.path.exists(js) and not force and _read_json(key) == want:
        with open(js) as f:
            return json.load(f)
    cmd = [find_pfpetsc(), "mesh", scene, "--out", out, "--json", "--force"] + sets_to_args(sets)
    try:
        p = subprocess.run(cmd, env=run_env(), capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": f"pfpetsc mesh timed out after {timeout:.0f} s"}
    if p.returncode != 0 or not os.path.exists(js):
        return {"error": f"pfpetsc mesh exit {p.returncode}: {p.stderr.strip()[-500:]}"}
    with open(key, "w") as f:
        json.dump(want, f)
    with open(js) as f:
        return json.load(f)


def run_case(name: str, work: str, scene: str, sets: dict, ranks: int, force: bool,
             timeout: float, memory: bool = False, petsc_args: list | None = None) -> dict:
    """One ``mpirun -n ranks pfpetsc run`` into <work>/<name>. Returns a dict with
    status ("ok", "reused", "failed", "timeout", "skipped"), error, elapsed_s,
    summary (dict or None), history (list of dict rows or None), maxrss_kb (per rank)."""
    out = os.path.join(work, name)
    log = os.path.join(work, f"{name}.log")
    status_file = os.path.join(work, f"{name}.status.json")
    summ = os.path.join(out, "summary.json")
    res = {"name": name, "status": None, "error": "", "elapsed_s": None, "summary": None,
           "history": None, "maxrss_kb": None, "loadavg_end": None}
    if os.path.exists(summ) and not force:
        res["status"] = "reused"
        _read_results(res, out, work, name)
        old = _read_json(status_file)
        res["elapsed_s"] = old.get("elapsed_s") if old else None
        if old and old.get("maxrss_kb"):
            res["maxrss_kb"] = old["maxrss_kb"]
        res["loadavg_end"] = old.get("loadavg_end") if old else None
        if (res["summary"] or {}).get("completed") is False:
            res["error"] = f"run not completed: stop_reason {res['summary'].get('stop_reason')}"
        return res
    if os.path.isdir(out) and os.listdir(out) and not force:
        old = _read_json(status_file)
        res["status"] = old.get("status", "failed") if old else "skipped"
        res["error"] = ((old.get("error", "") + " ") if old else "") + \
            f"(folder {out} exists without summary.json; not overwritten: use --force to rerun)"
        res["elapsed_s"] = old.get("elapsed_s") if old else None
        return res
    os.makedirs(work, exist_ok=True)
    mem_prefix = os.path.join(work, f"{name}.maxrss")
    for r in range(ranks):
        if os.path.exists(f"{mem_prefix}.{r}"):
            os.remove(f"{mem_prefix}.{r}")
    cmd = ["mpirun", "-n", str(ranks)]
    if memory and os.path.exists(GNU_TIME):
        # every rank under GNU time, its max RSS (KiB) into <prefix>.<rank>
        cmd += ["sh", "-c", f'exec {GNU_TIME} -f %M -o "{mem_prefix}.$OMPI_COMM_WORLD_RANK" "$@"',
                "sh"]
    cmd += [find_pfpetsc(), "run", scene, "--out", out] + (["--force"] if force else []) \
        + sets_to_args(sets) + list(petsc_args or [])
    t0 = time.perf_counter()
    with open(log, "w") as lf:
        lf.write("# " + " ".join(cmd) + "\n")
        lf.flush()
        p = subprocess.Popen(cmd, env=run_env(), stdout=lf, stderr=subprocess.STDOUT,
                             start_new_session=True)
        try:
            rc = p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            rc = None
    res["elapsed_s"] = round(time.perf_counter() - t0, 2)
    # the machine's 1-minute load average at the end (other jobs slow the run down)
    res["loadavg_end"] = round(os.getloadavg()[0], 2)
    if memory:
        rss = []
        for r in range(ranks):
            try:
                with open(f"{mem_prefix}.{r}") as f:
                    rss.append(int(f.read().split()[-1]))
            except (OSError, ValueError, IndexError):
                rss.append(None)
        res["maxrss_kb"] = rss
    if rc is None:
        res["status"] = "timeout"
        res["error"] = f"killed after {timeout:.0f} s; last output: {_tail(log, 4)}"
    elif rc != 0:
        res["status"] = "failed"
        res["error"] = f"exit status {rc}: {_tail(log)}"
    elif not os.path.exists(summ):
        res["status"] = "failed"
        res["error"] = f"exit 0 but no summary.json: {_tail(log)}"
    else:
        res["status"] = "ok"
    if os.path.exists(summ):
        _read_results(res, out, work, name)
        if res["status"] == "ok" and res["summary"].get("completed") is False:
            res["error"] = f"run not completed: stop_reason {res['summary'].get('stop_reason')}"
    with open(status_file, "w") as f:
        json.dump({"cmd": cmd, "rc": rc, "status": res["status"], "error": res["error"],
                   "elapsed_s": res["elapsed_s"], "maxrss_kb": res["maxrss_kb"],
                   "loadavg_end": res["loadavg_end"], "date": time.strftime("%Y-%m-%d %H:%M:%S")}, f, indent=1)
    return res


def _read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def read_run(out: str) -> dict:
    """A run folder's results: {"summary": summary.json (None if missing or unreadable),
    "history": the history.csv rows (None if missing)}."""
    res = {"summary": _read_json(os.path.join(out, "summary.json")), "history": None}
    hist = os.path.join(out, "history.csv")
    if os.path.exists(hist):
        with open(hist, newline="") as f:
            res["history"] = list(csv.DictReader(f))
    return res


def _read_results(res: dict, out: str, work: str, name: str) -> None:
    res.update(read_run(out))


def total_dofs(summary: dict):
    d = summary.get("dofs")
    if isinstance(d, dict):
        return sum(int(v) for v in d.values())
    return d


def total_cells(summary: dict):
    m = summary.get("mesh") or {}
    c = m.get("cells")
    if isinstance(c, dict):
        return sum(int(v) for v in c.values())
    return c


def write_csv(path: str, rows: list, columns: list) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
