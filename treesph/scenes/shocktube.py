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
"""
import numpy as np

from treesph.schema import Field, SceneError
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
}


def check(scene):
    if scene["physics"]["boundary"] != "periodic":
        raise SceneError("initial_conditions = 'shocktube' needs physics.boundary = 'periodic' "
                         f"(got {scene['physics']['boundary']!r}): the tube is a periodic box with two interfaces")
    if scene["hydro"]["eos"] not in ("ideal",):
        raise SceneError(f"initial_conditions = 'shocktube' needs hydro.eos = 'ideal', got {scene['hydro']['eos']!r}")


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
    # the left lattice, then the right one; a rank builds only its rows [start, stop) of the two
    left_counts = [ic["n_left"]] + [n_across_l] * (dim - 1)
    right_counts = [n_right] + [n_across_r] * (dim - 1)
    nl, nr = int(np.prod(left_counts)), int(np.prod(right_counts))
    start, stop = lattice_share(nl + nr, *share)
    left = cubic_rows(left_counts, [dxl] * dim, [0.0] * dim, min(start, nl), min(stop, nl))
    right = cubic_rows(right_counts, [dxr] + [dyr] * (dim - 1), [half] + [0.0] * (dim - 1), max(start, nl) - nl,
                       max(stop, nl) - nl)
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
