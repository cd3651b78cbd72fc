"""Running the command line as a user does, in a child process: shared by the tests that
drive `python -m pfpetsc.cli.main` (tests/conftest.py puts this folder on sys.path)."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COARSE = ["--set", "mesh.h_fine=0.004", "--set", "mesh.h_coarse=0.02"]


def env():
    """The studies' child environment, with this checkout first on the path."""
    from pfpetsc.studies.runner import env as child_env
    e = child_env()
    e["PYTHONPATH"] = ROOT + os.pathsep + e.get("PYTHONPATH", "")
    return e


def cli(args, cwd, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "pfpetsc.cli.main"] + list(args), cwd=cwd,
                          env=env(), capture_output=True, text=True, timeout=timeout, **kw)
