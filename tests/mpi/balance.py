"""Run under mpiexec -n 2: a strongly clustered distribution ends within the imbalance threshold.

Prints a JSON line: the imbalance of the measured work (gravity interactions of
the last evaluation) before and after rebalancing.
"""
import json

import numpy as np
from mpi4py import MPI

from treesph.parallel.decomposition import Domains
from treesph.parallel.mpi import install_abort_hook
from treesph.parallel.tree import DistributedTree

comm = MPI.COMM_WORLD
install_abort_hook(comm)
rng = np.random.default_rng(3)
n = 40000
# two clusters of very different concentration plus a thin background
r = np.concatenate([0.001 * rng.standard_cauchy(n // 2), 0.2 * rng.normal(size=n // 4),
                    rng.uniform(-5, 5, n - n // 2 - n // 4)])
v = rng.normal(size=(n, 3))
pos = np.abs(r)[:, None] * v / np.linalg.norm(v, axis=1)[:, None]
pos[n // 2: n // 2 + n // 4] += 1.0
pos = np.clip(pos, -5, 5)
mass = np.full(n, 1.0 / n)
ids = np.arange(n)
mine = ids % comm.size == comm.rank
domains = Domains(comm.size, threshold=0.1)
# first decomposition balances particle counts (no work measured yet)
dt = DistributedTree(comm, pos[mine], mass[mine], ids[mine], domains=domains)
dt.gravity(theta=0.5, softening=1e-3)
work = dt.stats["work"]
total = comm.allreduce(work.sum())
imbalance_before = comm.allreduce(work.sum(), op=MPI.MAX) / (total / comm.size) - 1
# the next decomposition sees the measured work and rebalances
dt2 = DistributedTree(comm, dt.pos, dt.mass, dt.ids, domains=domains, work=work)
dt2.gravity(theta=0.5, softening=1e-3)
work2 = dt2.stats["work"]
total2 = comm.allreduce(work2.sum())
imbalance_after = comm.allreduce(work2.sum(), op=MPI.MAX) / (total2 / comm.size) - 1
if comm.rank == 0:
    print(json.dumps({"imbalance_before": imbalance_before, "imbalance_after": imbalance_after,
                      "predicted": domains.imbalance, "rebalances": domains.rebalances}), flush=True)
