"""Snapshots in the GADGET HDF5 layout, read back by yt, pynbody, h5py and `treesph.io.load`."""
from treesph.io.snapshot import Snapshot, load, load_yt, write_snapshot

__all__ = ["Snapshot", "load", "load_yt", "write_snapshot"]
