"""Neighbour lists streamed by chunk (hydro.list_chunk) against lists held whole: the same lists in
the same order, so the same run to the last bit; and the search's rows do not depend on the
active set."""
import numpy as np
import pytest

from treesph.scenes.lattice import cubic
from treesph.simulation import Simulation
from treesph.tree.hot import HashedOctTree
from treesph.tree.neighbors import neighbor_search

from conftest import RUNS


def _rows(offsets, index, rows):
    return [index[offsets[i]:offsets[i + 1]].tolist() for i in rows]


@pytest.mark.parametrize("arrangement", ["random", "lattice"])
def test_rows_do_not_depend_on_the_active_set(arrangement):
    # a periodic box; a lattice has many cells at the same distance from a group's box, where
    # the order of the candidate leaves depended on the box (i.e. on which particles were active)
    rng = np.random.default_rng(3)
    if arrangement == "random":
        pos = rng.random((4000, 3))
    else:
        pos = cubic((16, 16, 16), (1 / 16,) * 3, (0.0,) * 3) + 1e-9 * rng.standard_normal((16 ** 3, 3))
        pos %= 1.0
    n = len(pos)
    tree = HashedOctTree(pos, np.ones(n), 3, np.zeros(3), np.ones(3), np.ones(3), 16)
    radius = rng.uniform(0.08, 0.14, n)[tree.order]
    sparse = (rng.random(n) < 0.3).astype(np.uint8)
    offsets, index, _ = neighbor_search(tree, radius, True, 32, False, sparse)
    members = np.flatnonzero(sparse)
    whole = _rows(offsets, index, members)
    # brute force: the rows hold exactly the pairs within max(r_i, r_j) (minimum image), ascending
    d = pos[tree.order][members, None, :] - pos[tree.order][None, :, :]
    d -= np.round(d)
    r = np.sqrt((d ** 2).sum(axis=2))
    within = (r < np.maximum(radius[members, None], radius[None, :]))
    within[np.arange(members.size), members] = False
    assert whole == [np.flatnonzero(w).tolist() for w in within]
    for part in np.array_split(members, 7):
        chunk = np.zeros(n, dtype=np.uint8)
        chunk[part] = 1
        o, i, _ = neighbor_search(tree, radius, True, 32, False, chunk)
        assert _rows(o, i, part) == [whole[k] for k in np.searchsorted(members, part)]


def _run(chunk, overrides, steps, scene="sedov_3d.toml"):
    kw = {section: dict(values) for section, values in overrides.items()}
    kw.setdefault("hydro", {})["list_chunk"] = chunk
    sim = Simulation.from_scene(RUNS / scene, quiet=True, **kw)
    sim.initialise()
    held = sim.hydro.scheme.offsets is not None
    for _ in range(steps):
        sim.step()
    p = sim.particles
    order = np.argsort(p.ids)
    return held, {name: getattr(p, name)[order].copy() for name in ("pos", "vel", "u", "h", "rho", "bin", "t_end")}


@pytest.mark.parametrize("overrides", [
    # SPH with both switches: the conductivity's density-pass fields, Cullen-Dehnen's step lengths
    {"viscosity": {"switch": "cullen_dehnen"}, "conductivity": {"switch": "price2008", "alpha": 0.1}},
    {"physics": {"hydro": "asph"}},
], ids=["sph-switches", "asph"])
def test_streamed_run_equals_held_lists(tmp_path, overrides):
    # Sedov 3D with individual steps and the limiter: chunks of 97 against lists held whole
    overrides = dict(overrides, initial_conditions={"n_per_axis": 14}, run={"output_dir": str(tmp_path / "x")})
    held_whole, whole = _run(0, overrides, 25)
    overrides["run"] = {"output_dir": str(tmp_path / "y")}
    held_streamed, streamed = _run(97, overrides, 25)
    assert held_whole and not held_streamed          # the second run did stream its lists
    for name in whole:
        assert np.array_equal(whole[name], streamed[name]), name
    assert np.unique(whole["bin"]).size > 1          # individual steps: the limiter had work


def test_streamed_limiter_leaves_dark_matter_alone(tmp_path):
    # gas and dark matter in one tree (the 2D hot-dark-matter scene): held lists have no rows for
    # dark matter, and the streamed limiter must not give it any.  Bins set by hand so that the
    # limiter has work: dark matter on long steps next to gas on short ones
    from treesph.particles import GAS

    out = []
    for k, chunk in enumerate((0, 50)):
        sim = Simulation.from_scene(RUNS / "hdm_2d.toml", quiet=True, initial_conditions={"n_per_axis": 24},
                                    hydro={"list_chunk": chunk}, run={"output_dir": str(tmp_path / str(k))})
        sim.initialise()
        active = sim.compute(None)
        p = sim.particles
        gas = np.flatnonzero(p.ptype == GAS)
        bins = np.where(p.ptype == GAS, 6, 2).astype(np.int16)
        bins[gas[::7]] = 10
        active[gas[1::3]] = False                  # inactive gas to wake
        wake = sim.hydro.limit_bins(active, bins)
        order = np.argsort(p.ids)
        out.append((sim.hydro.offsets is not None, bins[order], wake[order], p.ptype[order]))
    (held, bins_whole, wake_whole, ptype), (held_s, bins_streamed, wake_streamed, _) = out
    assert held and not held_s
    assert np.array_equal(bins_whole, bins_streamed)
    assert np.array_equal(wake_whole, wake_streamed)
    assert np.all(bins_whole[ptype != GAS] == 2)        # dark matter is no SPH neighbour
    assert np.any(wake_whole >= 0) and np.any(bins_whole[ptype == GAS] == 8)   # the limiter did act
