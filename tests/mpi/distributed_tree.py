"""Run under mpiexec: distributed gravity and neighbours against the serial tree on rank 0.

    mpiexec -n 2 python tests/mpi/distributed_tree.py [N] [criterion]

Prints one JSON line per check on rank 0 and exits non-zero on failure.
"""
import json
import sys

import numpy as np
from mpi4py import MPI

from treesph import Tree
from treesph.parallel.mpi import install_abort_hook
from treesph.parallel.tree import DistributedTree

comm = MPI.COMM_WORLD
install_abort_hook(comm)
n = int(sys.argv[1]) if len(sys.argv) > 1 else 20000
rng = np.random.default_rng(42)
x = rng.uniform(0, 1, n)
r = 1 / np.sqrt(x ** (-2 / 3) - 1)
v = rng.normal(size=(n, 3))
pos = r[:, None] * v / np.linalg.norm(v, axis=1)[:, None]
mass = rng.uniform(0.5, 1.5, n) / n
eps = rng.uniform(0.0, 0.01, n)
ids = np.arange(n)
# each rank starts from an arbitrary share, not a spatial one
mine = rng.permutation(n)[comm.rank::comm.size]
failures = []


def gather(ids_local, values):
    all_ids = comm.gather(ids_local, root=0)
    all_values = comm.gather(values, root=0)
    if comm.rank:
        return None
    ids_all = np.concatenate(all_ids)
    out = np.empty((n,) + values.shape[1:])
    out[ids_all] = np.concatenate(all_values)
    return out


for criterion, kwargs in (("bh", {"theta": 0.6}), ("sw", {"tolerance": 1e-3}), ("bh", {"theta": 0.0})):
    dt = DistributedTree(comm, pos[mine], mass[mine], ids[mine], fields={"eps": eps[mine]})
    acc, pot = dt.gravity(softening=dt.fields["eps"], criterion=criterion, **kwargs)
    acc_all = gather(dt.ids, acc)
    pot_all = gather(dt.ids, pot)
    if comm.rank == 0:
        ref_tree = Tree(pos, mass)
        acc_s, pot_s = ref_tree.gravity(softening=eps, criterion=criterion, **kwargs)
        rel = np.linalg.norm(acc_all - acc_s, axis=1) / np.linalg.norm(acc_s, axis=1)
        prel = np.abs(pot_all / pot_s - 1)
        result = {"check": f"gravity {criterion} {kwargs}", "ranks": comm.size, "max_rel_acc": float(rel.max()),
                  "max_rel_pot": float(prel.max()), "bitwise": bool(np.array_equal(acc_all, acc_s)),
                  "essential_cells_rank0": int(dt.stats["essential_cells"]),
                  "essential_particles_rank0": int(dt.stats["essential_particles"]),
                  "imbalance": dt.domains.imbalance}
        print(json.dumps(result), flush=True)
        if rel.max() > 1e-12 or prel.max() > 1e-12:
            failures.append(result["check"])

# a rebuild from particles already owned and in key order (nothing moves): the caller's arrays --
# here a strided mass -- are copied, not shared, and the forces are the first build's to the bit
dt = DistributedTree(comm, pos[mine], mass[mine], ids[mine], fields={"eps": eps[mine]})
acc_first, _ = dt.gravity(softening=dt.fields["eps"], criterion="bh", theta=0.6)
pos_owned = dt.pos.copy()
strided_mass = np.stack([dt.mass, dt.mass], axis=1)[:, 0]
again = DistributedTree(comm, pos_owned, strided_mass, dt.ids.copy(), fields={"eps": dt.fields["eps"]})
pos_owned += 1.0                          # the caller's array changes; the tree's copy must not
acc_again, _ = again.gravity(softening=again.fields["eps"], criterion="bh", theta=0.6)
same = bool(np.array_equal(again.ids, dt.ids) and np.array_equal(acc_again, acc_first))
same = comm.allreduce(same, op=MPI.LAND)
if comm.rank == 0:
    result = {"check": "gravity rebuild of owned particles", "ranks": comm.size, "bitwise": same,
              "max_rel_acc": 0.0, "max_rel_pot": 0.0, "essential_particles_rank0": int(again.stats["essential_particles"])}
    print(json.dumps(result), flush=True)
    if not same:
        failures.append(result["check"])

# individual time steps: only the active particles' groups walk (and mark essential cells); their
# forces stay those of everyone's walk, bit for bit
dt = DistributedTree(comm, pos[mine], mass[mine], ids[mine], fields={"eps": eps[mine]})
acc_full, pot_full = dt.gravity(softening=dt.fields["eps"], criterion="sw", tolerance=1e-3)
active = (dt.ids % 997 == 0) | (np.linalg.norm(dt.pos, axis=1) < 0.3)     # a core and a few strays
acc_part, pot_part = dt.gravity(softening=dt.fields["eps"], criterion="sw", tolerance=1e-3,
                                reference_acceleration=acc_full, active=active)
essential_part = dt.stats["essential_cells"]
acc_ref, pot_ref = dt.gravity(softening=dt.fields["eps"], criterion="sw", tolerance=1e-3,
                              reference_acceleration=acc_full)
same = bool(np.array_equal(acc_part[active], acc_ref[active]) and np.array_equal(pot_part[active], pot_ref[active])
            and not acc_part[~active].any())
same = comm.allreduce(same, op=MPI.LAND)
if comm.rank == 0:
    result = {"check": "gravity active subset", "ranks": comm.size, "bitwise": same,
              "essential_cells_rank0": int(essential_part), "essential_cells_all_active": int(dt.stats["essential_cells"]),
              "max_rel_acc": 0.0, "max_rel_pot": 0.0, "essential_particles_rank0": int(dt.stats["essential_particles"])}
    print(json.dumps(result), flush=True)
    if not same:
        failures.append(result["check"])

# neighbour lists: gather and symmetric, open and periodic
for box, mode in ((None, "gather"), (None, "symmetric"), (1.0, "symmetric")):
    p = np.mod(pos * 0.1 + 0.5, 1.0) if box else pos
    radius = 0.02 + 0.02 * rng.uniform(size=n) if box else 0.1 * (1 + np.linalg.norm(pos, axis=1)) ** 1.5
    dt = DistributedTree(comm, p[mine], mass[mine], ids[mine], box=box, fields={"radius": radius[mine]})
    off, nb_ids = dt.neighbors(dt.fields["radius"], mode=mode)
    rows = comm.gather((dt.ids, off, nb_ids), root=0)
    if comm.rank == 0:
        off_s, idx_s = Tree(p, mass, box=box).neighbors(radius, mode=mode)
        bad = 0
        for ids_r, off_r, nb_r in rows:
            for k, i in enumerate(ids_r):
                if set(nb_r[off_r[k]:off_r[k + 1]].tolist()) != set(idx_s[off_s[i]:off_s[i + 1]].tolist()):
                    bad += 1
        result = {"check": f"neighbours box={box} {mode}", "ranks": comm.size, "rows_differing": bad,
                  "pairs": int(idx_s.size)}
        print(json.dumps(result), flush=True)
        if bad:
            failures.append(result["check"])

if comm.rank == 0 and failures:
    print("FAILED: " + "; ".join(failures), flush=True)
    comm.Abort(1)
