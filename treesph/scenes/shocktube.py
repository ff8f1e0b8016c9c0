"""Riemann problems (Sod and Toro's tests) in 1, 2 and 3D along x.

The box is periodic on every axis, [0, x_length) along x with the left state
in the first half and the right state in the second: the two interfaces at
x = x_length / 2 and at x = 0 (= x_length) launch mirror-image wave fans, and
the middle of the box stays clean until the fastest wave from the far
interface arrives (for Sod with x_length = 2: beyond t = 0.4).  Equal masses on
both sides: each side is a lattice whose spacing along x makes its density
exact, with the same number of particles across y and z on both sides as
far as the density ratio allows (2 x 2 more on the left for Sod in 3D, where
the spacing ratio 8^(1/3) = 2 is an integer).

`arrangement = "glass"` (2D, 3D): each side is a row of SPH glass tiles one tube width across
(`treesph/scenes/glass.py`, made once and cached in `glass_cache`): transverse_left particles per
tile edge on the left, the nearest count to transverse_left / ratio on the right (SWIFT's Sod
takes its two sides from glasses of 64^3 and 32^3 the same way).  A lattice's rows meet the
shock face on, and its anisotropy leaves a plateau error a glass does not have.
"""
import numpy as np

from treesph.schema import Field, SceneError
from treesph.scenes import glass
from treesph.scenes.lattice import cubic_rows, gas
from treesph.scenes.lattice import share as lattice_share

PARAMETERS = {
    "left_density": Field("float", 1.0, above=0.0, doc="left state (x < x_length / 2): density"),
    "left_pressure": Field("float", 1.0, above=0.0, doc="left state: pressure"),
    "left_velocity": Field("float", 0.0, doc="left state: velocity along x"),
    "right_density": Field("float", 0.125, above=0.0, doc="right state: density"),
    "right_pressure": Field("float", 0.1, above=0.0, doc="right state: pressure"),
    "right_velocity": Field("float", 0.0, doc="right state: velocity along x"),
    "x_length": Field("float", 2.0, above=0.0, doc="tube length (periodic: the far interface at the ends)"),
    "n_left": Field("int", 200, minimum=4, doc="left-state particles along x"),
    "transverse_left": Field("int", 8, minimum=1, doc="left-state particles across y and z (2D/3D)"),
    "arrangement": Field("str", "lattice", allowed=["lattice", "glass"],
                         doc="lattice: cubic lattices; glass: tiles of an SPH glass one tube width across, "
                             "transverse_left particles per edge on the left (2D/3D; n_left a multiple of "
                             "transverse_left)"),
    "glass_cache": Field("str", "out/glass", doc="arrangement = 'glass': where the glasses are kept (made on "
                                                 "first use, reused after)"),
}


def check(scene):
    if scene["physics"]["boundary"] != "periodic":
        raise SceneError("initial_conditions = 'shocktube' needs physics.boundary = 'periodic' "
                         f"(got {scene['physics']['boundary']!r}): the tube is a periodic box with two interfaces")
    if scene["hydro"]["eos"] not in ("ideal",):
        raise SceneError(f"initial_conditions = 'shocktube' needs hydro.eos = 'ideal', got {scene['hydro']['eos']!r}")
    ic = scene["initial_conditions"]
    if ic["arrangement"] == "glass":
        dim = scene["scene"]["dimension"]
        if dim == 1:
            raise SceneError("initial_conditions.arrangement = 'glass' needs scene.dimension = 2 or 3 (a 1D "
                             "lattice is already the relaxed arrangement)")
        if ic["n_left"] % ic["transverse_left"]:
            raise SceneError(f"initial_conditions.n_left = {ic['n_left']} must be a multiple of "
                             f"initial_conditions.transverse_left = {ic['transverse_left']} with arrangement = "
                             "'glass' (whole glass tiles one tube width across)")
        fewest = glass.minimum_side(scene["hydro"])
        small = min(_glass_sides(scene))
        if small < fewest:
            raise SceneError(f"initial_conditions.transverse_left = {ic['transverse_left']} gives a glass of {small} "
                             f"particles per edge, fewer than the {fewest} the kernel supports need (under half "
                             f"its box) with hydro.kernel = {scene['hydro']['kernel']!r} (the glass is made with "
                             f"{glass.glass_kernel(scene['hydro'])[0]!r}); use transverse_left >= "
                             f"{int(np.ceil(fewest * ic['transverse_left'] / small))}")


def _glass_sides(scene):
    """Particles per glass-tile edge on the left and on the right (arrangement = 'glass')."""
    ic = scene["initial_conditions"]
    ratio = (ic["left_density"] / ic["right_density"]) ** (1.0 / scene["scene"]["dimension"])
    return ic["transverse_left"], max(1, int(round(ic["transverse_left"] / ratio)))


def prepare(scene, comm):
    """Make (or find) the two sides' glasses before the build reads them (collective)."""
    ic = scene["initial_conditions"]
    if ic["arrangement"] == "glass":
        for side in sorted(set(_glass_sides(scene))):
            glass.glass_file(scene["hydro"], side, ic["glass_cache"], comm, dim=scene["scene"]["dimension"])


