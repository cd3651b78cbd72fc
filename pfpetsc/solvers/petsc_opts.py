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


def get_int(prefix: str, name: str, default: int, kind: str = "int") -> int:
    """-<prefix><name> as an integer (`kind` "non-negative int": >= 0)."""
    return _own(prefix, name, kind, default)


def get_real(prefix: str, name: str, default: float, kind: str = "positive real") -> float:
    """-<prefix><name> as a positive (or, with `kind` "non-negative real", a
    non-negative) real number."""
    return _own(prefix, name, kind, default)


# the options this module wrote, with the value as stored: a later solver of another size
# in the same process (tests, benchmarks) gets its own defaults, not the first one's
_written: dict = {}


def set_defaults(prefix: str, defaults: dict) -> None:
    """Put `defaults` in the options database under `prefix` unless given by the user
    (command line, scene, or code that set them): values this function wrote earlier are
    replaced by the new defaults, and those the new defaults lack are removed (a solver
    on a factor had left -d_ksp_norm_type unpreconditioned to the next, on Jacobi)."""
    opts = PETSc.Options()
    stale = [n for n in _written if n.startswith(prefix) and n[len(prefix):] not in defaults]
    for name in stale:
        if opts.hasName(name) and opts.getString(name) == _written[name]:
            opts.delValue(name)
        del _written[name]
    for key, val in defaults.items():
        name = prefix + key
        ours = name in _written and opts.hasName(name) and opts.getString(name) == _written[name]
        if ours or not opts.hasName(name):
            opts[name] = val
            _written[name] = opts.getString(name)


def user_given(prefix: str, key: str) -> bool:
    """Whether -<prefix><key> is in the options database and not one of our defaults."""
    opts = PETSc.Options()
    name = prefix + key
    if not opts.hasName(name):
        return False
    return not (name in _written and opts.getString(name) == _written[name])


def reason_name(enum_cls, reason: int) -> str:
    for k in dir(enum_cls):
        if not k.startswith("_") and getattr(enum_cls, k) == reason:
            return k
    return str(reason)


# ------------------------------------------------------------------- checking the options
# option-name endings whose value names a registered PETSc type (longest first)
_TYPE_OPTIONS = (("pc_factor_mat_solver_type", "Mat.SolverType", "solver package"),
                 ("snes_linesearch_type", None, "line search"),
                 ("ksp_type", "KSP.Type", "Krylov method"), ("pc_type", "PC.Type",
                                                             "preconditioner"),
                 ("snes_type", "SNES.Type", "nonlinear solver"),
                 ("tao_type", "TAO.Type", "TAO solver"))
_LINESEARCH_TYPES = ("basic", "bt", "l2", "cp", "nleqerr", "shell")
_INT_ENDINGS = ("_max_it", "_max_funcs", "_max_fail", "_restart", "_pc_rebuild_its",
                "_gmres_restart", "_max_linear_solve_fail")
_REAL_ENDINGS = ("_rtol", "_atol", "_stol", "_divtol", "_gatol", "_grtol", "_gttol",
                 "_threshold", "_damping", "_ksp_ew_rtol0")


def _types(path: str) -> list:
    obj = PETSc
    for part in path.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            return []
    return sorted({getattr(obj, a) for a in dir(obj) if not a.startswith("_")
                   and isinstance(getattr(obj, a), str)})


def option_value_problems(prefixes=own_options.PREFIXES) -> list:
    """Bad values of the solvers' PETSc options, one line each, before any solver reads
    them: unknown types (checked against PETSc's own type names) and numbers that do not
    parse where PETSc expects an integer or a real."""
    import difflib
    opts = PETSc.Options()
    problems = []
    for name, value in sorted(opts.getAll().items()):
        if not name.startswith(tuple(prefixes)):
            continue
        value = str(value)
        for ending, path, what in _TYPE_OPTIONS:
            if name.endswith(ending):
                allowed = list(_LINESEARCH_TYPES) if path is None else _types(path)
                if allowed and value not in allowed:
                    near = difflib.get_close_matches(value, allowed, n=1)
                    hint = f" (did you mean {near[0]}?)" if near else ""
                    problems.append(f"-{name} {value}: unknown {what}{hint}; allowed: "
                                    f"{', '.join(allowed)}")
                break
        else:
            kind = "int" if name.endswith(_INT_ENDINGS) else \
                "real" if name.endswith(_REAL_ENDINGS) else None
            if kind is not None:
                try:
                    x = opts.getInt(name) if kind == "int" else opts.getReal(name)
                except PETSc.Error:
                    problems.append(f"-{name} {value!r}: not {'an integer' if kind == 'int' else 'a number'}")
                    continue
                if x != x:    # PETSc reads "nan" as a real, and no tolerance means it
                    problems.append(f"-{name} {value!r}: not a number (NaN); expected a "
                                    "finite number")
    return problems


def _library():
    """The PETSc shared library this process uses (for the calls petsc4py 3.18 lacks),
    found in the process's memory map; None where that does not work."""
    import ctypes
    try:
        with open("/proc/self/maps") as f:
            paths = {ln.split()[-1] for ln in f if "libpetsc" in ln and ".so" in ln}
    except OSError:
        return None
    for p in sorted(paths):
        try:
            lib = ctypes.CDLL(p)
            lib.PetscOptionsUsed
            return lib
        except (OSError, AttributeError):
            continue
    return None


def unused_options() -> list:
    """[(option, the closest option that was used or None)] for every option in the
    database that nothing has read (PETSc's -options_left, asked for by the program): a
    typo like -u_ksp_tyep, or an option of a solver this run does not have."""
    import ctypes
    import difflib
    lib = _library()
    if lib is None:
        return []
    f = lib.PetscOptionsUsed
    f.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    names = list(PETSc.Options().getAll())
    used, unused = [], []
    for name in names:
        flag = ctypes.c_int(0)
        if f(None, name.encode(), ctypes.byref(flag)) != 0:
            return []
        (used if flag.value else unused).append(name)
    # options PETSc reads only at the end (-log_view) or that pfpetsc itself set
    ignore = ("log_view", "options_left", "malloc_debug", "help")
    known = used + list(own_options.own_names())
    return [(n, (difflib.get_close_matches(n, known, n=1) or [None])[0]) for n in unused
            if n not in ignore and not (n in _written and PETSc.Options().getString(n) ==
                                        _written[n])]
