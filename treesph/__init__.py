"""treesph: a parallel hashed oct-tree SPH code.

The public API (modelled on REBOUND's small object API):

* ``Simulation.from_scene(path)``, ``sim.run()``, ``sim.particles``: a run of a scene file;
* ``load(snapshot)``: a snapshot (one file or a multi-file set) with its header, units and
  particles;
* ``Tree(pos, mass, box=None)``: multipole gravity (TreePM in a periodic box) and neighbour
  lists on the hashed oct-tree; ``direct_gravity`` is the reference;
* ``SceneError`` (a scene or argument that cannot run, raised before anything runs) and
  ``RunError`` (a run that cannot go on; its last snapshot stays on disk).

Importing treesph never starts MPI; `Simulation` and `load` are imported on first use.
"""
from treesph.errors import RunError
from treesph.gravity import direct_gravity
from treesph.schema import SceneError
from treesph.tree import Tree

__version__ = "0.1.0"
__all__ = ["Simulation", "load", "Tree", "direct_gravity", "SceneError", "RunError", "__version__"]


def __getattr__(name):
    # the run and the reader pull in astropy and h5py: only when asked for
    if name == "Simulation":
        from treesph.simulation import Simulation

        return Simulation
    if name == "load":
        from treesph.io.snapshot import load

        return load
    raise AttributeError(f"module 'treesph' has no attribute {name!r}")
