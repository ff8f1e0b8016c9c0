"""Run under mpiexec -n 2: a stop request between outputs (as a signal handler sets it) writes one
checkpoint; prints its path and steps as JSON.

    mpiexec -n 2 python tests/mpi/checkpoint_midway.py SCENE OUTDIR TIME [--set key=value ...]
"""
import json
import pathlib
import sys

from mpi4py import MPI

from treesph.parallel.mpi import install_abort_hook
from treesph.simulation import Simulation

comm = MPI.COMM_WORLD
install_abort_hook(comm)
scene, out, at = sys.argv[1], sys.argv[2], float(sys.argv[3])
sets = [a for a in sys.argv[4:] if a != "--set"]
runs = pathlib.Path(__file__).resolve().parents[2] / "runs"
sim = Simulation.from_scene(runs / scene, comm=comm, quiet=True, sets=sets, run={"output_dir": out})
sim.run(until=at)
requested = sim.step_number
sim.stop_request = "SIGTERM"
sim.run()
if comm.rank == 0:
    print(json.dumps({"requested": requested, "checkpoint_step": sim.step_number,
                      "checkpoint": str(sim.checkpoint_path)}), flush=True)
