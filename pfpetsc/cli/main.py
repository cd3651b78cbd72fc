"""The ``pfpetsc`` command line.

    pfpetsc run [SCENE] --out DIR [--set k=v ...] [--restart] [--force] [-q|-v] [PETSc options]
    pfpetsc mesh [SCENE] --out DIR [--set k=v ...] [--json] [--force] [PETSc options]
    pfpetsc scenes
    pfpetsc report DIR [PETSc options]
    pfpetsc ffm [SCENE] [--set k=v ...] [--bond B] [--json] [--out FILE [--force]] [PETSc options]
    pfpetsc study STUDY --out DIR [-j N] [--np K] [--set k=v ...] [--resume] [--slurm]
    pfpetsc studies

Everything the user typed is checked before PETSc is imported: bad input
costs one Python start-up, prints ``pfpetsc: error: ...`` lines, exits with
status 2 and writes nothing.  Only then is PETSc initialised with the
options (the scene's [solver.petsc] first, the command line's after, so the
command line wins) and the numerical modules imported.

This module must not import petsc4py, numpy or any numerical pfpetsc module
at import time.
"""
from __future__ import annotations

import argparse
import difflib
import os
import re
import sys
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

from pfpetsc.cli import ffm_cmd, run_folder, study_cmd
from pfpetsc.cli.listing import print_names

PROG = "pfpetsc"
EXIT_INPUT = 2
# The scene a run folder holds (written by the run as Scene.to_toml()); a
# --restart without SCENE continues with it.
SAVED_SCENE = "scene.toml"

# Rank of this process under mpirun, from the launcher's environment: mpi4py
# is not imported before validation (that would initialise MPI).  Every rank
# validates the same input identically, so all exit together; only rank 0
# prints.
_RANK_VARS = ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK", "MV2_COMM_WORLD_RANK",
              "SLURM_PROCID")


def launcher_rank() -> int:
    for var in _RANK_VARS:
        v = os.environ.get(var, "").strip()
        if v.isdigit():
            return int(v)
    return 0


_RANK = 0


class InputError(Exception):
    """Bad user input: printed as ``pfpetsc: error:`` lines, exit status 2."""

    def __init__(self, lines, usage: Optional[str] = None):
        self.lines = [lines] if isinstance(lines, str) else list(lines)
        self.usage = usage
        super().__init__("\n".join(self.lines))


class _Parser(argparse.ArgumentParser):
    def error(self, message):           # argparse would print and exit itself
        raise InputError(message, usage=self.format_usage())

    def _print_message(self, message, file=None):
        if _RANK == 0:                   # --help once, not once per rank
            super()._print_message(message, file)


# --------------------------------------------------------------------------
# PETSc options on the command line
_PETSC_NAME = re.compile(r"^-[A-Za-z][A-Za-z0-9_]*$")
_OWN_SHORT = re.compile(r"^-[hqv]+$")      # our own short flags (-q, -v, -h)


def _looks_like_option(tok: str) -> bool:
    # "-1", "-0.5", "-.5" are values (negative numbers), not options.
    return len(tok) > 1 and tok[0] == "-" and (tok[1].isalpha() or tok[1] == "-")


