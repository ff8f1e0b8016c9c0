"""Images of a snapshot's gas: column-density projections and slices, in the run's units.

`make_image` does the numbers (no matplotlib): it picks the image plane, the region and the
pixels, deposits the particles with `treesph.render.pixels` and returns an `Image` (the array,
its extent and its unit as astropy units).  `treesph.render.figure` draws it.

Quantities:
* density: a projection gives the column density sum_j m_j F_j (mass per area; a 2D run's
  image is its surface density, the run's own density); a slice gives the SPH density at the plane.
* temperature, velocity (speed): a projection gives the mass-weighted mean along the line of
  sight, sum m q F / sum m F; a slice the same ratio of the kernel sums at the plane.
Anisotropic kernels (ASPH, tensor SPH) are drawn with their isotropic support R h.
"""
import dataclasses

import numpy as np

from treesph.hydro.sph import support_factor
from treesph.render import pixels
from treesph.render.tables import cumulative_table, radial_table

#: kernels at least this many pixels in radius are sampled at pixel centres (`pixels.deposit`:
#: on the coarsest level of its pyramid where they keep half this radius), smaller ones integrated
#: over each pixel from the cumulative table.  On the image's own pixels the pixel-centre sum errs
#: by at most 6.2e-7 of a kernel's mass in a 3D run's projection from 16 pixels (any kernel, any
#: sub-pixel offset; the radial table's kinks set that floor); a 2D run's kernel, not smoothed by a
#: projection, errs by up to 3.2e-6 at 16-24 pixels and 6.1e-7 from 32 (tests/test_render.py scans
#: both); on a coarser level the residual is put back at the kernel's centre
EXACT_BELOW = {2: 32.0, 3: 16.0}

QUANTITIES = ("density", "temperature", "velocity")
AXES = {"x": 0, "y": 1, "z": 2}


@dataclasses.dataclass
class Image:
    """values (ny, nx); extent (left, right, bottom, top) in code lengths; unit (astropy) of the
    values (None for comoving code values); length_unit (astropy) of the code length; axis_names of the image's horizontal and
    vertical axes; what: a few words on the quantity."""
    values: np.ndarray
    extent: tuple
    unit: object
    length_unit: object
    axis_names: tuple
    what: str
    quantity: str
    projection: str
    slice_at: float | None
    time: object
    expansion_factor: float | None
    scene: dict
    mass_inside: float


def plane_axes(axis, dim):
    """(horizontal, vertical, line of sight) coordinate indices for a projection along `axis`
    (right-handed: along z the image is (x, y), along x (y, z), along y (z, x)); a 2D run is
    always seen along z."""
    if dim == 2:
        if axis != "z":
            raise ValueError(f"a 2D run is imaged in its own plane: --projection z, not {axis!r}")
        return 0, 1, 2
    k = AXES[axis]
    return (k + 1) % 3, (k + 2) % 3, k


