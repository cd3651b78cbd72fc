#!/usr/bin/env python3
"""Throw malformed input at the `pfpetsc` command line and check that it never ends in a
traceback, a hang or a changed earlier folder.

Cases (drawn at random, reproducibly from --seed):
- `set`:  a random scene key (or a near-miss of one) set to a bad value through --set;
- `toml`: a built-in scene's TOML with a byte flipped, cut short, a line duplicated or a
  garbage line inserted;
- `petsc`: nonsense PETSc options (unknown types, bad numbers, misspelt names);
- `checkpoint`: --restart of a finished coarse run whose checkpoint/state.h5 has bytes
  flipped or is cut short;
- `outputs`: the same with history.csv, interface.csv or fields.h5 damaged;
- `mesh`: a user .msh (meshes/example_two_fibers.msh) with bytes flipped or cut short.

Every case must either exit 2 with only `pfpetsc: error:` lines for its problems (and no
traceback) or complete (exit 0 or 1 with a summary.json); it may not run past --timeout;
a failing case must leave an existing --out folder as it was (same files, same times; the
run's lock file aside).
Runs that pass validation are kept small (coarse mesh, loading.max_strain = 0.002,
mesh.max_cells = 60000), so a valid draw costs seconds.

    python scripts/fuzz_cli.py --budget 60 --seed 1          # the full budget
    python scripts/fuzz_cli.py --budget 8 --kinds set,petsc  # what CI runs (quick)

Exit status 0 when every case behaved, 1 otherwise. Standard library only.
"""
from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
from pfpetsc.scene import schema as S  # noqa: E402  (stdlib only)

SMALL = ["--set", "mesh.h_fine=0.004", "--set", "mesh.h_coarse=0.02", "--set",
         "loading.max_strain=0.002", "--set", "mesh.max_cells=60000"]
BAD_VALUES = ["nan", "inf", "-inf", "-1", "0", "1e308", "-1e-300", '"text"', "true", "false",
              "[1, 2]", "{a = 1}", "", '""', "0x10", "1_000", "''", "1e", "--", "☃",
              '"' + "x" * 300 + '"', "2026-01-01", "12:00:00", "3.5", "7", "-0.0",
              '"quarter"', '"msh"', '"AT1"', '"none"', '"anderson"']
PETSC_NONSENSE = [["-u_pc_type", "nosuchpc"], ["-u_ksp_type", "?"], ["-d_tao_type", "x y"],
                  ["-u_snes_max_it", "abc"], ["-u_snes_max_it", "-3"], ["-d_ksp_rtol", "1e"],
                  ["-u_ksp_rtol", "nan"], ["-u_snes_linesearch_type", "zz"],
                  ["-u_pc_factor_mat_solver_type", "nope"], ["-u_energy_linesearch", "maybe"],
                  ["-u_pc_rebuild_its", "x"], ["-u_ksp_tyep", "cg"], ["-nosuchoption"],
                  ["-u_snes_type", "newtonlsx"], ["-d_pc_type", "jacobi", "-d_ksp_type", "q"]]
MUTATIONS = ("flip", "truncate", "duplicate", "garbage")


def env() -> dict:
    from pfpetsc.studies.runner import env as child_env
    e = child_env()
    e["PYTHONPATH"] = REPO + os.pathsep + e.get("PYTHONPATH", "")
    return e


def python() -> str:
    venv = os.path.join(REPO, ".venv", "bin", "python")
    return venv if os.path.exists(venv) else sys.executable


def dotted_keys() -> list:
    keys = [f"{sec}.{k}" for sec, ks in S.SECTIONS.items() for k in ks]
    return keys + [f"materials.{m}.{k}" for m in S.BUILTIN_MATERIALS for k in S.MATERIAL_KEYS]


def near_miss(rng, key: str) -> str:
    """A typo of a key: a letter dropped, doubled or swapped, or a wrong section."""
    i = rng.randrange(len(key))
    return rng.choice([key[:i] + key[i + 1:], key[:i] + key[i] * 2 + key[i:],
                       key.replace(".", "_", 1), "nosection." + key.split(".")[-1]])


