"""Defaults in code, overridable from the scene and the command line (PETSc options)."""
from __future__ import annotations

from petsc4py import PETSc

from . import own_options


class SolverError(RuntimeError):
    """A sub-solver did not converge; the stepping layer cuts the step and retries."""

    def __init__(self, what: str, reason, detail: str = ""):
        self.what = what
        self.reason = reason
        super().__init__(f"{what} did not converge (reason {reason}){': ' + detail if detail else ''}")


OptionError = own_options.OptionError


def _own(prefix: str, name: str, kind: str, default):
    opts = PETSc.Options(prefix)
    if not opts.hasName(name):
        return default
    raw = opts.getString(name, "")
    try:
        return own_options.parse(kind, raw)
    except ValueError as e:
        raise OptionError(f"-{prefix}{name} {raw!r}: {e}") from None


def get_bool(prefix: str, name: str, default: bool) -> bool:
    """-<prefix><name> as a bool (PETSc's spellings; given without a value: true)."""
    return _own(prefix, name, "bool", default)


def get_int(prefix: str, name: str, default: int) -> int:
    """-<prefix><name> as an integer."""
    return _own(prefix, name, "int", default)


# the options this module wrote, with the value as stored: a later solver of another size
# in the same process (tests, benchmarks) gets its own defaults, not the first one's
_written: dict = {}


def set_defaults(prefix: str, defaults: dict) -> None:
    """Put `defaults` in the options database under `prefix` unless given by the user
    (command line, scene, or code that set them): values this function wrote earlier are
    replaced by the new defaults."""
    opts = PETSc.Options()
    for key, val in defaults.items():
        name = prefix + key
        ours = name in _written and opts.hasName(name) and opts.getString(name) == _written[name]
        if ours or not opts.hasName(name):
            opts[name] = val
            _written[name] = opts.getString(name)


def reason_name(enum_cls, reason: int) -> str:
    for k in dir(enum_cls):
        if not k.startswith("_") and getattr(enum_cls, k) == reason:
            return k
    return str(reason)