def _region(positions, support, region, periods):
    """(left, right, bottom, top) of the image: the one asked for, the periodic box, or the
    particles' extent (their kernels included)."""
    if region is not None:
        left, right, bottom, top = (float(v) for v in region)
        if not (right > left and top > bottom):
            raise ValueError(f"--region {left} {right} {bottom} {top}: needs xmin < xmax and ymin < ymax")
        return left, right, bottom, top
    if periods is not None and np.all(np.isfinite(periods)):
        return 0.0, float(periods[0]), 0.0, float(periods[1])
    # a margin of a quarter of the largest support: a kernel drawn on a coarser level of the
    # pyramid (pixels up to H / 8) keeps its interpolation's fringe, and so its mass, inside
    margin = 0.25 * float(support.max())
    lo = (positions - support[:, None]).min(axis=0) - margin
    hi = (positions + support[:, None]).max(axis=0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def make_image(snapshot, quantity="density", projection="z", slice_at=None, region=None, pixels_x=1024):
    """The image of `snapshot` (a treesph.io.Snapshot): see the module.  slice_at: None for a
    projection, else the coordinate of the slicing plane along the `projection` axis (code units);
    region: (xmin, xmax, ymin, ymax) in code units of the image's axes, or None; pixels_x: pixels
    across (the pixels are square, the height follows the region)."""
    import astropy.units as u

    if quantity not in QUANTITIES:
        raise ValueError(f"--quantity {quantity!r} is not allowed; choose one of {', '.join(QUANTITIES)}")
    if projection not in AXES:
        raise ValueError(f"--projection {projection!r} is not allowed; choose one of x, y, z")
    if not 8 <= int(pixels_x) <= 16384:
        raise ValueError(f"--pixels {pixels_x}: between 8 and 16384")
    dim = snapshot.dim
    if dim == 1:
        raise ValueError("a 1D run has no image: plot its profiles (e.g. analysis/sod.py)")
    if dim == 2 and slice_at is not None:
        raise ValueError("a 2D run is its own plane: drop --slice (its image is the SPH density)")
    if snapshot.n == 0:
        raise ValueError(f"{snapshot.path} has no gas to draw")
    raw = snapshot.raw
    if "SmoothingLength" not in raw:
        raise ValueError(f"{snapshot.path} has no SmoothingLength (a run without hydrodynamics): nothing to draw")
    scene = snapshot.scene
    kernel = scene["hydro"]["kernel"]
    h_axis, v_axis, los = plane_axes(projection, dim)
    pos = raw["Coordinates"]
    support = np.ascontiguousarray(raw["SmoothingLength"], dtype=np.float64)
    bad = ~(np.isfinite(support) & (support > 0) & np.isfinite(raw["Coordinates"]).all(axis=1))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{snapshot.path}: particle {int(raw['ParticleIDs'][k])} has SmoothingLength "
                         f"{support[k]!r} at {raw['Coordinates'][k].tolist()} ({int(bad.sum())} such): a kernel "
                         "needs a finite position and a positive support")
    mass = np.ascontiguousarray(raw["Masses"], dtype=np.float64)
    if quantity == "density":
        values = None
    elif quantity == "temperature":
        if "Temperature" not in raw:
            raise ValueError(f"{snapshot.path} has no Temperature (a scene without physical units or an ideal "
                             "gas): try --quantity density")
        values = raw["Temperature"]
    else:
        values = np.linalg.norm(raw["Velocities"], axis=1)
    periods = scene_periods(snapshot)[[h_axis, v_axis]]
    plane = np.column_stack([pos[:, h_axis], pos[:, v_axis]])
    left, right, bottom, top = _region(plane, support, region, periods)
    pixel = (right - left) / int(pixels_x)
    ny = max(1, int(round((top - bottom) / pixel)))
    if ny > 16384:
        raise ValueError(f"the region {left:g} {right:g} {bottom:g} {top:g} is {ny} pixels tall at {pixels_x} "
                         "across (at most 16384): choose a --region nearer square, or fewer --pixels")
    top = bottom + ny * pixel
    # periodic axes: the images of the particles whose kernels reach into the region from a
    # neighbouring box are drawn too, so that a box's image holds all its mass
    rows, shift = periodic_images(plane, support, (left, right, bottom, top), periods)
    x = np.ascontiguousarray(plane[rows, 0] + shift[:, 0])
    y = np.ascontiguousarray(plane[rows, 1] + shift[:, 1])
    support = np.ascontiguousarray(support[rows])
    mass = mass[rows]
    pos = pos[rows]
    if values is not None:
        values = values[rows]

    if slice_at is not None and dim == 3:
        # along a periodic line of sight each particle at its image nearest the plane, so that the
        # kernels reaching across the box's face are in the slice too
        depth = np.ascontiguousarray(pos[:, los], dtype=np.float64)
        period = scene_periods(snapshot)[los]
        if np.isfinite(period):
            depth = np.ascontiguousarray(slice_at + np.mod(depth - slice_at + 0.5 * period, period) - 0.5 * period)

    # the cumulative table (half a second to build) only when some kernel is small enough to read it
    small = len(support) and support.min() < EXACT_BELOW[dim] * pixel
    table = cumulative_table(kernel, dim) if small else np.zeros((2, 2))

    def deposit(weight):
        image = np.zeros((ny, int(pixels_x)))
        if slice_at is None or dim == 2:
            pixels.deposit(x, y, support, np.ascontiguousarray(weight, dtype=np.float64), table,
                           radial_table(kernel, dim), left, bottom, pixel, image, EXACT_BELOW[dim])
        else:
            h = support / support_factor(kernel)
            pixels.sample_slice(x, y, depth, np.ascontiguousarray(h),
                                np.ascontiguousarray(weight, dtype=np.float64), kernel, float(slice_at), left,
                                bottom, pixel, image)
        return image

    column = deposit(mass)
    if values is None:
        image = column
    else:
        weighted = deposit(mass * values)
        # a mean over next to no gas is noise: pixels below 1e-6 of the peak column are left empty;
        # a mass-weighted mean lies within the particles' values, which the pyramid's cubic
        # interpolation (its small negative fringes) could leave where a kernel's edge meets faint gas
        image = np.divide(weighted, column, out=np.full_like(column, np.nan), where=column > 1e-6 * column.max())
        if len(values):
            image = np.clip(image, float(np.min(values)), float(np.max(values)))
    L = snapshot.units["length"].to(u.cm).value * u.cm
    M = snapshot.units["mass"].to(u.g).value * u.g
    projected = slice_at is None or dim == 2
    if quantity == "density":
        area_or_volume = L ** (2 if projected else 3)
        unit = (M / area_or_volume).unit * (M / area_or_volume).value
        what = ("column density" if dim == 3 and projected else "surface density" if dim == 2 else "density")
    elif quantity == "temperature":
        unit = u.K
        what = "mass-weighted temperature" if projected and dim == 3 else "temperature"
    else:
        V = snapshot.units["velocity"]
        unit = V.unit * V.value
        what = "mass-weighted speed" if projected and dim == 3 else "speed"
    inside = float(column.sum() * pixel * pixel) if projected else float("nan")
    names = "xyz"
    if snapshot.cosmological and quantity != "temperature":
        # h-scaled comoving masses over comoving areas, sqrt(a) dx/dt: no astropy unit says that
        unit = None
        what += " (comoving code units, h-scaled)" if quantity == "density" else " (code units, sqrt(a) dx/dt)"
    return Image(values=image, extent=(left, right, bottom, top), unit=None if unit is None else u.Unit(unit),
                 length_unit=u.Unit(L),
                 axis_names=(names[h_axis], names[v_axis]), what=what, quantity=quantity, projection=projection,
                 slice_at=None if projected else float(slice_at), time=snapshot.time,
                 expansion_factor=float(snapshot.header["Time"]) if snapshot.cosmological else None, scene=scene,
                 mass_inside=inside)


