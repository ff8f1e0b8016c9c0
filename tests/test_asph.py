"""ASPH and tensor SPH: the ellipsoidal kernel against brute force, SPH's limit, shock tubes,
the shape following a compression, the pancake, and angular momentum on a rotating ring."""
import pathlib

import numpy as np
import pytest

from treesph.config import SceneError, load_scene
from treesph.exact import shocktube_l1 as sod_l1
from treesph.hydro import asph
from treesph.hydro.anisotropic import benz_step, owen_step, regularise
from treesph.io import load
from treesph.scenes.vortex import ORBIT, angular_momentum
from treesph.simulation import Simulation
from treesph.tree.hot import HashedOctTree
from treesph.tree.neighbors import neighbor_search

RUNS = pathlib.Path(__file__).resolve().parents[1] / "runs"


def sim_of(scene, tmp_path, sets=(), **overrides):
    overrides.setdefault("run", {})
    overrides["run"] = {"output_dir": str(tmp_path), **overrides["run"]}
    return Simulation.from_scene(RUNS / scene, sets=list(sets), quiet=True, **overrides)


def by_id(sim, names=("rho", "h", "omega", "acc", "du_dt", "div_v", "curl_v")):
    p = sim.particles
    order = np.argsort(p.ids)
    return {name: getattr(p, name)[order].copy() for name in names}


# -- the kernel -------------------------------------------------------------------------
@pytest.mark.parametrize("dim", [2, 3])
def test_isotropic_asph_is_sph_to_round_off(tmp_path, dim):
    # tubes wide enough for minimum-image pairs on the dilute side (2D: 16, 3D: 12 across)
    sets = [f"scene.dimension={dim}", "initial_conditions.n_left=40",
            f"initial_conditions.transverse_left={16 if dim == 2 else 12}",
            "viscosity.balsara=true"]         # the curl and the Balsara factor in the loops too
    states = {}
    for hydro in ("sph", "asph", "tensor"):
        sim = sim_of("sod_3d.toml", tmp_path / hydro, sets + [f"physics.hydro={hydro}"])
        sim.initialise()                   # densities and forces at t = 0, where every M = I
        states[hydro] = by_id(sim)
    for hydro in ("asph", "tensor"):
        for name, ref in states["sph"].items():
            scale = np.abs(ref).max() or 1.0
            assert np.abs(states[hydro][name] - ref).max() <= 1e-13 * scale, (hydro, name)


def random_metric(rng, n, dim, spread=1.0):
    """Unimodular SPD metrics with axis ratios up to exp(spread), random orientations (n, 9)."""
    a = rng.normal(size=(n, dim, dim))
    q, _ = np.linalg.qr(a)
    logs = rng.uniform(-spread, spread, size=(n, dim))
    logs -= logs.mean(axis=1, keepdims=True)
    m = np.einsum("nij,nj,nkj->nik", q, np.exp(2 * logs), q)
    out = np.tile(np.eye(3).ravel(), (n, 1)).reshape(n, 3, 3)
    out[:, :dim, :dim] = m
    return out.reshape(n, 9)


