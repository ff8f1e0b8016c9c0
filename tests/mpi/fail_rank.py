"""Run under mpiexec -n 2: a failure on one rank must stop every rank (never hang).

    mpiexec -n 2 python tests/mpi/fail_rank.py nan OUTDIR    # a NaN on rank 1: a RunError on all ranks
    mpiexec -n 2 python tests/mpi/fail_rank.py raise OUTDIR  # an uncaught exception on rank 1: abort
"""
import pathlib
import sys

from mpi4py import MPI

from treesph.errors import RunError
from treesph.parallel.mpi import install_abort_hook
from treesph.simulation import Simulation

comm = MPI.COMM_WORLD
install_abort_hook(comm)
mode, out = sys.argv[1], sys.argv[2]
runs = pathlib.Path(__file__).resolve().parents[2] / "runs"
sim = Simulation.from_scene(runs / "sod_3d.toml", comm=comm, quiet=True, initial_conditions={"n_left": 32},
                            run={"output_dir": out})
sim.run(until=0.05)
if comm.rank == 1:
    if mode == "raise":
        raise ValueError("deliberate failure on rank 1")
    sim.particles.u_half[3] = float("nan")
try:
    sim.run()
except RunError as exc:
    print(f"rank {comm.rank} stopped: {exc}", flush=True)
    sys.exit(3)
print(f"rank {comm.rank} finished without noticing", flush=True)