def periodic_images(plane, support, region, periods):
    """(rows, shifts): the particles (and their periodic images, shifted by a box length) whose
    kernels overlap `region` in the image plane; with open axes the particles themselves."""
    left, right, bottom, top = region
    offsets = [[0.0] if not np.isfinite(L) else [-L, 0.0, L] for L in periods]
    rows, shifts = [], []
    for dx in offsets[0]:
        for dy in offsets[1]:
            x, y = plane[:, 0] + dx, plane[:, 1] + dy
            near = ((x + support > left) & (x - support < right) & (y + support > bottom) & (y - support < top))
            index = np.flatnonzero(near)
            rows.append(index)
            shifts.append(np.tile([dx, dy], (index.size, 1)))
    return np.concatenate(rows), np.concatenate(shifts).reshape(-1, 2)


def extent_of(snapshots, projection="z"):
    """(left, right, bottom, top) holding every gas kernel of every snapshot in the image plane
    of a projection along `projection` (a movie's common region); the box if periodic."""
    boxes = []
    for snapshot in snapshots:
        h_axis, v_axis, _ = plane_axes(projection, snapshot.dim)
        raw = snapshot.raw
        plane = raw["Coordinates"][:, [h_axis, v_axis]]
        periods = scene_periods(snapshot)[[h_axis, v_axis]]
        boxes.append(_region(plane, raw["SmoothingLength"], None, periods))
    boxes = np.asarray(boxes)
    return float(boxes[:, 0].min()), float(boxes[:, 1].max()), float(boxes[:, 2].min()), float(boxes[:, 3].max())


def scene_periods(snapshot):
    """The periodic box lengths of the snapshot's axes (inf on open axes), from its header."""
    box = np.asarray(snapshot.header.get("BoxLengths", np.zeros(3)), dtype=np.float64)
    return np.where(box > 0, box, np.inf)

