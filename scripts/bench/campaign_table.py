#!/usr/bin/env python
"""The tables of a scaling campaign (scripts/slurm/scaling_campaign.sh): strong and weak
scaling from the run folders ``<dir>/strong-np<R><tag>`` and ``<dir>/weak-np<R><tag>``.

    python scripts/bench/campaign_table.py results/scaling [--tag _gamg] [--md out.md]

Per run (summary.json, history.csv): cells (triangles + cohesive cells) and cells per
rank, time per staggered iteration over the load steps after the first (the first holds
the set-up), the set-up + first step, Newton and Krylov iterations per Newton step (the
preconditioner's robustness across rank counts), and the peak memory (summary.json
"memory": the ranks' sum, and per cell). Strong scaling: speed-up and parallel efficiency
against the smallest rank count present. Weak scaling: efficiency
t(R0) / t(R) scaled by the cells per rank, (t(R0) / c(R0)) / (t(R) / c(R)), with c the
cells per rank. Runs that failed or are missing are listed, not left out silently.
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


def collect(folder: str, tag: str) -> dict:
    """{mode: [row, ...]} sorted by ranks; a row without "t_stag_s" is a failed run."""
    pat = re.compile(rf"^(strong|weak)-np(\d+){re.escape(tag)}$")
    out = {"strong": [], "weak": []}
    for name in sorted(os.listdir(folder)):
        m = pat.match(name)
        path = os.path.join(folder, name)
        if not m or not os.path.isdir(path):
            continue
        res = {}
        cli_runs._read_results(res, path, folder, name)
        row = {"run": name, "ranks": int(m.group(2))}
        row.update(measure({"summary": res.get("summary"), "history": res.get("history")}))
        s = res.get("summary") or {}
        mem = s.get("memory") or {}
        row["mem_mib"] = mem.get("peak_rss_mib_all_ranks")
        row["kib_per_cell"] = mem.get("kib_per_cell")
        row["completed"] = bool(s.get("completed"))
        if row.get("cells"):
            row["cells"] += int((s.get("mesh") or {}).get("cohesive_cells") or 0)
            row["cells_per_rank"] = row["cells"] / row["ranks"]
        out[m.group(1)].append(row)
    for rows in out.values():
        rows.sort(key=lambda r: r["ranks"])
    return out


def add_scaling(rows: list, mode: str) -> None:
    ok = [r for r in rows if r.get("completed") and r.get("t_stag_s")]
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
        ("efficiency", "efficiency", "{:.2f}"), ("newton", "Newton", "{}"),
        ("linear_per_newton", "Krylov/Newton", "{}"), ("mem_mib", "memory [MiB]", "{:.0f}"),
        ("kib_per_cell", "KiB/cell", "{:.2f}")]


def table(rows: list, mode: str) -> str:
    cols = [c for c in COLS if not (mode == "weak" and c[0] == "speedup")]
    lines = ["| " + " | ".join(c[1] for c in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        if not (r.get("completed") and r.get("t_stag_s")):
            continue
        lines.append("| " + " | ".join("-" if r.get(k) is None else f.format(r[k])
                                       for k, _, f in cols) + " |")
    bad = [r["run"] for r in rows if not (r.get("completed") and r.get("t_stag_s"))]
    if bad:
        lines += ["", "Not completed (no summary.json, stopped early, or one step only): "
                  + ", ".join(bad)]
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