def split_petsc_args(argv: Sequence[str]) -> Tuple[List[str], List[str]]:
    """Separate PETSc-style options (``-name [value]``, single dash) from
    pfpetsc's own arguments.

    Done before argparse sees the words: argparse would read ``-vec_view``
    as ``-v`` plus junk, and the value in ``-u_ksp_type cg`` as the SCENE.
    A word after a PETSc option name is its value unless it looks like an
    option itself -- the rule PETSc applies, so PETSc options go last.
    """
    ours: List[str] = []
    petsc: List[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            ours.extend(argv[i:])
            break
        if _PETSC_NAME.match(tok) and len(tok) > 2 and not _OWN_SHORT.match(tok):
            petsc.append(tok)
            if i + 1 < len(argv) and not _looks_like_option(argv[i + 1]):
                petsc.append(argv[i + 1])
                i += 1
        else:
            ours.append(tok)
        i += 1
    return ours, petsc


def _check_petsc_values(petsc: Sequence[str]) -> None:
    """A scene name right after a PETSc option would silently become the
    option's value (and the default scene would run): refuse instead."""
    from pfpetsc.scene import builtin_names
    names = set(builtin_names())
    for opt, val in zip(petsc, petsc[1:]):
        if _PETSC_NAME.match(opt) and not _PETSC_NAME.match(val) and (
                val.endswith(".toml") or val in names):
            raise InputError(f"{val!r} follows the PETSc option {opt} and would be taken as "
                             f"its value; put the scene before PETSc options")


# --------------------------------------------------------------------------
def build_parser() -> Tuple[_Parser, dict]:
    from pfpetsc import __version__

    top = _Parser(prog=PROG, allow_abbrev=False,
                  description="Phase-field + cohesive-zone fracture of fibers in a polymer "
                              "matrix (2D plane strain, PETSc).",
                  epilog="See docs/scenes.md for the scene keys.  PETSc options (single "
                         "dash, e.g. -u_ksp_type cg -log_view) may follow run, mesh, report, "
                         "ffm and study.")
    top.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND")
    subs = {}

    def scene_args(p):
        p.add_argument("scene", nargs="?", metavar="SCENE",
                       help="built-in scene name or .toml file (default: single-fiber)")
        p.add_argument("--out", required=True, metavar="DIR", help="output folder")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scene key, e.g. --set materials.matrix.l=0.0018 "
                            "(repeatable)")
        p.add_argument("--force", action="store_true",
                       help="use DIR even if it exists and is not empty")

    epilog = ("Other single-dash options are PETSc options, passed on to PETSc after the "
              "scene's [solver.petsc] table (so they win), e.g. -u_ksp_type cg -log_view.")
    p = sub.add_parser("run", help="run a scene", allow_abbrev=False, epilog=epilog,
                       description="Mesh and run a scene, writing results to DIR.")
    scene_args(p)
    p.add_argument("--restart", action="store_true",
                   help="continue the run in DIR from DIR/checkpoint (without SCENE: with "
                        "DIR/scene.toml when it exists)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true",
                   help="print only errors (and why a run stopped before its end)")
    g.add_argument("-v", "--verbose", action="store_true", help="print solver details")
    subs["run"] = p

    p = sub.add_parser("mesh", help="only build the mesh of a scene", allow_abbrev=False,
                       epilog=epilog,
                       description="Build (and check) the mesh of a scene, writing it to DIR.")
    scene_args(p)
    p.add_argument("--json", action="store_true", help="also write the mesh summary as JSON")
    subs["mesh"] = p

    p = sub.add_parser("scenes", help="list the built-in scenes", allow_abbrev=False,
                       description="List the built-in scenes.")
    subs["scenes"] = p

    p = sub.add_parser("report", help="re-make plots and summary of a finished run",
                       allow_abbrev=False, epilog=epilog,
                       description="Re-make the plots and the summary of a run folder.")
    p.add_argument("dir", metavar="DIR", help="run folder (with summary.json/history.csv)")
    p.add_argument("--tile", type=int, default=1, metavar="K",
                   help="periodic cells: also draw the damage maps of the K x K tiling "
                        "(damage_<event>_KxK.png)")
    subs["report"] = p
    subs["ffm"] = ffm_cmd.add_parser(sub, epilog)
    subs.update(study_cmd.add_parsers(sub, epilog))
    return top, subs


def _unrecognized(extras: Sequence[str], parser: argparse.ArgumentParser) -> InputError:
    own = [s for a in parser._actions for s in a.option_strings]
    lines = []
    for tok in extras:
        near = difflib.get_close_matches(tok, own, n=1, cutoff=0.6) if tok.startswith("-") \
            else []
        hint = f" (did you mean {near[0]}?)" if near else ""
        lines.append(f"unrecognized argument {tok!r}{hint}")
    return InputError(lines, usage=parser.format_usage())


# --------------------------------------------------------------------------
def _load(scene_arg, overrides) -> Tuple[object, List[str]]:
    from pfpetsc.scene import SceneError, load_scene
    try:
        return load_scene(scene_arg, overrides), []
    except SceneError as e:
        return None, e.problems


def _start(scene, problems, petsc, verbosity: int = 1) -> None:
    """Every input problem at once (exit 2, before PETSc starts), else the scene's warnings
    and PETSc started with the scene's and the command line's options."""
    if problems:
        raise InputError(problems)
    _warn(scene, verbosity)
    _init_petsc(scene, petsc)


