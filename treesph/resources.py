"""What this machine can hold: available memory (the cgroup limit included) against a run's need.

A run that cannot fit should say so before anything is allocated, with the estimate, rather than
die of an allocation error or an out-of-memory kill after minutes of work.
"""
import os

from treesph.schema import SceneError

#: measured peak resident memory of a running 3D SPH + tree-gravity run, per particle (docs/mpi.md),
#: rounded up: the particle state, the tree, neighbour lists and temporaries
BYTES_PER_PARTICLE = 2000


def available_memory():
    """Bytes this process may still use: MemAvailable, capped by a cgroup (v2 or v1) limit."""
    available = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    available = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    for path, used in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                       ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            text = open(path).read().strip()
            if text == "max":
                continue
            limit = int(text) - int(open(used).read().strip())
            available = limit if available is None else min(available, limit)
        except (OSError, ValueError):
            continue
    if available is None and hasattr(os, "sysconf"):
        available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    return available


def check_memory(n_particles, key, bytes_per_particle=BYTES_PER_PARTICLE, ranks=1):
    """SceneError naming `key` when n_particles cannot fit in this machine's available memory."""
    need = n_particles * bytes_per_particle / ranks
    have = available_memory()
    if have is not None and need > have:
        raise SceneError(f"{key} = {n_particles:,}: the run needs about {need / 2 ** 30:.1f} GiB "
                         f"({bytes_per_particle} bytes per particle{f' over {ranks} ranks' if ranks > 1 else ''}) "
                         f"and this machine has {have / 2 ** 30:.1f} GiB available; use fewer particles or more "
                         "nodes")