def particle_count(scene):
    """About this many particles: the left lattice, and the right one at the density ratio."""
    ic = scene["initial_conditions"]
    dim = scene["scene"]["dimension"]
    left = ic["n_left"] * (ic["transverse_left"] if dim > 1 else 1) ** (dim - 1)
    return int(left * (1.0 + ic["right_density"] / ic["left_density"]))


#: the generator builds a rank's share itself (build(scene, share=(rank, size)))
DISTRIBUTED = True


def build(scene, share=(0, 1)):
    ic = scene["initial_conditions"]
    dim = scene["scene"]["dimension"]
    gamma = scene["hydro"]["gamma"]
    half = 0.5 * ic["x_length"]
    dxl = half / ic["n_left"]
    n_across_l = ic["transverse_left"] if dim > 1 else 1
    width = n_across_l * dxl                     # y and z extent
    mass = ic["left_density"] * dxl ** dim
    # right side: transverse count as close as possible to the ideal spacing, then
    # the spacing along x that makes the density exact with equal masses
    ratio = (ic["left_density"] / ic["right_density"]) ** (1.0 / dim)
    n_across_r = max(1, int(round(n_across_l / ratio))) if dim > 1 else 1
    dyr = width / n_across_r
    dxr = mass / (ic["right_density"] * dyr ** (dim - 1))
    n_right = int(round(half / dxr))
    if n_right < 2:
        raise SceneError(f"initial_conditions.n_left = {ic['n_left']} leaves fewer than 2 right-state particles "
                         "along x; use more particles")
    dxr = half / n_right
    mass_r = ic["right_density"] * dxr * dyr ** (dim - 1)
    if ic["arrangement"] == "glass":
        # a row of tiles one tube width across on each side, the same number along x on both
        side_l, side_r = _glass_sides(scene)
        tiles = [ic["n_left"] // side_l] + [1] * (dim - 1)
        units = [glass.load_glass(glass.glass_file(scene["hydro"], side, ic["glass_cache"], claim=False, dim=dim),
                                  dim) for side in (side_l, side_r)]
        mass_r = ic["right_density"] * width ** dim / side_r ** dim
        nl, nr = tiles[0] * side_l ** dim, tiles[0] * side_r ** dim
        start, stop = lattice_share(nl + nr, *share)
        left = glass.tiled_rows(units[0], tiles, width, [0.0] * dim, min(start, nl), min(stop, nl))
        right = glass.tiled_rows(units[1], tiles, width, [half] + [0.0] * (dim - 1), max(start, nl) - nl,
                                 max(stop, nl) - nl)
    else:
        # the left lattice, then the right one; a rank builds only its rows [start, stop) of the two
        left_counts = [ic["n_left"]] + [n_across_l] * (dim - 1)
        right_counts = [n_right] + [n_across_r] * (dim - 1)
        nl, nr = int(np.prod(left_counts)), int(np.prod(right_counts))
        start, stop = lattice_share(nl + nr, *share)
        left = cubic_rows(left_counts, [dxl] * dim, [0.0] * dim, min(start, nl), min(stop, nl))
        right = cubic_rows(right_counts, [dxr] + [dyr] * (dim - 1), [half] + [0.0] * (dim - 1),
                           max(start, nl) - nl, max(stop, nl) - nl)
    pos = np.vstack([left, right])
    is_left = np.arange(len(pos)) < len(left)
    density = np.where(is_left, ic["left_density"], ic["right_density"])
    pressure = np.where(is_left, ic["left_pressure"], ic["right_pressure"])
    vx = np.where(is_left, ic["left_velocity"], ic["right_velocity"])
    velocity = np.zeros((len(pos), dim))
    velocity[:, 0] = vx
    masses = np.where(is_left, mass, mass_r)
    u = pressure / ((gamma - 1.0) * density)
    particles = gas(pos, masses, density, u, dim, scene["hydro"]["eta"], velocity)
    particles.ids[:] = np.arange(start, stop)
    periods = np.array([ic["x_length"]] + [width] * (dim - 1))
    if dim > 1:
        # minimum-image pairs need the kernel support below half the tube's width on both sides
        # (the larger h of the two states, as gas() sets it: the same on every rank)
        from treesph.hydro.sph import support_factor

        h_max = scene["hydro"]["eta"] * max((mass / ic["left_density"]) ** (1.0 / dim),
                                            (mass_r / ic["right_density"]) ** (1.0 / dim))
        reach = support_factor(scene["hydro"]["kernel"]) * h_max
        if reach >= 0.5 * width:
            need = int(np.ceil(2.0 * reach / dxl)) + 1
            raise SceneError(f"initial_conditions.transverse_left = {n_across_l}: the tube ({width:.4g} wide) is "
                             f"narrower than twice the kernel support ({reach:.4g}) on the "
                             f"{'right' if ic['right_density'] < ic['left_density'] else 'left'} side; use at least "
                             f"transverse_left = {need}")
    info = {"interface": half, "left": (ic["left_density"], ic["left_velocity"], ic["left_pressure"]),
            "right": (ic["right_density"], ic["right_velocity"], ic["right_pressure"]), "gamma": gamma,
            "mass_ratio_right_left": mass_r / mass}
    return particles, periods, info