def _warn(scene, verbosity: int = 1) -> None:
    if verbosity > 0 and _RANK == 0:
        for w in scene.warnings:
            print(f"{PROG}: warning: {w}", file=sys.stderr)


def _init_petsc(scene, petsc: Sequence[str]) -> None:
    """Initialise PETSc with the scene's options, then the command line's
    (PETSc keeps the last value of an option given twice)."""
    args = (scene.petsc_args() if scene is not None else []) + list(petsc)
    import petsc4py
    petsc4py.init([sys.argv[0]] + args)


def _own_option_problems(scene, petsc: Sequence[str]) -> list:
    """pfpetsc's own PETSc-style options (PETSc does not know them) checked up front."""
    from pfpetsc.solvers.own_options import check
    return check((scene.petsc_args() if scene is not None else []) + list(petsc))


def _numerics(call):
    """Run a numerical entry point; its input errors become exit status 2."""
    from pfpetsc.scene import SceneError
    try:
        rc = call()
    except Exception as exc:
        try:
            from pfpetsc.mesh.meshdata import MeshError
        except ImportError:                 # pragma: no cover
            MeshError = SceneError
        from pfpetsc.solvers.own_options import OptionError
        known = (SceneError, MeshError, OptionError)
        if "pfpetsc.output.xdmf" in sys.modules:
            # a run folder whose files cannot be read or written (a damaged fields.h5 on
            # a restart, a full disk): one line, not a traceback
            known += (sys.modules["pfpetsc.output.xdmf"].OutputError,)
        if isinstance(exc, known):
            raise InputError(str(exc).splitlines() or [type(exc).__name__]) from None
        raise
    return 0 if rc is None else int(rc)


def _cmd_run(args, petsc) -> int:
    problems = []
    if args.restart and args.force:
        problems.append("--restart and --force cannot be used together (--restart continues "
                        "the run in --out, --force starts a new one there)")
    restart = args.restart and not args.force
    out, out_problems = run_folder.out_dir_problems(args.out, args.force, restart, "run")
    problems += out_problems
    saved = out / SAVED_SCENE
    if restart and not out_problems:
        err = run_folder.checkpoint_problem(out)
        problems += [err] if err else []
    # a restart continues with the run's own scene, not the default one
    scene_arg = str(saved) if restart and args.scene is None and saved.is_file() else args.scene
    scene, more = _load(scene_arg, args.set)
    problems = more + problems + _own_option_problems(scene, petsc)
    if restart and scene is not None and saved.is_file():
        before, err = _load(str(saved), [])
        problems += err or run_folder.restart_problems(before.data, scene.data)
    verbosity = 0 if args.quiet else (2 if args.verbose else 1)
    _start(scene, problems, petsc, verbosity)

    def call():
        from pfpetsc.post.report import PlotsObserver
        from pfpetsc.problem.run import run_scene
        from pfpetsc.scene.params import Params
        _check_option_values()
        _take_folder(out, clear=bool(args.force))
        try:
            return run_scene(Params.from_scene(scene), out, restart=bool(args.restart),
                             verbosity=verbosity, extra_observers=[PlotsObserver()])
        finally:
            run_folder.unlock(out)
    return _numerics(call)


def _check_option_values() -> None:
    """Bad values of the solvers' PETSc options (an unknown type, a number that does not
    parse): one line each and exit 2, before any solver reads them and before anything is
    written."""
    from pfpetsc.solvers.petsc_opts import option_value_problems
    problems = option_value_problems()
    if problems:
        raise InputError(problems)


def _take_folder(out, clear: bool = False) -> None:
    """After PETSc started, before anything is written: rank 0 takes the folder's lock and,
    with --force, removes an earlier run's outputs; every rank raises the same InputError
    when the folder is in use."""
    from mpi4py import MPI
    err = None
    if MPI.COMM_WORLD.Get_rank() == 0:
        err = run_folder.lock(out)
        if err is None and clear:
            run_folder.clear_outputs(out)
    err = MPI.COMM_WORLD.bcast(err, root=0)
    if err:
        raise InputError(err)


def _mesh_command():
    from pfpetsc.problem.mesh_job import mesh_command
    return mesh_command