@pytest.mark.parametrize("dim", [2, 3])
def test_ellipsoidal_density_matches_brute_force(dim):
    rng = np.random.default_rng(3)
    n, L = 1500 if dim == 2 else 3000, 1.0
    pos = np.zeros((n, 3))
    pos[:, :dim] = rng.random((n, dim)) * L
    mass = np.full(n, 1.0 / n)
    metric = random_metric(rng, n, dim, spread=0.8)
    mu = np.linalg.eigvalsh(metric.reshape(n, 3, 3)[:, :dim, :dim])
    stretch = 1.0 / np.sqrt(mu[:, 0])
    eta = 1.2
    h = np.full(n, eta * (1.0 / n) ** (1.0 / dim))
    box3 = np.zeros(3)
    box3[:dim] = L
    size3 = np.ones(3)
    tree = HashedOctTree(pos, mass, dim, np.zeros(3), size3, box3, 12)
    order = tree.order
    pos_k, mass_k, metric_k, stretch_k = pos[order], mass[order], metric[order], stretch[order]
    h_k = h[order].copy()
    n_out = {name: np.zeros(n) for name in ("rho", "omega", "div", "count")}
    curl, grad, moment = np.zeros((n, 3)), np.zeros((n, 9)), np.zeros((n, 9))
    converged = np.zeros(n, dtype=np.uint8)
    act = np.ones(n, dtype=np.uint8)
    for _ in range(20):
        radius = 2.0 * h_k * stretch_k * 1.1
        offsets, index, _ = neighbor_search(tree, radius, True, 32, False, act)
        need = asph.density(pos_k, np.zeros((n, 3)), mass_k, h_k, metric_k, stretch_k, act, offsets, index, radius,
                            box3, dim, "m4", eta, 1e-6, 50, n_out["rho"], n_out["omega"], n_out["div"], curl,
                            n_out["count"], converged, grad, moment)
        if need == 0:
            break
    assert converged.all()
    # brute force over all pairs (minimum image) at the final h
    from treesph.hydro.sph import evaluate_kernel

    sample = rng.choice(n, 60, replace=False)
    for i in sample:
        d = pos_k[i, :dim] - pos_k[:, :dim]
        d -= L * np.round(d / L)
        m3 = metric_k[i].reshape(3, 3)[:dim, :dim]
        q = np.sqrt(np.einsum("na,ab,nb->n", d, m3, d)) / h_k[i]
        w, _ = evaluate_kernel("m4", dim, q, h_k[i])
        assert np.sum(mass_k * w) == pytest.approx(n_out["rho"][i], rel=1e-12)
        assert n_out["count"][i] == np.sum(q < 2.0) - 1      # the count leaves the particle itself out
        # h and rho satisfy the density constraint h = eta (m / rho)^(1/d)
        assert h_k[i] == pytest.approx(eta * (mass_k[i] / n_out["rho"][i]) ** (1 / dim), rel=1e-5)


@pytest.mark.parametrize("dim", [2, 3])
def test_velocity_gradient_is_exact_for_linear_flows(dim):
    rng = np.random.default_rng(5)
    n = 800 if dim == 2 else 2500
    pos = np.zeros((n, 3))
    pos[:, :dim] = rng.random((n, dim))
    A = rng.normal(size=(dim, dim))
    vel = np.zeros((n, 3))
    vel[:, :dim] = pos[:, :dim] @ A.T
    mass = np.full(n, 1.0 / n)
    metric = random_metric(rng, n, dim, spread=0.5)
    stretch = 1.0 / np.sqrt(np.linalg.eigvalsh(metric.reshape(n, 3, 3)[:, :dim, :dim])[:, 0])
    tree = HashedOctTree(pos, mass, dim, np.zeros(3), np.ones(3), np.zeros(3), 12)   # open box
    o = tree.order
    h = np.full(n, 1.3 * (1.0 / n) ** (1.0 / dim))
    grad, moment = np.zeros((n, 9)), np.zeros((n, 9))
    conv = np.zeros(n, dtype=np.uint8)
    radius = 6.0 * h * stretch[o]
    offsets, index, _ = neighbor_search(tree, radius, True, 32, False, np.ones(n, dtype=np.uint8))
    asph.density(pos[o], vel[o], mass, h, metric[o], stretch[o], np.ones(n, dtype=np.uint8), offsets, index, radius,
                 np.zeros(3), dim, "m4", 1.3, 1e-6, 50, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 3)),
                 np.zeros(n), conv, grad, moment)
    inside = np.all((pos[o, :dim] > 0.25) & (pos[o, :dim] < 0.75), axis=1) & conv.astype(bool)
    V = grad.reshape(n, 3, 3)[inside][:, :dim, :dim]
    # a disordered set, anisotropic kernels: the corrected gradient is still exact
    assert np.abs(V - A[None]).max() < 1e-10 * np.abs(A).max()


