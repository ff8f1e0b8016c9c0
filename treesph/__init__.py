"""treesph: a parallel hashed oct-tree SPH code.

The small public API (modelled on REBOUND's): ``Tree(pos, mass)`` for
multipole gravity and neighbour lists, ``direct_gravity`` as the reference.
Importing treesph never starts MPI.
"""
from treesph.tree import Tree
from treesph.gravity import direct_gravity

__version__ = "0.1.0"
__all__ = ["Tree", "direct_gravity", "__version__"]
