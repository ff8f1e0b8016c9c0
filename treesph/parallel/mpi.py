"""Collective helpers over mpi4py, and the abort-on-exception hook.

Everything that crosses ranks goes through these few functions (numpy arrays,
the buffer interface of mpi4py), so the distributed engine assumes no shared
memory: the same code runs across nodes.
"""
import functools
import sys
import time
import traceback

import numpy as np

#: seconds spent inside the collective helpers below (communication, including waiting)
timers = {"communication": 0.0}


def _timed(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            timers["communication"] += time.perf_counter() - t0
    return wrapper


def world():
    from mpi4py import MPI

    return MPI.COMM_WORLD


def install_abort_hook(comm):
    """An uncaught exception on any rank prints its traceback and aborts every rank.

    Without it one failing rank leaves the others waiting in a collective
    forever (a plain ``mpiexec python script.py`` hangs).
    """
    if comm.size == 1:
        return

    def hook(kind, value, tb):
        sys.stderr.write(f"treesph: rank {comm.rank} of {comm.size} failed:\n")
        traceback.print_exception(kind, value, tb, file=sys.stderr)
        sys.stderr.flush()
        sys.stdout.flush()
        comm.Abort(1)

    sys.excepthook = hook


def _mpi():
    from mpi4py import MPI

    return MPI


@_timed
def allreduce(comm, array, op="sum"):
    """Element-wise reduction of a numpy array over all ranks (a new array)."""
    MPI = _mpi()
    a = np.ascontiguousarray(array)
    out = np.empty_like(a)
    comm.Allreduce(a, out, op={"sum": MPI.SUM, "min": MPI.MIN, "max": MPI.MAX}[op])
    return out


@_timed
def allgather(comm, array, with_counts=False):
    """Concatenation over ranks (in rank order) of each rank's array (same trailing shape);
    with_counts: also each rank's number of rows."""
    a = np.ascontiguousarray(array)
    row = int(np.prod(a.shape[1:], dtype=np.int64)) if a.ndim > 1 else 1
    counts = np.empty(comm.size, dtype=np.int64)
    comm.Allgather(np.array([a.shape[0]], dtype=np.int64), counts)
    out = np.empty((counts.sum(),) + a.shape[1:], dtype=a.dtype)
    sizes = counts * row * a.dtype.itemsize
    displ = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    comm.Allgatherv(a.view(np.uint8).reshape(-1), [out.view(np.uint8).reshape(-1), sizes, displ, _mpi().BYTE])
    return (out, counts) if with_counts else out


@_timed
def alltoallv(comm, array, send_counts):
    """Send rows of `array` (grouped by destination, send_counts[r] rows to rank r); returns
    the received rows (grouped by source rank) and the receive counts."""
    MPI = _mpi()
    a = np.ascontiguousarray(array)
    row_bytes = a.dtype.itemsize * (int(np.prod(a.shape[1:], dtype=np.int64)) if a.ndim > 1 else 1)
    send_counts = np.asarray(send_counts, dtype=np.int64)
    recv_counts = np.empty_like(send_counts)
    comm.Alltoall(send_counts, recv_counts)
    out = np.empty((int(recv_counts.sum()),) + a.shape[1:], dtype=a.dtype)
    sb = send_counts * row_bytes
    rb = recv_counts * row_bytes
    sd = np.concatenate([[0], np.cumsum(sb)[:-1]])
    rd = np.concatenate([[0], np.cumsum(rb)[:-1]])
    comm.Alltoallv([a.view(np.uint8).reshape(-1), sb, sd, MPI.BYTE],
                   [out.view(np.uint8).reshape(-1), rb, rd, MPI.BYTE])
    return out, recv_counts


@_timed
def alltoallv_fields(comm, fields, send_counts, recv_counts=None):
    """alltoallv of several per-row arrays at once (a dict; rows grouped by destination, as in
    alltoallv): the rows are packed side by side into one byte buffer, so a halo exchange of
    fifteen fields is one message per rank pair, not fifteen (each mpi4py call costs Python and
    latency).  recv_counts may be given when the receiver already knows them (a halo's)."""
    MPI = _mpi()
    send_counts = np.asarray(send_counts, dtype=np.int64)
    if recv_counts is None:
        recv_counts = np.empty_like(send_counts)
        comm.Alltoall(send_counts, recv_counts)
    n_send = int(send_counts.sum())
    layout, row_bytes = [], 0
    for name, values in fields.items():
        a = np.asarray(values)
        if a.shape[0] != n_send:
            raise ValueError(f"field {name!r} has {a.shape[0]} rows, the send counts {n_send}")
        width = a.dtype.itemsize * (int(np.prod(a.shape[1:], dtype=np.int64)) if a.ndim > 1 else 1)
        layout.append((name, a, row_bytes, width))
        row_bytes += width
    packed = np.empty((n_send, row_bytes), dtype=np.uint8)
    for name, a, offset, width in layout:
        packed[:, offset:offset + width] = np.ascontiguousarray(a).view(np.uint8).reshape(n_send, width)
    n_recv = int(np.asarray(recv_counts).sum())
    received = np.empty((n_recv, row_bytes), dtype=np.uint8)
    sb, rb = send_counts * row_bytes, np.asarray(recv_counts, dtype=np.int64) * row_bytes
    sd = np.concatenate([[0], np.cumsum(sb)[:-1]])
    rd = np.concatenate([[0], np.cumsum(rb)[:-1]])
    comm.Alltoallv([packed.reshape(-1), sb, sd, MPI.BYTE], [received.reshape(-1), rb, rd, MPI.BYTE])
    out = {}
    for name, a, offset, width in layout:
        column = np.ascontiguousarray(received[:, offset:offset + width])
        out[name] = column.view(a.dtype).reshape((n_recv,) + a.shape[1:])
    return out


def exchange_fields(comm, fields, destination):
    """Move rows of every array in `fields` (a dict, same length) to rank `destination[i]`.

    Rows arrive grouped by source rank, each group in its sender's order.
    """
    order = np.argsort(destination, kind="stable")
    counts = np.bincount(destination, minlength=comm.size).astype(np.int64)
    return alltoallv_fields(comm, {name: values[order] for name, values in fields.items()}, counts)


@_timed
def gather_fields(comm, fields, root=0):
    """Concatenate every rank's arrays on `root` (rank order), one field at a time; None elsewhere."""
    MPI = _mpi()
    out = {} if comm.rank == root else None
    for name, values in fields.items():
        a = np.ascontiguousarray(values)
        row_bytes = a.dtype.itemsize * (int(np.prod(a.shape[1:], dtype=np.int64)) if a.ndim > 1 else 1)
        counts = np.array(comm.gather(a.shape[0], root=root) or [0], dtype=np.int64)
        if comm.rank == root:
            buf = np.empty((int(counts.sum()),) + a.shape[1:], dtype=a.dtype)
            sizes = counts * row_bytes
            displ = np.concatenate([[0], np.cumsum(sizes)[:-1]])
            comm.Gatherv(a.view(np.uint8).reshape(-1), [buf.view(np.uint8).reshape(-1), sizes, displ, MPI.BYTE],
                         root=root)
            out[name] = buf
        else:
            comm.Gatherv(a.view(np.uint8).reshape(-1), None, root=root)
    return out
