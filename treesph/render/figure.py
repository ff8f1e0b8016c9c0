"""Draw a `treesph.render.image.Image` with matplotlib: physical axes, a colour bar with its unit,
a scale bar, and a title with the scene, the time and the view."""
import math

import numpy as np

from treesph.io.snapshot import physical_units

#: display units tried for lengths (the one giving the image's width between 0.5 and 2000)
LENGTH_UNITS = ("cm", "km", "Rsun", "au", "pc", "kpc", "Mpc")
#: display units tried for times
TIME_UNITS = ("s", "min", "h", "d", "yr", "kyr", "Myr", "Gyr")
#: display units of the quantities (the first one a value's unit converts to)
VALUE_UNITS = ("g / cm2", "g / cm3", "K", "km / s")


def _choose(quantity, candidates, low=0.5, high=2000.0):
    import astropy.units as u

    best = None
    for name in candidates:
        value = abs(quantity.to(u.Unit(name)).value)
        if low <= value <= high:
            return u.Unit(name)
        if best is None or abs(math.log10(max(value, 1e-300))) < abs(math.log10(max(best[1], 1e-300))):
            best = (u.Unit(name), value)
    return best[0]


def comoving(scene):
    return bool(scene.get("cosmology", {}).get("enabled", False))


def draw(image, out, title=None, vmin=None, vmax=None, log=None, dpi=150):
    """Write `image` as a PNG to `out`; returns (vmin, vmax) used (to hold a movie's colours)."""
    import astropy.units as u
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    scene = image.scene
    is_physical = physical_units(scene)
    left, right, bottom, top = image.extent
    if is_physical:
        if comoving(scene):
            # comoving code lengths are h-scaled: label them as such rather than convert h away
            length_label, scale = "code length (comoving, h-scaled)", 1.0
            length_unit = None
        else:
            length_unit = _choose((right - left) * image.length_unit, LENGTH_UNITS)
            scale = (1.0 * image.length_unit).to(length_unit).value
            length_label = length_unit.to_string()
    else:
        length_unit, scale, length_label = None, 1.0, "code units"
    values = np.array(image.values, dtype=np.float64)
    if is_physical and image.unit is not None:
        target = next((u.Unit(name) for name in VALUE_UNITS if image.unit.is_equivalent(u.Unit(name))),
                      image.unit.decompose(u.cgs.bases))
        values = values * (1.0 * image.unit).to(target).value
        value_label = f"{image.what} [{target.to_string()}]"
    elif image.unit is None:
        value_label = image.what          # it says which code units already
    else:
        value_label = f"{image.what} [code units]"
    finite = values[np.isfinite(values) & (values > 0)]
    if log is None:
        log = image.quantity == "density" or (finite.size > 0 and finite.max() > 100 * finite.min())
    if vmax is None:
        vmax = float(finite.max()) if finite.size else 1.0
    if vmin is None:
        vmin = max(float(finite.min()), vmax * 1e-6) if (finite.size and log) else (
            float(np.nanmin(values)) if np.isfinite(values).any() else 0.0)
    norm = LogNorm(vmin=vmin, vmax=vmax, clip=True) if log else Normalize(vmin=vmin, vmax=vmax)
    if log:
        values = np.where(values > 0, values, np.nan)      # empty pixels: background, not spikes
    fig, ax = plt.subplots(figsize=(6.4, 5.4 * max(0.4, min(2.0, (top - bottom) / (right - left)))))
    cmap = plt.get_cmap("inferno" if image.quantity == "density" else "viridis")
    cmap = cmap.with_extremes(bad=cmap(0.0) if image.quantity == "density" else "0.85")   # no gas: floor, or grey
    shown = ax.imshow(values, origin="lower", extent=(left * scale, right * scale, bottom * scale, top * scale),
                      norm=norm, cmap=cmap, interpolation="nearest")
    ax.set_xlabel(f"{image.axis_names[0]} [{length_label}]")
    ax.set_ylabel(f"{image.axis_names[1]} [{length_label}]")
    fig.colorbar(shown, ax=ax, label=value_label)
    # a scale bar of a round length near a fifth of the width
    width = (right - left) * scale
    bar = 10.0 ** math.floor(math.log10(width / 5.0))
    for step in (5.0, 2.0):
        if bar * step <= width / 4.0:
            bar *= step
            break
    bar_label = f"{bar:g} {length_unit.to_string() if length_unit is not None else ''}".strip()
    ax.add_artist(AnchoredSizeBar(ax.transData, bar, bar_label, "lower left", pad=0.4, color="white",
                                  frameon=False, size_vertical=width / 200.0))
    if title is None:
        title = default_title(image)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return vmin, vmax


def default_title(image):
    """scene name, key parameters, time, view."""
    import astropy.units as u

    scene = image.scene
    words = [scene["scene"]["name"]]
    ic = scene.get("initial_conditions", {})
    for key in ("beta", "n_particles", "n_per_axis", "polytropic_index"):
        if key in ic:
            words.append(f"{key} = {ic[key]:g}" if isinstance(ic[key], float) else f"{key} = {ic[key]}")
    if comoving(scene):
        when = f"a = {image.expansion_factor:.4g} (z = {1.0 / image.expansion_factor - 1.0:.3g})"
    elif physical_units(scene):
        t = image.time.to(u.s)
        unit = _choose(t if t.value > 0 else 1.0 * u.s, TIME_UNITS)
        when = f"t = {t.to(unit).value:.4g} {unit.to_string()}"
    else:
        when = f"t = {image.time.value:.4g} (code)"
    view = (f"slice {image.projection} = {image.slice_at:g}" if image.slice_at is not None
            else f"along {image.projection}")
    return f"{', '.join(words)}\n{when}; {image.what}, {view}"
