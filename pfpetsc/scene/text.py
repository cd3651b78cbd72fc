"""Message and TOML text helpers of the scene layer (stdlib only).

`fmt` shows a value as the user would write it in TOML; `toml_value`/`toml_key` write
scene.toml; `close` and `unknown_key` make the "did you mean" hints.
"""
from __future__ import annotations

import difflib
import json
import math
import re
from typing import Any, Dict, Iterable, List, Sequence

from . import schema as S

SECTION_ORDER = ("geometry", "mesh", "materials", "interface", "model", "loading",
                 "solver", "output")
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")

# Formatting helpers
def fmt(v: Any) -> str:
    """A value as the user would write it in TOML (for messages)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        s = json.dumps(v, ensure_ascii=False)
    elif isinstance(v, float):
        s = repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    elif isinstance(v, int):
        s = repr(v)
    elif isinstance(v, dict):
        s = "{" + ", ".join(f"{k} = {fmt(x)}" for k, x in v.items()) + "}"
    elif isinstance(v, list):
        s = "[" + ", ".join(fmt(x) for x in v) + "]"
    else:
        s = str(v)
    return s if len(s) <= 80 else s[:77] + "..."


def toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return toml_str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as a TOML value")


def toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else toml_str(k)


def close(word: str, candidates: Iterable[str], n: int = 3, cutoff: float = 0.6) -> List[str]:
    """Close matches, case-insensitive (so "e" finds "E")."""
    by_lower: Dict[str, str] = {}
    for c in candidates:
        by_lower.setdefault(c.lower(), c)
    hits = difflib.get_close_matches(word.lower(), list(by_lower), n=n, cutoff=cutoff)
    return [by_lower[h] for h in hits]


def elsewhere(key: str) -> List[str]:
    """Dotted names of the same key in other sections (a key in the wrong table)."""
    hits = [f"{sec}.{key}" for sec, keys in S.SECTIONS.items() if key in keys]
    if key in S.MATERIAL_KEYS:
        hits.append(f"materials.matrix.{key}")
    if key in S.TOP_KEYS:
        hits.append(key)
    return hits


def unknown_key(parent: str, key: str, value: Any, allowed: Sequence[str],
                 what: str = "key") -> str:
    full = f"{parent}.{key}" if parent else key
    if isinstance(value, dict):      # a whole table: its contents would be noise
        head = f"{full}: unknown {'table' if parent else 'section'}"
    else:
        head = f"{full} = {fmt(value)}: unknown {what}"
    prefix = f"{parent}." if parent else ""
    # The same name in another table first: a key in the wrong section is
    # the likelier mistake than a typo of a different key.
    sugg = [s for s in elsewhere(key) if s != full]
    sugg += [prefix + s for s in close(key, allowed) if prefix + s not in sugg]
    sugg = sugg[:3]
    if sugg:
        return f"{head}; did you mean {' or '.join(sugg)}?"
    return f"{head}; allowed: {', '.join(prefix + a for a in allowed)}"


def unit(key: S.Key) -> str:
    return f" ({key.unit})" if key.unit and key.unit != "-" else ""



def petsc_words(table) -> List[str]:
    """A [solver.petsc] table as command-line words for PETSc: true or "" give the bare
    flag -name, false gives "-name false"."""
    args: List[str] = []
    for k, v in table.items():
        args.append(f"-{k}")
        if v is True or v == "":
            continue
        args.append("false" if v is False else repr(v) if isinstance(v, float) else str(v))
    return args
