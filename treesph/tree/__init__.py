"""The Warren-Salmon hashed oct-tree: Morton keys, hash table of cells, neighbour search."""
from treesph.tree.api import Tree

__all__ = ["Tree"]
