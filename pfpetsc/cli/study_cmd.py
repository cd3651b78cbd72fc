"""`pfpetsc study` and `pfpetsc studies`: a sweep of ordinary runs (pfpetsc/studies).

    pfpetsc study STUDY --out DIR [-j N] [--np K] [--set key=value ...] [--resume] [--slurm]
    pfpetsc study --collect DIR
    pfpetsc studies

The study and every run's scene are validated before anything runs or is written (bad
input: one `pfpetsc: error:` line per problem, exit 2). The runs are subprocesses; this
command itself starts no PETSc.
"""
from __future__ import annotations

import os
from pathlib import Path

from pfpetsc.cli.listing import print_names


def add_parsers(sub, epilog) -> dict:
    p = sub.add_parser("study", help="run a study (a sweep of runs)", allow_abbrev=False,
                       description="Run a study: a base scene and the keys it varies, every "
                                   "run an ordinary run folder in DIR/runs/<id>/.",
                       epilog=epilog)
    p.add_argument("study", nargs="?", metavar="STUDY",
                   help="built-in study name (pfpetsc studies) or a study .toml file")
    p.add_argument("--out", metavar="DIR", help="study folder")
    p.add_argument("-j", "--jobs", type=int, default=1, metavar="N",
                   help="runs side by side (default 1)")
    p.add_argument("--np", type=int, default=1, metavar="K",
                   help="MPI ranks of each run (default 1)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key in every run (after the study's own)")
    p.add_argument("--resume", action="store_true",
                   help="skip finished runs, continue unfinished ones from their checkpoints")
    p.add_argument("--slurm", action="store_true",
                   help="write a SLURM job array (DIR/study.sbatch) and its collect step "
                        "instead of running")
    p.add_argument("--collect", metavar="DIR",
                   help="only (re)write DIR's study.csv, study.md and figures")
    q = sub.add_parser("studies", help="list the built-in studies", allow_abbrev=False,
                       description="List the built-in studies.")
    return {"study": p, "studies": q}


def cmd_studies(args, petsc, InputError, rank) -> int:
    if petsc:
        raise InputError(f"unrecognized argument {petsc[0]!r} (studies takes no options)")
    from pfpetsc.studies.spec import list_studies
    if rank == 0:
        print_names(list_studies())
    return 0


def _problems(args, out):
    problems = []
    if args.jobs < 1:
        problems.append(f"-j {args.jobs}: must be an integer >= 1")
    if args.np < 1:
        problems.append(f"--np {args.np}: must be an integer >= 1")
    if out.exists() and not out.is_dir():
        problems.append(f"--out {args.out}: exists and is not a folder")
    elif args.resume and not (out / "study.json").is_file():
        problems.append(f"--resume: no study to resume in --out {args.out} (no study.json)")
    elif not args.resume and out.is_dir() and any(out.iterdir()):
        problems.append(f"--out {args.out}: folder exists and is not empty (use --resume to "
                        "continue its study, or another folder)")
    return problems


def cmd_study(args, petsc, InputError, rank) -> int:
    from pfpetsc.studies import runner
    from pfpetsc.studies.collect import collect
    from pfpetsc.studies.spec import StudyError, check_runs, load_study
    if args.collect:
        d = Path(os.path.abspath(args.collect))
        if not (d / "study.json").is_file():
            raise InputError(f"--collect {args.collect}: not a study folder (no study.json)")
        return 0 if collect(d) == 0 else 1
    if not args.study or not args.out:
        raise InputError("study needs STUDY and --out DIR (or --collect DIR)")
    out = Path(os.path.abspath(os.path.expanduser(args.out)))
    try:
        study = load_study(args.study)
    except StudyError as e:
        raise InputError(e.problems) from None
    problems = _problems(args, out) + check_runs(study, args.set)
    from pfpetsc.solvers.own_options import check
    problems += check(list(petsc))
    if problems:
        raise InputError(problems)
    args_list = runner.write_plan(study, out, args.set, petsc)
    if args.slurm:
        paths = runner.write_slurm(study, out, args_list, args.np)
        print(f"study: wrote {', '.join(str(p) for p in paths)}; submit with: bash "
              f"{paths[-1]}")
        return 0
    failed = runner.run_all(study, out, args_list, args.jobs, args.np, args.resume)
    missing = collect(out)
    return 0 if failed == 0 and missing == 0 else 1