def mutate_bytes(rng, data: bytes, how: str) -> bytes:
    if not data:
        return b"\x00"
    if how == "truncate":
        return data[: rng.randrange(len(data))]
    if how == "flip":
        b = bytearray(data)
        for _ in range(rng.randint(1, 8)):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        return bytes(b)
    lines = data.split(b"\n")
    i = rng.randrange(len(lines))
    if how == "duplicate":
        lines.insert(i, lines[i])
    else:
        lines.insert(i, rng.choice([b"[[[", b"x = = 1", b"\xff\xfe", b"[geometry]",
                                    b"key = \"unterminated", b"= 3"]))
    return b"\n".join(lines)


def snapshot(folder: str) -> dict:
    """Every file of the folder with its size and time; the run's lock file aside (a run
    takes the lock before it finds what is wrong with the folder)."""
    if not os.path.isdir(folder):
        return {}
    out = {}
    for dirpath, _, files in os.walk(folder):
        for f in files:
            if f == ".pfpetsc.lock":
                continue
            p = os.path.join(dirpath, f)
            out[os.path.relpath(p, folder)] = (os.path.getsize(p), os.path.getmtime(p))
    return out


class Fuzzer:
    def __init__(self, work: str, rng: random.Random, timeout: float):
        self.work, self.rng, self.timeout = work, rng, timeout
        self.n = 0
        self.base_run = None

    def case_dir(self) -> str:
        self.n += 1
        d = os.path.join(self.work, f"case{self.n:03d}")
        os.makedirs(d)
        return d

    def cli(self, args, cwd):
        t = time.time()
        try:
            p = subprocess.run([python(), "-m", "pfpetsc.cli.main"] + args, cwd=cwd, env=env(),
                               capture_output=True, text=True, timeout=self.timeout)
            return p.returncode, p.stdout, p.stderr, time.time() - t
        except subprocess.TimeoutExpired as e:
            return None, "", (e.stderr or b"").decode(errors="replace") if isinstance(
                e.stderr, bytes) else (e.stderr or ""), time.time() - t

    # ---------------------------------------------------------------------------- cases
    def make_set(self, d):
        r = self.rng
        key = r.choice(dotted_keys())
        if r.random() < 0.3:
            key = near_miss(r, key)
        val = r.choice(BAD_VALUES)
        return ["run", "--out", "out"] + SMALL + ["--set", f"{key}={val}"], None, \
            f"--set {key}={val}"

    def make_toml(self, d):
        r = self.rng
        name = r.choice(["single-fiber", "single-fiber-at1", "single-fiber-half", "two-fibers"])
        text = open(os.path.join(REPO, "pfpetsc", "scenes", f"{name}.toml"), "rb").read()
        how = r.choice(MUTATIONS)
        with open(os.path.join(d, "s.toml"), "wb") as f:
            f.write(mutate_bytes(r, text, how))
        return ["run", "s.toml", "--out", "out"] + SMALL, None, f"{name}.toml {how}"

    def make_petsc(self, d):
        opts = list(self.rng.choice(PETSC_NONSENSE))
        return ["run", "--out", "out"] + SMALL + opts, None, " ".join(opts)

    def base(self):
        """A finished coarse run to restart from (made once)."""
        if self.base_run is None:
            d = os.path.join(self.work, "base")
            os.makedirs(d)
            code, _, err, _ = self.cli(["run", "--out", "r", "-q"] + SMALL, d)
            if code != 0:
                raise SystemExit(f"fuzz_cli: the base run failed:\n{err}")
            self.base_run = os.path.join(d, "r")
        return self.base_run

    def damage(self, path, how):
        """Rewrite the file at `path` with its bytes mutated by `how`."""
        with open(path, "rb") as f:
            data = f.read()
        with open(path, "wb") as f:
            f.write(mutate_bytes(self.rng, data, how))

    def make_checkpoint(self, d):
        out = os.path.join(d, "out")
        shutil.copytree(self.base(), out)
        how = self.rng.choice(("flip", "truncate"))
        self.damage(os.path.join(out, "checkpoint", "state.h5"), how)
        return ["run", "--out", "out", "--restart", "--set", "loading.max_strain=0.003"], \
            out, f"state.h5 {how}"

    def make_outputs(self, d):
        """A restart whose earlier outputs (history.csv, interface.csv, fields.h5) are
        damaged."""
        out = os.path.join(d, "out")
        shutil.copytree(self.base(), out)
        name = self.rng.choice(("history.csv", "interface.csv", "fields.h5"))
        how = self.rng.choice(MUTATIONS)
        self.damage(os.path.join(out, name), how)
        return ["run", "--out", "out", "--restart", "--set", "loading.max_strain=0.003"], \
            None, f"{name} {how}"

    def make_mesh(self, d):
        how = self.rng.choice(("flip", "truncate"))
        data = open(os.path.join(REPO, "meshes", "example_two_fibers.msh"), "rb").read()
        with open(os.path.join(d, "m.msh"), "wb") as f:
            f.write(mutate_bytes(self.rng, data, how))
        return ["run", "--out", "out", "--set", "geometry.kind=msh", "--set",
                "geometry.msh=m.msh", "--set", "loading.max_strain=0.002"], None, f"msh {how}"

    # ---------------------------------------------------------------------------- checks
    def run_case(self, kind: str) -> tuple:
        d = self.case_dir()
        args, existing, what = getattr(self, f"make_{kind}")(d)
        before = snapshot(existing) if existing else None
        code, out, err, dt = self.cli(args, d)
        problem = None
        if code is None:
            problem = f"no end within {self.timeout:g} s"
        elif "Traceback" in err or "Traceback" in out:
            problem = "traceback:\n" + err[-1500:]
        elif code == 2:
            errors = [ln for ln in err.splitlines() if ln.startswith("pfpetsc: error:")]
            other = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(
                ("pfpetsc: error:", "pfpetsc: warning:", "usage:"))]
            if not errors:
                problem = "exit 2 without a 'pfpetsc: error:' line:\n" + err[-1500:]
            elif other:
                problem = "exit 2 with more than error lines:\n" + "\n".join(other[:10])
            elif before is not None and snapshot(existing) != before:
                problem = "the earlier folder changed"
        elif code in (0, 1):
            if not os.path.isfile(os.path.join(d, "out", "summary.json")):
                problem = f"exit {code} without a summary.json:\n" + err[-1500:]
        else:
            problem = f"exit {code}:\n" + err[-1500:]
        return kind, what, code, dt, problem


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=60, help="number of cases (default 60)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--kinds", default="set,toml,petsc,checkpoint,outputs,mesh")
    ap.add_argument("--timeout", type=float, default=180.0, help="seconds per case")
    ap.add_argument("--work", default=None, help="work folder (default: a temporary one)")
    args = ap.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = [k for k in kinds if not hasattr(Fuzzer, f"make_{k}")]
    if unknown:
        ap.error(f"unknown kinds {unknown}")
    work = args.work or tempfile.mkdtemp(prefix="pfpetsc-fuzz-")
    fz = Fuzzer(work, random.Random(args.seed), args.timeout)
    bad = 0
    counts = {}
    t0 = time.time()
    for i in range(args.budget):
        kind = kinds[i % len(kinds)]
        kind, what, code, dt, problem = fz.run_case(kind)
        counts[(kind, code)] = counts.get((kind, code), 0) + 1
        flag = "ok " if problem is None else "BAD"
        print(f"{flag} {i + 1:3d} {kind:10s} exit {code!s:4s} {dt:6.1f} s  {what[:70]}",
              flush=True)
        if problem:
            bad += 1
            print("    " + re.sub(r"\n", "\n    ", problem), flush=True)
    print(f"{args.budget} cases in {time.time() - t0:.0f} s, {bad} misbehaved; by kind and "
          f"exit status: " + ", ".join(f"{k} {c}: {n}" for (k, c), n in sorted(
              counts.items(), key=lambda kv: (kv[0][0], str(kv[0][1])))))
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
