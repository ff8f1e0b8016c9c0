"""Distributed tree on 2 ranks against the serial tree (mpiexec -n 2 started from pytest)."""
import pytest

from mpi_helpers import ROOT, json_lines, mpiexec, run_mpi

pytestmark = pytest.mark.mpi


def test_mpiexec_is_installed():
    assert mpiexec(), "mpiexec not found: the test extra installs mpich from PyPI"


def test_distributed_gravity_and_neighbours_equal_serial():
    res = run_mpi([ROOT / "tests" / "mpi" / "distributed_tree.py", 20000])
    assert res.returncode == 0, res.stdout + res.stderr
    results = json_lines(res.stdout)
    gravity = [r for r in results if r["check"].startswith("gravity")]
    neighbours = [r for r in results if r["check"].startswith("neighbours")]
    assert len(gravity) == 5 and len(neighbours) == 3
    for r in gravity:
        # the same opening decisions on the same numbers: equal to the last bit (asked: 1e-12)
        assert r["max_rel_acc"] <= 1e-12 and r["max_rel_pot"] <= 1e-12, r
        assert r["bitwise"], r
        assert r["essential_particles_rank0"] > 0
    subset = gravity[-1]
    assert subset["check"] == "gravity active subset", subset
    assert subset["essential_cells_rank0"] < subset["essential_cells_all_active"], subset   # fewer cells sent
    for r in neighbours:
        assert r["rows_differing"] == 0, r
