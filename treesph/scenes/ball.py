"""Points of the unit ball, stretch-mapped onto a radial mass profile, built in shares.

A star or the Evrard sphere starts from equal-mass points filling the unit ball isotropically,
moved radially so that the fraction of points inside each one becomes the profile's enclosed mass
fraction (Herant 1994).  The points are ranked by radius over the whole set, so a rank cannot
make its share alone: each rank makes a block of candidate points (tiles of a glass, rows of a
lattice, chunks of random draws, in a fixed global order), and the distributed sort
(`treesph.parallel.sort.sorted_share`) keeps the n nearest the centre and hands rank r the
radial ranks [n r / size, n (r + 1) / size), ties of the radius broken by the candidate's
index.  The set is therefore the same on any rank count, bit for bit, and ordered by radius
(the particle IDs are the radial ranks).  Candidates:

- glass: the tiled SPH glass at the number density that puts about n points in the unit
  sphere, the tiling's origin drawn from `seed`, tiles over [-1.1, 1.1]^3 (the n nearest the
  origin are kept: the n-th sits at r ~ 1);
- random: chunks of 4096 uniform points in the cube [-1, 1]^3, chunk c drawn from the c-th stream
  spawned from `seed`; those inside the unit sphere are candidates and the n nearest the origin
  are kept (enough chunks are drawn for n inside: a uniform ball, of radius just under 1);
- lattice: the cubic lattice of spacing (4 pi / 3 n)^(1/3), every point inside the unit sphere
  (about n).
"""
import numpy as np

from treesph.parallel.comm import communicator
from treesph.parallel.sort import sorted_share
from treesph.scenes.lattice import cubic_rows, share as block_share

#: uniform draws per random chunk (each chunk its own spawned stream)
RANDOM_CHUNK = 4096


def _glass_candidates(n, seed, unit, share):
    offset = np.random.default_rng(seed).uniform(0.0, 1.0, 3)
    edge = (len(unit) / (n / (4.0 * np.pi / 3.0))) ** (1.0 / 3.0)
    shift = offset * edge
    first = np.floor((-1.1 - shift) / edge).astype(int)
    last = np.ceil((1.1 - shift) / edge).astype(int)
    counts = last - first
    a, b = block_share(int(np.prod(counts)), *share)
    corners = np.stack(np.unravel_index(np.arange(a, b), counts), axis=1) + first
    points = ((unit[None, :, :] + corners[:, None, :]) * edge + shift).reshape(-1, 3)
    return points, np.arange(a * len(unit), b * len(unit), dtype=np.int64)


def _random_candidates(chunks, seed, share):
    a, b = block_share(chunks, *share)
    points = np.concatenate([np.empty((0, 3))] + [
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(c,))).uniform(-1.0, 1.0, (RANDOM_CHUNK, 3))
        for c in range(a, b)])
    index = np.arange(a * RANDOM_CHUNK, b * RANDOM_CHUNK, dtype=np.int64)
    inside = np.einsum("ij,ij->i", points, points) < 1.0
    return points[inside], index[inside]


def _lattice_candidates(n, share):
    # lattice spacing for ~n points in the unit sphere: (4 pi / 3) / dx^3 = n
    dx = (4.0 * np.pi / 3.0 / n) ** (1.0 / 3.0)
    m = int(np.ceil(2.0 / dx)) + 2
    a, b = block_share(m ** 3, *share)
    points = cubic_rows([m] * 3, [dx] * 3, [-0.5 * m * dx] * 3, a, b)
    index = np.arange(a, b, dtype=np.int64)
    inside = np.einsum("ij,ij->i", points, points) < 1.0
    return points[inside], index[inside]


def unit_ball_share(n, start, seed, unit_glass=None, share=(0, 1), comm=None):
    """(points (n_rank, 3), radial rank of the first, total) of the rank's share of the ball:
    n points ('glass', 'random'; about n for 'lattice') ordered by radius (module docstring);
    unit_glass: the glass's points in the unit cube (`treesph.scenes.glass.load_glass`).
    Collective over comm, whose (rank, size) `share` must be."""
    comm = communicator(comm)
    comm.check_share(share, "unit_ball_share: the ball, ranked by radius,")
    count = n
    if start == "glass":
        points, index = _glass_candidates(n, seed, unit_glass, share)
    elif start == "random":
        # enough chunks for n points inside the sphere (pi / 6 of the cube's) with a wide margin;
        # doubled in the rare case that they hold fewer
        chunks = int(np.ceil((1.2 * n + 10.0 * np.sqrt(n) + 64) / (RANDOM_CHUNK * np.pi / 6.0)))
        while True:
            points, index = _random_candidates(chunks, seed, share)
            if int(comm.allreduce(len(points))) >= n:
                break
            chunks *= 2
    elif start == "lattice":
        points, index = _lattice_candidates(n, share)
        count = None                                   # every lattice point inside the sphere
    else:
        raise ValueError(f"unit_ball_share: start = {start!r}: one of 'glass', 'random', 'lattice'")
    r2 = np.einsum("ij,ij->i", points, points)
    _, _, points, total = sorted_share(r2, index, points, comm, count)
    return points, total * comm.rank // comm.size, total


def stretched_ball_share(n, start, seed, radius_of_mass, unit_glass=None, share=(0, 1), comm=None):
    """(positions, radii, radial rank of the first, total) of the rank's share of the ball
    stretch-mapped onto the profile `radius_of_mass(enclosed fraction)`: the k-th point from the
    centre moves radially to the radius enclosing the fraction (k + 1/2) / total, so the
    outermost sits just inside the surface."""
    points, first, total = unit_ball_share(n, start, seed, unit_glass, share, comm)
    r0 = np.linalg.norm(points, axis=1)
    r = radius_of_mass((first + np.arange(len(points)) + 0.5) / total)
    with np.errstate(invalid="ignore", divide="ignore"):
        pos = np.where(r0[:, None] > 0, points * (r / r0)[:, None], 0.0)
    return pos, r, first, total
