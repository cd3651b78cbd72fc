#!/usr/bin/env python
"""The tables of a scaling campaign (scripts/slurm/scaling_campaign.sh): strong and weak
scaling from the run folders ``<dir>/strong-np<R><tag>`` and ``<dir>/weak-np<R><tag>``.

    python scripts/bench/campaign_table.py results/scaling [--tag _gamg] [--md out.md]

Per run (summary.json, history.csv): cells (triangles + cohesive cells) and cells per
rank; the time per staggered iteration over the load steps after the first (the first
holds the set-up); the set-up + first step; Newton iterations (the run's total) and
Krylov iterations per Newton step (the preconditioner's robustness across rank counts);
the peak memory (summary.json "memory": the largest rank's, which sizes the memory per
task, the ranks' sum, and the sum per cell). Strong scaling: speed-up and parallel
efficiency against the smallest rank count present. Weak scaling: the efficiency
(t(R0) / c(R0)) / (t(R) / c(R)), t the time per staggered iteration and c the cells per
rank. Runs that failed, stopped early or left only their job log are listed, not left
out silently.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cli_runs  # noqa: E402
from scaling import measure  # noqa: E402


def usable(row: dict) -> bool:
    """A completed run with a time per staggered iteration (two steps or more)."""
    return bool(row.get("completed") and row.get("t_stag_s"))


def collect(folder: str, tag: str) -> dict:
    """{mode: [row, ...]} sorted by ranks. A run whose job left only its log
    (``<run>.out``, no folder: it failed before pfpetsc started) is a row too, unusable."""
    pat = re.compile(rf"^(strong|weak)-np(\d+){re.escape(tag)}(\.out)?$")
    out = {"strong": {}, "weak": {}}
    for name in sorted(os.listdir(folder)):
        m = pat.match(name)
        if not m:
            continue
        run = name[:-4] if m.group(3) else name
        path = os.path.join(folder, run)
        rows = out[m.group(1)]
        if run in rows or (m.group(3) and os.path.isdir(path)):
            continue
        row = {"run": run, "ranks": int(m.group(2))}
        if os.path.isdir(path):
            res = cli_runs.read_run(path)
            row.update(measure(res))
            s = res["summary"] or {}
            mem = s.get("memory") or {}
            row["mem_mib"] = mem.get("peak_rss_mib_all_ranks")
            row["mem_max_rank_mib"] = mem.get("peak_rss_mib_max_rank")
            row["kib_per_cell"] = mem.get("kib_per_cell")
            row["completed"] = bool(s.get("completed"))
            if row.get("cells"):
                row["cells"] += int(row.get("cohesive_cells") or 0)
                row["cells_per_rank"] = row["cells"] / row["ranks"]
        rows[run] = row
    return {mode: sorted(rows.values(), key=lambda r: r["ranks"]) for mode, rows in out.items()}


def add_scaling(rows: list, mode: str) -> None:
    ok = [r for r in rows if usable(r)]
    if not ok:
        return
    b = ok[0]
    for r in ok:
        if mode == "strong":
            r["speedup"] = b["t_stag_s"] / r["t_stag_s"]
            r["efficiency"] = r["speedup"] * b["ranks"] / r["ranks"]
        else:
            r["efficiency"] = (b["t_stag_s"] / b["cells_per_rank"]) / \
                (r["t_stag_s"] / r["cells_per_rank"])


COLS = [("ranks", "ranks", "{}"), ("cells", "cells", "{}"),
        ("cells_per_rank", "cells/rank", "{:.0f}"), ("dofs", "unknowns", "{}"),
        ("t_step1_s", "set-up + step 1 [s]", "{:.3g}"),
        ("t_stag_s", "per staggered it. [s]", "{:.3g}"), ("speedup", "speed-up", "{:.2f}"),
        ("efficiency", "efficiency", "{:.2f}"), ("newton", "Newton (run)", "{}"),
        ("linear_per_newton", "Krylov/Newton", "{}"),
        ("mem_max_rank_mib", "memory, largest rank [MiB]", "{:.0f}"),
        ("mem_mib", "memory, all ranks [MiB]", "{:.0f}"), ("kib_per_cell", "KiB/cell", "{:.2f}")]


def table(rows: list, mode: str) -> str:
    cols = [c for c in COLS if not (mode == "weak" and c[0] == "speedup")]
    lines = ["| " + " | ".join(c[1] for c in cols) + " |", "|" + "---|" * len(cols)]
    for r in filter(usable, rows):
        lines.append("| " + " | ".join("-" if r.get(k) is None else f.format(r[k])
                                       for k, _, f in cols) + " |")
    bad = [r["run"] for r in rows if not usable(r)]
    if bad:
        lines += ["", "Not completed (no folder, no summary.json, stopped early, or one step "
                  "only; see <run>.out): " + ", ".join(bad)]
    sizes = {r["cells"] for r in filter(usable, rows)}
    if mode == "strong" and len(sizes) > 1:
        lines += ["", "**Warning:** the strong-scaling runs have different meshes "
                  f"({sorted(sizes)} cells): the folder mixes two problems (use another TAG "
                  "or OUT)."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("--tag", default="", help="the campaign's TAG (run folder suffix)")
    ap.add_argument("--md", default=None, help="also write the tables to this file")
    a = ap.parse_args(argv)
    if not os.path.isdir(a.folder):
        print(f"campaign_table: {a.folder}: no such folder", file=sys.stderr)
        return 2
    runs = collect(a.folder, a.tag)
    if not runs["strong"] and not runs["weak"]:
        print(f"campaign_table: no strong-np<R>{a.tag} or weak-np<R>{a.tag} run folders "
              f"in {a.folder}", file=sys.stderr)
        return 2
    parts = [f"Scaling campaign {a.folder}{' (' + a.tag + ')' if a.tag else ''}, "
             f"tables made {time.strftime('%Y-%m-%d %H:%M')}"]
    for mode in ("strong", "weak"):
        if runs[mode]:
            add_scaling(runs[mode], mode)
            parts += ["", f"## {mode.capitalize()} scaling", "", table(runs[mode], mode)]
    text = "\n".join(parts) + "\n"
    print(text, end="")
    if a.md:
        with open(a.md, "w") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
