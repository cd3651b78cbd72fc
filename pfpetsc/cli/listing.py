"""The name-and-description listings of `pfpetsc scenes` and `pfpetsc studies`."""
from __future__ import annotations

from typing import Iterable, Optional, Tuple


def print_names(rows: Iterable[Tuple[str, str]], default: Optional[str] = None) -> None:
    """One line per (name, description), names padded to one column; `default` marked."""
    rows = list(rows)
    width = max((len(n) for n, _ in rows), default=0)
    for name, desc in rows:
        mark = " (default)" if name == default else ""
        print(f"{name:<{width}}  {desc}{mark}")