def test_shape_updates_rotate_and_stretch_exactly():
    rng = np.random.default_rng(2)
    M = random_metric(rng, 5, 2).reshape(5, 3, 3)[:, :2, :2]
    w = 0.7
    spin = np.array([[0.0, -w], [w, 0.0]])[None].repeat(5, 0)
    dt = np.full(5, 0.3)
    R = np.array([[np.cos(w * 0.3), -np.sin(w * 0.3)], [np.sin(w * 0.3), np.cos(w * 0.3)]])
    # a rigid rotation turns the ellipse: M' = R M R^T (Benz's rotation terms)
    assert np.allclose(benz_step(M, spin, dt), R @ M @ R.T, atol=1e-13)
    # a steady strain stretches the axes by exp(lambda t) in one step or many
    strain = np.diag([-1.0, 0.5])[None].repeat(5, 0)
    one = benz_step(np.eye(2)[None].repeat(5, 0), strain, np.full(5, 0.4))
    many = np.eye(2)[None].repeat(5, 0)
    for _ in range(8):
        many = benz_step(many, strain, np.full(5, 0.05))
    assert np.allclose(one, many, rtol=1e-12)
    assert np.allclose(one[0], np.diag([np.exp(0.8), np.exp(-0.4)]))
    # Owen's first-order deformation agrees to first order; regularise restores det 1, clips ratios
    small = owen_step(np.eye(2)[None].repeat(5, 0), strain, np.eye(2)[None].repeat(5, 0), np.full(5, 1e-4),
                      np.zeros(5))
    assert np.allclose(small[0], np.diag([np.exp(2e-4), np.exp(-1e-4)]), atol=1e-7)
    reg, stretch = regularise(np.diag([1e6, 1.0])[None], 2, 0.01)
    assert np.linalg.det(reg[0]) == pytest.approx(1.0)
    assert np.sqrt(reg[0, 0, 0] / reg[0, 1, 1]) == pytest.approx(100.0) and stretch[0] == pytest.approx(10.0)


# -- flows -----------------------------------------------------------------------------
@pytest.mark.parametrize("hydro", ["asph", "tensor"])
def test_compression_shape_follows_the_flow(tmp_path, hydro):
    """Benz's compression: cold gas squeezed along x by a factor 5; the kernel's x axis follows
    the particle spacing, a resolution gain of sqrt(5) over SPH's isotropic h in 2D."""
    kappa, factor = 1.0, 0.2
    t_end = (1.0 - factor) / kappa
    sets = ["scene.dimension=2", "initial_conditions.n_left=40", "initial_conditions.transverse_left=40",
            "initial_conditions.right_density=1", "initial_conditions.left_pressure=1e-12",
            "initial_conditions.right_pressure=1e-12", "viscosity.alpha=0", f"physics.hydro={hydro}",
            f"run.end_time={t_end!r}", f"run.output_interval={t_end!r}"]
    sim = sim_of("sod_3d.toml", tmp_path, sets)
    p = sim.particles
    p.vel[:, 0] = -kappa * (p.pos[:, 0] - 1.0)
    p.vel_half[:] = p.vel
    sim.run()
    snap = load(tmp_path / "snapshot_0001.hdf5")
    x = snap.raw["Coordinates"][:, 0]
    middle = np.abs(x - 1.0) < 0.3 * factor
    tensor = snap.raw["SmoothingTensor"][middle]
    assert tensor.shape[1:] == (2, 2) and np.allclose(tensor, np.swapaxes(tensor, 1, 2))
    axis_x, axis_y = tensor[:, 0, 0], tensor[:, 1, 1]
    # support of an isotropic kernel with the same area: SPH's R h
    iso = snap.raw["SmoothingLength"][middle]
    # the shape integrates the end-of-step gradient over each step (first order in time):
    # measured axis ratio 0.189 (tensor) for the exact 0.2
    assert np.median(axis_x / axis_y) == pytest.approx(factor, rel=0.08)
    assert np.median(iso / axis_x) == pytest.approx(factor ** -0.5, rel=0.08)
    assert np.abs(tensor[:, 0, 1]).max() < 1e-6 * axis_x.max()


@pytest.fixture(scope="module")
def sod_2d(tmp_path_factory):
    out = {}
    for name, sets in (("sph", ["physics.hydro=sph"]), ("asph", ["physics.hydro=asph"]),
                       ("tensor", ["physics.hydro=tensor"]),
                       ("suppressed", ["physics.hydro=asph", "viscosity.suppressed=true"])):
        sim = sim_of("sod_3d.toml", tmp_path_factory.mktemp(name),
                     ["scene.dimension=2", "initial_conditions.n_left=100", "initial_conditions.transverse_left=16",
                      *sets]).run()
        out[name] = (sod_l1(sim), sim.conservation()[0])
    return out


