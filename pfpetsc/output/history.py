"""history.csv: one row per accepted step, written by rank 0 and flushed every row."""
from __future__ import annotations

import csv
import os

COLUMNS = ["step", "delta_x", "strain_x", "stress_x", "strain_y", "stress_y", "strain_xy",
           "stress_xy",
           "energy_elastic", "energy_interface_stored", "energy_bulk_fracture",
           "energy_interface_dissipated", "external_work", "nonvariational_work",
           "energy_balance_error",
           "step_balance_error", "unstable", "staggered", "newton", "linear", "damage_its",
           "failure_passes", "broken_new", "broken_fraction", "max_damage", "increment",
           "retries", "converged", "wall_time_s", "onset_strain", "onset_located"]


def read_history(path) -> list[dict]:
    """Rows of a history.csv as dicts of floats (empty cells -> None)."""
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows.append({k: (float(v) if v not in ("", None) else None) for k, v in r.items()})
    return rows


def kept_rows(path, resume_step: int, columns) -> list:
    """The rows up to `resume_step` of an existing CSV of a run (a restart continues it);
    ValueError naming the file and the line when it is damaged."""
    if not os.path.isfile(path):
        return []
    kept = []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            absent = [c for c in columns if c not in (reader.fieldnames or [])]
            if reader.fieldnames is None or "step" not in reader.fieldnames or absent:
                raise ValueError(f"its header lacks {', '.join(absent) or 'step'}")
            for r in reader:
                missing = [c for c in columns if r.get(c) is None and c in reader.fieldnames]
                if missing or None in r:
                    raise ValueError(f"line {reader.line_num} has "
                                     f"{'too few' if missing else 'too many'} fields")
                step = int(float(r["step"]))
                if step <= resume_step:
                    kept.append(r)
    except (ValueError, UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"{path}: damaged ({e}); a restart cannot continue it (start the "
                         f"run again, or remove the file to continue without its earlier "
                         f"rows)") from None
    return kept


def continued_csv(path, columns, kept):
    """Open `path` anew for a run's CSV of rows `columns`: header, then the `kept` rows of a
    restarted run (kept_rows). Returns (file, csv.writer), flushed."""
    f = open(path, "w", newline="")
    w = csv.writer(f)
    w.writerow(columns)
    for r in kept:
        w.writerow([r[c] for c in columns])
    f.flush()
    return f, w


class HistoryWriter:
    def __init__(self, path, rank: int, resume_step: int | None = None):
        """`resume_step`: keep the rows up to that step of an existing file (restart)."""
        self.rank = rank
        self.f = None
        if rank != 0:
            return
        kept = kept_rows(path, resume_step, COLUMNS[:2]) if resume_step is not None else []
        self.f = open(path, "w", newline="")
        self.w = csv.DictWriter(self.f, fieldnames=COLUMNS, extrasaction="ignore")
        self.w.writeheader()
        for r in kept:
            self.w.writerow(r)
        self.f.flush()

    def __call__(self, row: dict) -> None:
        if self.f:
            self.w.writerow({k: _fmt(row.get(k)) for k in COLUMNS})
            self.f.flush()

    def close(self) -> None:
        if self.f:
            self.f.close()
            self.f = None


def _fmt(v):
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return repr(v)
    return v
