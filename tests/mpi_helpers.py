"""Starting `mpiexec -n 2` from pytest."""
import json
import os
import pathlib
import shutil
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def mpiexec():
    """The mpiexec of this Python's environment (the PyPI MPICH wheel puts it in bin/)."""
    here = pathlib.Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else shutil.which("mpiexec")


def run_mpi(args, ranks=2, timeout=600):
    env = dict(os.environ)
    # Open MPI refuses root without these; MPICH ignores them
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    cmd = [mpiexec(), "-n", str(ranks), sys.executable] + [str(a) for a in args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


def json_lines(text):
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]
