"""The whole fault audit (analysis/fault_audit.py) as a test: every case must end in a clear error or
a checked correct run, none BAD.  Its fast classes are in test_faults.py; this one takes ~10 minutes
(repeated SIGKILLs, 32^3 restarts, mpiexec -n 2), so it carries the `slow` marker."""
import pathlib
import subprocess
import sys

import pytest

AUDIT = pathlib.Path(__file__).resolve().parents[1] / "analysis" / "fault_audit.py"


@pytest.mark.slow
def test_the_fault_audit_finds_nothing_bad():
    res = subprocess.run([sys.executable, str(AUDIT)], capture_output=True, text=True, timeout=3600, check=False)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert " 0 bad" in res.stdout, res.stdout[-4000:]
    # the repeated SIGKILL case must have run all its kills, some of them during a write
    line = next(row for row in res.stdout.splitlines() if row.startswith("sigkill_at_random_points_during_writes"))
    assert " ok 12 kills" in line, line

