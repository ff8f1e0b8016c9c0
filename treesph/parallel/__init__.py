"""MPI: decomposition along the space-filling curve, the distributed tree (gravity with a
locally essential tree, neighbour search with halos), and collective helpers.

Nothing here imports mpi4py at `import treesph`; a communicator is handed in by
the caller (`treesph run` takes ``MPI.COMM_WORLD``).
"""
