"""Under mpiexec -n N: the distributed FFT and the Zeldovich random field against one rank.

Every rank builds its share collectively; rank 0 gathers the shares and compares them, bit for
bit, with the 1-rank build it makes alone afterwards (and the FFT with numpy's of the whole grid).
Prints one JSON line per check."""
import json
import pathlib
import sys

import numpy as np
from mpi4py import MPI

from treesph.config import load_scene
from treesph.parallel.comm import Communicator
from treesph.parallel.fft import SlabFFT
from treesph.scenes import zeldovich

RUNS = pathlib.Path(__file__).resolve().parents[2] / "runs"
comm = Communicator(MPI.COMM_WORLD)
checks = []

for dim, n in ((2, 13), (3, 8), (3, 5), (3, 2), (1, 11)):
    rng = np.random.default_rng(dim * 100 + n)
    grid = rng.normal(size=(n,) * dim)             # the same numbers on every rank
    fft = SlabFFT(n, dim, comm)
    block = fft.forward(grid[slice(*fft.planes)])
    back = fft.inverse(block)
    blocks = MPI.COMM_WORLD.gather(block, root=0)
    backs = MPI.COMM_WORLD.gather(back, root=0)
    if comm.rank == 0:
        whole_k = np.concatenate(blocks, axis=1) if dim > 1 else blocks[0]
        checks.append({"check": f"fft {dim}D n={n}",
                       "forward_bitwise": bool(np.array_equal(whole_k, np.fft.rfftn(grid))),
                       "inverse_bitwise": bool(np.array_equal(np.concatenate(backs, axis=0),
                                                              np.fft.irfftn(np.fft.rfftn(grid), s=grid.shape, axes=range(dim))))})

FIELDS = ("pos", "vel", "mass", "rho", "u", "h", "ptype")
for scene_file, sets in (("hdm_2d.toml", ["initial_conditions.n_per_axis=17"]),
                         ("pancake_3d.toml", ["initial_conditions.n_per_axis=9", "initial_conditions.delta_rms=0.05"])):
    scene = load_scene(RUNS / scene_file, sets=sets)
    mine, _, _ = zeldovich.build(scene, share=(comm.rank, comm.size), comm=comm)
    shares = MPI.COMM_WORLD.gather({name: getattr(mine, name) for name in FIELDS + ("ids",)}, root=0)
    if comm.rank == 0:
        serial, _, _ = zeldovich.build(scene, comm=Communicator(None))
        ids = np.concatenate([s["ids"] for s in shares])
        order = np.argsort(ids)
        differing = [name for name in FIELDS
                     if not np.array_equal(np.concatenate([s[name] for s in shares])[order], getattr(serial, name))]
        checks.append({"check": f"zeldovich {scene_file}", "ids": bool(np.array_equal(ids[order], serial.ids)),
                       "n": int(serial.n), "rank_counts": [len(s["ids"]) for s in shares],
                       "differing": differing})

if comm.rank == 0:
    for c in checks:
        print(json.dumps(c))
sys.stdout.flush()
