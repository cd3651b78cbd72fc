#!/usr/bin/env python3
"""Check that a code change leaves every result of the reference scenes as it was.

Runs each case with the code of a reference commit (a `git worktree`, imported through
PYTHONPATH with this checkout's venv) and with this checkout, on the same number of
ranks, and compares:

* every number of summary.json except timings, dates and versions (integers equal,
  floats to `--rtol` relative);
* every column of every history.csv row the two share, except wall_time_s (integers
  equal, floats to `--rtol` relative to the larger of the two values and of the largest
  magnitude of the column and of its companions in SCALE_GROUPS: stress_y of a free top
  edge is zero up to the residual's round-off, 1e-13 MPa, and is compared at the scale of
  the stresses, not at its own);
* the step counts and the iteration totals exactly.

With `--kill` it also runs the first case with this checkout, kills it with SIGKILL
after `--kill-after` accepted steps, restarts it with `--restart` and compares the
result with the uninterrupted run (the same comparison).

    python scripts/check_same_results.py                  # all cases, 2 ranks
    python scripts/check_same_results.py --cases coarse --kill
    python scripts/check_same_results.py --ref e3d9693 --work /tmp/same

Reference results are kept in `--work`/ref/<case> and reused by later calls (delete the
folder to recompute them). Exit status 0 when everything agrees, 1 otherwise.
Standard library only.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The last commit before the run-driver redesign (issue 12).
DEFAULT_REF = "e3d9693"

CASES = {
    "coarse": ("single-fiber", ["mesh.h_fine=0.0009"]),
    "paper": ("single-fiber", []),
    "at1": ("single-fiber-at1", ["mesh.h_fine=0.0009"]),
    "half": ("single-fiber-half", ["mesh.h_fine=0.002"]),
    "two-fibers": ("two-fibers", ["mesh.h_fine=0.002"]),
}
# summary.json keys that are timings, memory, dates or versions: never compared
SKIP_SUMMARY = {"wall_time_s", "date", "version", "time_per_phase", "build_time_s", "scene",
                "memory"}
SKIP_HISTORY = {"wall_time_s"}


def env() -> dict:
    e = dict(os.environ)
    for k, v in (("OMPI_ALLOW_RUN_AS_ROOT", "1"), ("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1"),
                 ("OMPI_MCA_rmaps_base_oversubscribe", "1"), ("OMP_NUM_THREADS", "1"),
                 ("OPENBLAS_NUM_THREADS", "1")):
        e.setdefault(k, v)
    return e


def python() -> str:
    venv = os.path.join(REPO, ".venv", "bin", "python")
    return venv if os.path.exists(venv) else sys.executable


def command(np_: int, scene: str, sets, out: str, extra=()) -> list:
    cmd = ["mpirun", "-n", str(np_), python(), "-m", "pfpetsc.cli.main", "run", scene,
           "--out", out, "-q"]
    for s in sets:
        cmd += ["--set", s]
    return cmd + list(extra)


def run(cmd, code_dir: str, log: str, kill_after: int | None = None, out: str = "") -> int:
    e = env()
    e["PYTHONPATH"] = code_dir + os.pathsep + e.get("PYTHONPATH", "")
    with open(log, "w") as f:
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=e, cwd=code_dir,
                             start_new_session=True)
        if kill_after is None:
            return p.wait()
        hist = os.path.join(out, "history.csv")
        while p.poll() is None:
            if os.path.isfile(hist) and _rows(hist) >= kill_after + 1:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
                return -9
            time.sleep(0.05)
        return p.returncode


def _rows(path: str) -> int:
    with open(path) as f:
        return sum(1 for _ in f)


def worktree(ref: str, work: str) -> str:
    path = os.path.join(work, f"code-{ref}")
    if not os.path.isdir(path):
        subprocess.run(["git", "-C", REPO, "worktree", "add", "--detach", path, ref],
                       check=True, stdout=subprocess.DEVNULL)
    return path


def load(folder: str):
    with open(os.path.join(folder, "summary.json")) as f:
        summary = json.load(f)
    with open(os.path.join(folder, "history.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    return summary, rows


def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return v


def close(a, b, rtol: float, scale: float = 0.0) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str) or isinstance(b, str):
        return a == b
    if a is None or b is None:
        return a is b
    if isinstance(a, int) and isinstance(b, int):
        return a == b
    a, b = float(a), float(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= rtol * max(abs(a), abs(b), scale)


def compare_summary(a: dict, b: dict, rtol: float, path: str = "") -> list:
    out = []
    for k in sorted(set(a) | set(b)):
        if k in SKIP_SUMMARY:
            continue
        p = f"{path}.{k}" if path else k
        if k not in a or k not in b:
            # a key only one side has is a new output, not a changed result
            continue
        out += compare_values(a[k], b[k], rtol, p)
    return out


def compare_values(x, y, rtol: float, p: str) -> list:
    if isinstance(x, dict) and isinstance(y, dict):
        return compare_summary(x, y, rtol, p)
    if isinstance(x, list) and isinstance(y, list):
        if len(x) != len(y):
            return [f"summary {p}: length {len(x)} != {len(y)}"]
        return [d for i, (u, v) in enumerate(zip(x, y))
                for d in compare_values(u, v, rtol, f"{p}[{i}]")]
    return [] if close(x, y, rtol) else [f"summary {p}: {x!r} != {y!r}"]


def compare_history(ra: list, rb: list, rtol: float) -> list:
    if len(ra) != len(rb):
        return [f"history: {len(ra)} rows != {len(rb)} rows"]
    cols = [c for c in ra[0] if c in rb[0] and c not in SKIP_HISTORY] if ra else []
    out = []
    for c in cols:
        va = [_num(r[c]) for r in ra]
        vb = [_num(r[c]) for r in rb]
        group = next((g for g in SCALE_GROUPS if c in g), (c,))
        nums = [abs(v) for g in group if g in ra[0] for v in
                [_num(r[g]) for r in ra] + [_num(r[g]) for r in rb]
                if isinstance(v, float) and math.isfinite(v)]
        scale = max(nums) if nums else 0.0
        for i, (x, y) in enumerate(zip(va, vb)):
            if isinstance(x, float) and isinstance(y, float) and x.is_integer() and \
                    y.is_integer() and c in INTEGER_COLUMNS:
                ok = x == y
            else:
                ok = close(x, y, rtol, scale)
            if not ok:
                out.append(f"history step {ra[i].get('step')} {c}: {x!r} != {y!r}")
    return out


# columns of one quantity: compared at the scale of the largest of them
SCALE_GROUPS = [("stress_x", "stress_y"), ("strain_x", "strain_y")]
INTEGER_COLUMNS = {"step", "staggered", "newton", "linear", "damage_its", "failure_passes",
                   "broken_new", "retries", "converged", "unstable"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", default=DEFAULT_REF, help="reference commit (default %(default)s)")
    ap.add_argument("--np", type=int, default=2, help="ranks (default 2)")
    ap.add_argument("--cases", default=",".join(CASES),
                    help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--work", default="/tmp/pfpetsc-same-results", help="work folder")
    ap.add_argument("--rtol", type=float, default=1e-10)
    ap.add_argument("--kill", action="store_true", help="also kill -9 and restart the first case")
    ap.add_argument("--kill-after", type=int, default=12, help="accepted steps before the kill")
    ap.add_argument("--only-ref", action="store_true", help="compute the reference results only")
    args = ap.parse_args()
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {unknown}; known: {', '.join(CASES)}")
    os.makedirs(args.work, exist_ok=True)
    ref_code = worktree(args.ref, args.work)
    failures = []
    for case in cases:
        scene, sets = CASES[case]
        ref = os.path.join(args.work, "ref", f"{case}-np{args.np}")
        if not os.path.isfile(os.path.join(ref, "summary.json")):
            shutil.rmtree(ref, ignore_errors=True)
            os.makedirs(os.path.dirname(ref), exist_ok=True)
            t = time.time()
            rc = run(command(args.np, scene, sets, ref), ref_code, ref + ".log")
            print(f"{case}: reference ({args.ref}) exit {rc}, {time.time() - t:.1f} s", flush=True)
        if args.only_ref:
            continue
        new = os.path.join(args.work, "new", f"{case}-np{args.np}")
        shutil.rmtree(new, ignore_errors=True)
        os.makedirs(os.path.dirname(new), exist_ok=True)
        t = time.time()
        rc = run(command(args.np, scene, sets, new), REPO, new + ".log")
        wall = time.time() - t
        (sa, ra), (sb, rb) = load(ref), load(new)
        diffs = compare_summary(sa, sb, args.rtol) + compare_history(ra, rb, args.rtol)
        print(f"{case}: this checkout exit {rc}, {wall:.1f} s (reference run "
              f"{sa.get('wall_time_s')} s, this {sb.get('wall_time_s')} s): "
              f"{'same results' if not diffs else f'{len(diffs)} differences'}", flush=True)
        for d in diffs[:40]:
            print(f"  {d}")
        failures += [f"{case}: {d}" for d in diffs]
    if args.kill and not args.only_ref:
        case = cases[0]
        scene, sets = CASES[case]
        whole = os.path.join(args.work, "new", f"{case}-np{args.np}")
        cut = os.path.join(args.work, "killed", f"{case}-np{args.np}")
        shutil.rmtree(cut, ignore_errors=True)
        os.makedirs(os.path.dirname(cut), exist_ok=True)
        rc = run(command(args.np, scene, sets, cut), REPO, cut + ".log",
                 kill_after=args.kill_after, out=cut)
        rc2 = run(command(args.np, scene, sets, cut, ["--restart"]), REPO, cut + ".restart.log")
        (sa, ra), (sb, rb) = load(whole), load(cut)
        diffs = compare_summary(sa, sb, args.rtol) + compare_history(ra, rb, args.rtol)
        print(f"{case}: killed (exit {rc}) after {args.kill_after} steps, restarted (exit "
              f"{rc2}): {'same results' if not diffs else f'{len(diffs)} differences'}")
        for d in diffs[:40]:
            print(f"  {d}")
        failures += [f"{case} restart: {d}" for d in diffs]
    print("ALL SAME" if not failures else f"{len(failures)} DIFFERENCES")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
