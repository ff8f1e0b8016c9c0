"""Error norms against an exact solution, as the seed's Hicks & Swegle tables report them.

L1 = mean |q - q_exact|, L2 = sqrt(mean (q - q_exact)^2), Linf = max |q - q_exact|,
over the particles selected (equal weights: the particles are the sample points).
"""
import numpy as np


def norms(values, exact):
    d = np.asarray(values, dtype=np.float64) - np.asarray(exact, dtype=np.float64)
    return {"L1": float(np.mean(np.abs(d))), "L2": float(np.sqrt(np.mean(d * d))), "Linf": float(np.max(np.abs(d)))}


def table(fields, exact, mask=None):
    """{name: norms} for dicts of arrays with the same keys."""
    out = {}
    for name, values in fields.items():
        v = np.asarray(values)
        e = np.asarray(exact[name])
        if mask is not None:
            v, e = v[mask], e[mask]
        out[name] = norms(v, e)
    return out
