"""A Zeldovich pancake snapshot: phase space (x, v) of gas and dark matter, gas density and
temperature across the pancake, against the analytic (pre-caustic) solution.

    python analysis/pancake.py out/pancake_1d/snapshot_0004.hdf5 [--out pancake.png]

For 2D and 3D runs the coordinate is the one along the wave vector (first wave)
and particles are shown as points; the analytic curves are the Zeldovich
solution (valid before the caustic; after it, dark matter streams cross and
the gas shocks).  Prints the largest position error (in units of the
wavelength) and the density and temperature errors where the flow still
diverges physically (away from the forming pancake).
"""
import argparse
import pathlib

import numpy as np

from treesph.exact.zeldovich import PlaneWaves
from treesph.integrate.cosmology import CosmologicalTimeline, make_background
from treesph.io import load
from treesph.scenes.lattice import cubic


def analyse(path):
    snap = load(path)
    scene = snap.scene
    ic, cosmo = scene["initial_conditions"], scene["cosmology"]
    dim, a = snap.dim, snap.header["Time"]
    L, n = ic["box_length"], ic["n_per_axis"]
    background = make_background(cosmo)
    waves = [(w["mode"], w["z_caustic"], w.get("phase", 0.0)) for w in ic["waves"]]
    pancake = PlaneWaves(background, [L] * dim, waves)
    a0 = 1.0 / (1.0 + cosmo["z_start"])
    timeline = CosmologicalTimeline(background, a0, 1.0 / (1.0 + cosmo["z_end"]), cosmo["alpha"])
    hubble = timeline.hubble(timeline.tau_of_a(a))
    k = pancake.k[0]
    khat = k / np.linalg.norm(k)
    wavelength = 2 * np.pi / np.linalg.norm(k)
    out = {"a": a, "a_over_ac": a / pancake.a_caustic[0], "species": {}}
    for name, raw, shift in (("gas", snap.raw, 0.0), ("dark matter", snap.raw_dark_matter, 0.5)):
        if not raw:
            continue
        order = np.argsort(raw["ParticleIDs"])
        x = raw["Coordinates"][order, :dim]
        v = raw["TreesphMomentum"][order, :dim] / a          # peculiar velocity
        q = cubic([n] * dim, [L / n] * dim, [shift * L / n] * dim)
        xe = np.mod(pancake.positions(q, a), L)
        dx = (x - xe + L / 2) % L - L / 2
        s = ((x @ khat) + 0.5 * wavelength) % wavelength - 0.5 * wavelength   # distance from the pancake
        entry = {"s": s, "v": v @ khat, "q": q, "position_error": float(np.abs(dx).max() / wavelength),
                 "v_exact": pancake.peculiar_velocity(q, a, hubble) @ khat,
                 "s_exact": ((xe @ khat) + 0.5 * wavelength) % wavelength - 0.5 * wavelength}
        if name == "gas":
            od = pancake.overdensity(q, a)
            rho_bar = raw["Masses"].sum() / L ** dim
            t_exact = pancake.temperature(q, a, a0, ic["temperature"])
            x_d = pancake.growth(a)[0] / pancake.d_caustic[0]
            # where the physical flow still diverges (H + (1/a) dv/dx > 0): no shock, no viscosity
            phase = q @ k
            diverging = np.cos(phase) < 1.0 / (2.0 * x_d) - 0.1 if x_d > 0.5 else np.ones(len(q), dtype=bool)
            entry.update(rho=raw["Density"][order] / rho_bar, rho_exact=od, T=raw["Temperature"][order],
                         T_exact=t_exact, diverging=diverging,
                         density_error=float(np.max(np.abs(raw["Density"][order] / rho_bar / od - 1)[diverging])),
                         temperature_error=float(np.max(np.abs(raw["Temperature"][order] / t_exact - 1)[diverging])))
        out["species"][name] = entry
    return snap, out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("snapshot")
    parser.add_argument("--out")
    args = parser.parse_args()
    snap, res = analyse(args.snapshot)
    print(f"{args.snapshot}: a = {res['a']:.5g}, a / a_caustic = {res['a_over_ac']:.3f}")
    for name, e in res["species"].items():
        line = f"  {name}: largest position error {e['position_error']:.2e} wavelengths"
        if name == "gas":
            line += (f"; where the flow diverges: density {e['density_error']:.2e}, "
                     f"temperature {e['temperature_error']:.2e} (relative)")
        print(line)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for name, e in res["species"].items():
        axes[0].plot(e["s"], e["v"], ".", ms=2, label=name)
    axes[0].plot(np.sort(res["species"][next(iter(res["species"]))]["s_exact"]),
                 res["species"][next(iter(res["species"]))]["v_exact"][
                     np.argsort(res["species"][next(iter(res["species"]))]["s_exact"])], "k-", lw=0.8,
                 label="Zeldovich")
    axes[0].set_xlabel("distance from the pancake [Mpc/h]")
    axes[0].set_ylabel("peculiar velocity [km/s]")
    axes[0].legend(fontsize=8)
    if "gas" in res["species"]:
        g = res["species"]["gas"]
        o = np.argsort(g["s_exact"])
        axes[1].semilogy(g["s"], g["rho"], ".", ms=2)
        axes[1].semilogy(g["s_exact"][o], g["rho_exact"][o], "k-", lw=0.8)
        axes[1].set_ylabel("gas density / mean")
        axes[2].semilogy(g["s"], g["T"], ".", ms=2)
        axes[2].semilogy(g["s_exact"][o], g["T_exact"][o], "k-", lw=0.8)
        axes[2].set_ylabel("gas temperature [K]")
        for ax in axes[1:]:
            ax.set_xlabel("distance from the pancake [Mpc/h]")
    fig.suptitle(f"{snap.scene['scene']['name']}: a/a_c = {res['a_over_ac']:.3f}")
    fig.tight_layout()
    out = args.out or str(pathlib.Path(args.snapshot).with_suffix(".png"))
    fig.savefig(out, dpi=110)
    print(f"chart: {out}")


if __name__ == "__main__":
    main()
