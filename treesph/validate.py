"""Checks of user arrays: a clear ValueError naming the argument, the value and what is allowed.

Every public entry point runs its arrays through these before any compiled
code sees them, so bad input can never reach a loop with checks turned off.
"""
import numbers

import numpy as np


def _first_bad(mask):
    return int(np.flatnonzero(mask)[0])


def positions(pos, name="pos"):
    """(N, d) float64 C-contiguous copy-or-view of `pos`, d in 1..3, N >= 1, all finite."""
    try:
        arr = np.asarray(pos, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape (N, d), got {type(pos).__name__}") from exc
    if arr.ndim == 1:
        raise ValueError(f"{name} must have shape (N, d) with d = 1, 2 or 3, got shape {arr.shape}; "
                         f"for 1D data pass {name}[:, None]")
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (N, d) with d = 1, 2 or 3, got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} holds no particles (N = 0); at least one is needed")
    if arr.shape[1] not in (1, 2, 3):
        raise ValueError(f"{name} has d = {arr.shape[1]} columns; the dimension must be 1, 2 or 3")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = _first_bad(bad.any(axis=1))
        raise ValueError(f"{name}[{i}] = {arr[i].tolist()} is not finite (NaN or inf); all positions must be finite")
    return np.ascontiguousarray(arr)


def per_particle(value, n, name, *, minimum=None, strictly_positive=False, allow_scalar=True):
    """(n,) float64 from a scalar or an (n,) array, all finite and above the stated bound."""
    if allow_scalar and isinstance(value, numbers.Real) and not isinstance(value, bool):
        arr = np.full(n, float(value))
    else:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be a number or an array of shape ({n},), "
                             f"got {type(value).__name__}") from exc
        if arr.ndim == 0 and allow_scalar:
            arr = np.full(n, float(arr))
        if arr.shape != (n,):
            allowed = f"a number or shape ({n},)" if allow_scalar else f"shape ({n},)"
            raise ValueError(f"{name} must be {allowed}, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = _first_bad(bad)
        raise ValueError(f"{name}[{i}] = {arr[i]} is not finite; it must be a finite number")
    if strictly_positive:
        bad = arr <= 0.0
        if bad.any():
            i = _first_bad(bad)
            raise ValueError(f"{name}[{i}] = {arr[i]} must be > 0")
    elif minimum is not None:
        bad = arr < minimum
        if bad.any():
            i = _first_bad(bad)
            raise ValueError(f"{name}[{i}] = {arr[i]} must be >= {minimum}")
    return np.ascontiguousarray(arr)


def box_lengths(box, dim, name="box"):
    """Period per axis, shape (dim,): a positive length for a periodic axis, inf for an open one.

    `box` is None (all open), a number (a periodic cube) or a sequence of d
    lengths (inf or None marks an open axis).
    """
    if box is None:
        return np.full(dim, np.inf)
    if isinstance(box, numbers.Real) and not isinstance(box, bool):
        values = [float(box)] * dim
    else:
        try:
            values = [np.inf if b is None else float(b) for b in box]
        except TypeError as exc:
            raise ValueError(f"{name} must be None, a number or a sequence of {dim} lengths, got {box!r}") from exc
        if len(values) != dim:
            raise ValueError(f"{name} must give {dim} lengths (one per axis), got {len(values)}: {box!r}")
    arr = np.array(values, dtype=np.float64)
    if np.isnan(arr).any() or (arr <= 0).any():
        raise ValueError(f"{name} = {box!r}: each length must be > 0 (inf or None for an open axis)")
    return arr


def choice(value, name, allowed):
    if value not in allowed:
        raise ValueError(f"{name} = {value!r} is not allowed; choose one of {sorted(allowed)}")
    return value


def positive_int(value, name, minimum=1):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} = {value!r} must be an integer >= {minimum}")
    return int(value)


def number(value, name, *, minimum=None, strictly_positive=False):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
        raise ValueError(f"{name} = {value!r} must be a finite number")
    if strictly_positive and value <= 0:
        raise ValueError(f"{name} = {value!r} must be > 0")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} = {value!r} must be >= {minimum}")
    return float(value)
