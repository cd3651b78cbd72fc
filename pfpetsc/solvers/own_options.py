"""pfpetsc's own PETSc-style options: read by pfpetsc, not by PETSc, so PETSc cannot check them.

No PETSc import here: the command line checks these options before PETSc starts and before
anything is written (`check`), and the solvers read them with the same parsing
(`petsc_opts.get_bool` / `get_int` / `get_real`).
"""
from __future__ import annotations

import re

class OptionError(ValueError):
    """One of these options has a value of the wrong kind."""


# option name after the solver prefix -> kind
OWN = {"energy_linesearch": "bool", "pc_rebuild_its": "int", "atol_rel": "positive real",
       "pc_switch": "bool", "forcing": "non-negative real"}
PREFIXES = ("u_", "d_")
# options of one solver only (an option of the other prefix is reported as unused)
OWN_U = {"direct_limit": "non-negative int", "tangent_rtol": "non-negative real",
         "affine_probe": "bool"}


def own_names() -> dict:
    """Every own option with its prefix -> its kind."""
    out = {p + k: kind for p in PREFIXES for k, kind in OWN.items()}
    out.update({"u_" + k: kind for k, kind in OWN_U.items()})
    return out

_TRUE = {"", "1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}
_OPTION = re.compile(r"^-[A-Za-z_]")


def parse(kind: str, raw: str | None):
    """The value of an option of `kind` given as `raw` (None: given without a value);
    ValueError with what is allowed otherwise."""
    val = "" if raw is None else str(raw).strip()
    if kind == "bool":
        if val.lower() in _TRUE | _FALSE:
            return val.lower() in _TRUE
        raise ValueError("expected true or false")
    if kind in ("positive real", "non-negative real"):
        what = "a positive number" if kind == "positive real" else "a number >= 0"
        try:
            x = float(val)
        except ValueError:
            raise ValueError(f"expected {what}") from None
        low_ok = x > 0.0 if kind == "positive real" else x >= 0.0
        if not (low_ok and x < float("inf")):
            raise ValueError(f"expected {what}")
        return x
    what = "an integer >= 0" if kind == "non-negative int" else "an integer"
    try:
        n = int(val)
    except ValueError:
        raise ValueError(f"expected {what}") from None
    if kind == "non-negative int" and n < 0:
        raise ValueError(f"expected {what}")
    return n


def check(args: list) -> list:
    """Problems with pfpetsc's own options among PETSc-style `args` (e.g. the command
    line's and the scene's [solver.petsc] ones), one line each."""
    own = own_names()
    problems = []
    for i, tok in enumerate(args):
        name = str(tok)[1:] if str(tok).startswith("-") else None
        if name not in own:
            continue
        nxt = args[i + 1] if i + 1 < len(args) else None
        raw = None if nxt is None or _OPTION.match(str(nxt)) else str(nxt)
        try:
            parse(own[name], raw)
        except ValueError as e:
            problems.append(f"-{name} {raw!r}: {e}")
    return problems
