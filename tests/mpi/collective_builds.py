"""Under mpiexec -n N: the collective builds against one rank -- the distributed FFT and the
Zeldovich random field, the distributed sort by key, the ball of points ranked by radius and the
stretch-mapped star and Evrard sphere made from it.

Every rank builds its share collectively; rank 0 gathers the shares and compares them, bit for
bit, with the 1-rank build it makes alone afterwards (the FFT with numpy's of the whole grid, the
sort with numpy's lexsort).  Prints one JSON line per check."""
import json
import pathlib
import sys

import numpy as np
from mpi4py import MPI

from treesph.config import load_scene
from treesph.parallel.comm import Communicator
from treesph.parallel.fft import SlabFFT
from treesph.parallel.sort import sorted_share
from treesph.scenes import ball, evrard, star, zeldovich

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

# the sort: keys with many ties (a few distinct values), a subset kept, rows of unequal counts
rng = np.random.default_rng(7 + comm.rank)
n_mine = 50 + 37 * comm.rank
keys = rng.integers(0, 6, n_mine) * 0.25
index = rng.permutation(10 ** 6)[:n_mine] * comm.size + comm.rank        # unique over ranks
every = MPI.COMM_WORLD.allgather((keys, index))
all_keys = np.concatenate([k for k, _ in every])
all_index = np.concatenate([i for _, i in every])
for count in (None, 41, len(all_keys)):
    got = sorted_share(keys, index, np.stack([keys, index.astype(float)], axis=1), comm, count)
    shares = MPI.COMM_WORLD.gather(got, root=0)
    if comm.rank == 0:
        order = np.lexsort((all_index, all_keys))[:count]
        whole_index = np.concatenate([s[1] for s in shares])
        whole_payload = np.concatenate([s[2] for s in shares])
        total = len(order)
        checks.append({"check": f"sort count={count}", "order": bool(np.array_equal(whole_index, all_index[order])),
                       "payload": bool(np.array_equal(whole_payload[:, 1], all_index[order].astype(float))),
                       "blocks": [len(s[1]) for s in shares] == [total * (r + 1) // comm.size - total * r // comm.size
                                                                  for r in range(comm.size)],
                       "total": all(s[3] == total for s in shares)})

# the ball from each kind of candidate (a stand-in glass: any points of the unit cube)
unit = np.random.default_rng(3).uniform(0.0, 1.0, (500, 3))
for start in ("glass", "random", "lattice"):
    points, first, total = ball.unit_ball_share(1500, start, 4, unit, (comm.rank, comm.size), comm)
    shares = MPI.COMM_WORLD.gather((points, first, total), root=0)
    if comm.rank == 0:
        alone, _, alone_total = ball.unit_ball_share(1500, start, 4, unit, comm=Communicator(None))
        whole = np.concatenate([s[0] for s in shares])
        checks.append({"check": f"ball {start}", "bitwise": bool(np.array_equal(whole, alone)),
                       "firsts": [s[1] for s in shares] == [alone_total * r // comm.size for r in range(comm.size)],
                       "n": int(alone_total)})

FIELDS = ("pos", "vel", "mass", "rho", "u", "h", "ptype")
BUILDS = ((zeldovich, "hdm_2d.toml", ["initial_conditions.n_per_axis=17"]),
          # more ranks than planes (under -n 3): a rank without planes still takes part in the transforms
          (zeldovich, "hdm_2d.toml", ["initial_conditions.n_per_axis=2"]),
          (zeldovich, "pancake_3d.toml", ["initial_conditions.n_per_axis=9", "initial_conditions.delta_rms=0.05"]),
          (star, "star_relax.toml", ["initial_conditions.n_particles=700", "initial_conditions.start=random"]),
          (star, "star_relax.toml", ["initial_conditions.n_particles=700", "initial_conditions.start=lattice"]),
          (evrard, "evrard_3d.toml", ["initial_conditions.n_particles=900", "initial_conditions.arrangement=random"]))
for generator, scene_file, sets in BUILDS:
    scene = load_scene(RUNS / scene_file, sets=sets)
    mine, _, _ = generator.build(scene, share=(comm.rank, comm.size), comm=comm)
    shares = MPI.COMM_WORLD.gather({name: getattr(mine, name) for name in FIELDS + ("ids",)}, root=0)
    if comm.rank == 0:
        serial, _, _ = generator.build(scene, comm=Communicator(None))
        ids = np.concatenate([s["ids"] for s in shares])
        order = np.argsort(ids)
        differing = [name for name in FIELDS
                     if not np.array_equal(np.concatenate([s[name] for s in shares])[order], getattr(serial, name))]
        checks.append({"check": f"{generator.__name__.split('.')[-1]} {scene_file} {sets[-1]}", "ids": bool(np.array_equal(ids[order], serial.ids)),
                       "n": int(serial.n), "rank_counts": [len(s["ids"]) for s in shares],
                       "differing": differing})

if comm.rank == 0:
    for c in checks:
        print(json.dumps(c))
sys.stdout.flush()