def test_sod_2d_asph_no_worse_than_sph(sod_2d):
    sph = sod_2d["sph"][0]
    # measured L1(rho): SPH 0.0122, ASPH 0.0107, tensor 0.0096, suppressed ASPH 0.0112
    for name in ("asph", "tensor", "suppressed"):
        for field in ("rho", "v", "P"):
            assert sod_2d[name][0][field] <= 1.05 * sph[field], (name, field, sod_2d[name][0][field], sph[field])
    # the suppressed viscosity does work it does not turn into heat: measured dE/E = -3.9e-3
    assert abs(sod_2d["asph"][1]) < 2e-4 and abs(sod_2d["tensor"][1]) < 2e-4
    assert 1e-4 < -sod_2d["suppressed"][1] < 1e-2


def test_sod_3d_asph_no_worse_than_sph(tmp_path):
    errors = {}
    for hydro in ("sph", "asph"):
        sim = sim_of("sod_3d.toml", tmp_path / hydro, ["initial_conditions.n_left=32", f"physics.hydro={hydro}"]).run()
        errors[hydro] = sod_l1(sim)
    for field in ("rho", "v", "P"):
        assert errors["asph"][field] <= 1.05 * errors["sph"][field], (field, errors)


def test_pancake_asph_resolves_better_than_sph(tmp_path):
    from treesph.exact.zeldovich import snapshot_errors

    z_end = 1.0 / (0.9 / 250.0) - 1.0
    out = {}
    for name, sets in (("sph", []), ("asph", ["physics.hydro=asph"]),
                       ("suppressed", ["physics.hydro=asph", "viscosity.suppressed=true"])):
        sim_of("pancake_2d.toml", tmp_path / name, ["initial_conditions.n_per_axis=32", *sets],
               cosmology={"z_end": z_end, "outputs": 1}).run()
        g = snapshot_errors(load(tmp_path / name / "snapshot_0001.hdf5"))["gas"]
        converging = ~g["away"]
        out[name] = (g["position"].max(), (g["T"][converging] / g["T_exact"][converging] - 1.0).max())
    # measured (32^2, a = 0.9 a_c): gas position error SPH 2.0e-3, ASPH 8.1e-4, suppressed 9.9e-5
    # wavelengths; pre-shock heating max T/T_exact - 1: 4.5e9, 2.2e9, 1.1e4
    assert out["asph"][0] < 0.6 * out["sph"][0]
    assert out["suppressed"][0] < 0.1 * out["sph"][0]
    assert out["suppressed"][1] < 1e-3 * out["sph"][1]


def test_angular_momentum_drift_on_a_rotating_ring(tmp_path):
    drift = {}
    for hydro in ("sph", "asph", "tensor"):
        sim = sim_of("ring_2d.toml", tmp_path / hydro, [f"physics.hydro={hydro}", "initial_conditions.n_per_axis=32"],
                     run={"end_time": ORBIT, "output_interval": ORBIT})
        p = sim.particles
        L0 = angular_momentum(p.pos, p.vel, p.mass)
        sim.run()
        p = sim.particles
        drift[hydro] = abs(angular_momentum(p.pos, p.vel, p.mass) / L0 - 1.0)
    # per orbit of the ring at r = 0.2, 32^2: measured SPH 3.0e-4 (individual steps), ASPH 0.13,
    # tensor 0.16 - non-radial pair forces, the seed's warning, on a disc that also expands
    assert drift["sph"] < 2e-3
    assert drift["asph"] < 0.3 and drift["tensor"] < 0.3
    assert drift["asph"] > 10 * drift["sph"]


def test_bad_asph_settings_are_named():
    with pytest.raises(SceneError, match="viscosity.suppressed.*physics.hydro = 'sph'"):
        load_scene(RUNS / "sod_1d.toml", sets=["viscosity.suppressed=true"])
    with pytest.raises(SceneError, match="viscosity.closing_energy = 1.2 must be >= viscosity.closing_momentum"):
        load_scene(RUNS / "sedov_2d.toml", sets=["physics.hydro=asph", "viscosity.suppressed=true",
                                                 "viscosity.closing_energy=1.2"])
    with pytest.raises(SceneError, match="asph.axis_ratio_min"):
        load_scene(RUNS / "sedov_2d.toml", sets=["physics.hydro=asph", "asph.axis_ratio_min=0"])
    with pytest.raises(SceneError, match="physics.hydro.*asph"):
        load_scene(RUNS / "sod_1d.toml", sets=["physics.hydro=ellipsoidal"])