def _cmd_mesh(args, petsc) -> int:
    scene, problems = _load(args.scene, args.set)
    out, more = run_folder.out_dir_problems(args.out, args.force, False, "mesh")
    _start(scene, problems + more, petsc)

    def call():
        from pfpetsc.scene.params import Params
        _check_option_values()
        _take_folder(out)
        try:
            return _mesh_command()(Params.from_scene(scene), out, write_json=bool(args.json))
        finally:
            run_folder.unlock(out)
    return _numerics(call)


def _cmd_scenes(args, petsc) -> int:
    if petsc:
        raise InputError(f"unrecognized argument {petsc[0]!r} (scenes takes no options)")
    from pfpetsc.scene import DEFAULT_SCENE, list_scenes
    if _RANK == 0:
        print_names(list_scenes(), default=DEFAULT_SCENE)
    return 0


def _cmd_report(args, petsc) -> int:
    d = Path(os.path.abspath(os.path.expanduser(args.dir)))
    if not d.is_dir():
        raise InputError(f"report {args.dir}: no such folder")
    if not ((d / "summary.json").is_file() or (d / "history.csv").is_file()):
        raise InputError(f"report {args.dir}: not a pfpetsc run folder (no summary.json or "
                         f"history.csv)")
    if not 1 <= args.tile <= 8:
        raise InputError(f"report --tile {args.tile}: allowed: an integer from 1 to 8")
    _init_petsc(None, petsc)

    def call():
        from pfpetsc.post.report import make_report
        return make_report(d, tile=args.tile)
    return _numerics(call)


def _cmd_ffm(args, petsc) -> int:
    scene, problems = _load(args.scene, args.set)
    out, more = ffm_cmd.out_problems(args)
    _start(scene, problems + more + _own_option_problems(scene, petsc), petsc)

    def call():
        from pfpetsc.scene.params import Params
        from pfpetsc.studies.ffm import ffm_command
        _check_option_values()
        return ffm_command(Params.from_scene(scene), as_json=bool(args.json), out=out,
                           bond=args.bond)
    return _numerics(call)


def _cmd_study(args, petsc) -> int:
    return study_cmd.cmd_study(args, petsc, InputError, _RANK)


def _cmd_studies(args, petsc) -> int:
    return study_cmd.cmd_studies(args, petsc, InputError, _RANK)


_COMMANDS = {"run": _cmd_run, "mesh": _cmd_mesh, "scenes": _cmd_scenes, "report": _cmd_report,
             "ffm": _cmd_ffm, "study": _cmd_study, "studies": _cmd_studies}


def _print_error(err: InputError) -> None:
    if _RANK != 0:
        return
    if err.usage:
        sys.stderr.write(err.usage)
    for line in err.lines:
        print(f"{PROG}: error: {line}", file=sys.stderr)


def main(argv: Optional[Sequence[str]] = None) -> int:
    global _RANK
    _RANK = launcher_rank()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        ours, petsc = split_petsc_args(argv)
        parser, subs = build_parser()
        args, extras = parser.parse_known_args(ours)
        if args.command is None:
            raise InputError(f"missing command (one of {', '.join(_COMMANDS)})",
                             usage=parser.format_usage())
        if extras:
            raise _unrecognized(extras, subs[args.command])
        _check_petsc_values(petsc)
        return _COMMANDS[args.command](args, petsc)
    except InputError as err:
        _print_error(err)
        return EXIT_INPUT
    except KeyboardInterrupt:
        if _RANK == 0:
            print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except Exception:
        _abort_other_ranks()
        raise


def _abort_other_ranks() -> None:
    """An unexpected error on one rank would leave the others waiting in their next
    collective for ever (a SLURM job burning its whole allocation): print this rank's
    traceback and abort the whole MPI job."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is None or not mpi.Is_initialized() or mpi.Is_finalized() or \
            mpi.COMM_WORLD.Get_size() == 1:
        return
    import traceback
    rank = mpi.COMM_WORLD.Get_rank()
    sys.stderr.write(f"{PROG}: rank {rank}: unexpected error, aborting all ranks\n"
                     + "".join(traceback.format_exc()))
    sys.stderr.flush()
    mpi.COMM_WORLD.Abort(1)


if __name__ == "__main__":
    sys.exit(main())
