"""The universal-variable Kepler drift against Kepler's equation, solved independently, for
circular, eccentric, near-parabolic, parabolic and hyperbolic orbits."""
import numpy as np
import pytest

from treesph.gravity.kepler import kepler_drift


def classical(e, q, t, mu=1.0):
    """Position and velocity at time t after pericentre (q, 0, 0) from Kepler's equation in its
    classical form for each conic (Newton on E, H, or Barker's cubic)."""
    if e < 1.0:
        a = q / (1.0 - e)
        n = np.sqrt(mu / a ** 3)
        M = np.mod(n * t, 2 * np.pi)
        E = M if e < 0.8 else np.pi
        for _ in range(100):
            E -= (E - e * np.sin(E) - M) / (1.0 - e * np.cos(E))
        b = a * np.sqrt(1.0 - e * e)
        x, y = a * (np.cos(E) - e), b * np.sin(E)
        edot = n / (1.0 - e * np.cos(E))
        return np.array([x, y, 0.0]), np.array([-a * np.sin(E) * edot, b * np.cos(E) * edot, 0.0])
    if e == 1.0:
        # Barker: t sqrt(mu / (2 q^3)) = D + D^3 / 3, D = tan(nu / 2)
        w = 1.5 * t * np.sqrt(mu / (2.0 * q ** 3))   # D^3 + 3 D = 3 W: D = y - 1/y, y^3 = 3W/2 + sqrt((3W/2)^2 + 1)
        y3 = np.cbrt(w + np.sqrt(w * w + 1.0))
        D = y3 - 1.0 / y3
        ddot = np.sqrt(mu / (2.0 * q ** 3)) / (1.0 + D * D)
        return np.array([q * (1 - D * D), 2 * q * D, 0.0]), np.array([-2 * q * D * ddot, 2 * q * ddot, 0.0])
    a = q / (e - 1.0)
    n = np.sqrt(mu / a ** 3)
    M = n * t
    H = np.arcsinh(M / e)
    for _ in range(200):
        H -= (e * np.sinh(H) - H - M) / (e * np.cosh(H) - 1.0)
    b = a * np.sqrt(e * e - 1.0)
    hdot = n / (e * np.cosh(H) - 1.0)
    return np.array([a * (e - np.cosh(H)), b * np.sinh(H), 0.0]), np.array([-a * np.sinh(H) * hdot,
                                                                          b * np.cosh(H) * hdot, 0.0])


@pytest.mark.parametrize("e", [0.0, 0.5, 0.99, 1.0, 1.5])
def test_kepler_drift_matches_keplers_equation(e):
    q, mu = 1.3, 2.0
    times = np.array([1e-6, 0.1, 1.0, 3.7, 20.0, 150.0])
    n = len(times)
    pos = np.tile([q, 0.0, 0.0], (n, 1))
    vel = np.tile([0.0, np.sqrt(mu * (1.0 + e) / q), 0.0], (n, 1))
    failed = kepler_drift(pos, vel, np.zeros(3), mu, times)
    assert failed == 0
    for k, t in enumerate(times):
        x, v = classical(e, q, t, mu)
        scale_x, scale_v = np.linalg.norm(x), np.linalg.norm(v)
        assert np.linalg.norm(pos[k] - x) < 1e-10 * scale_x, (e, t, pos[k], x)
        assert np.linalg.norm(vel[k] - v) < 1e-10 * scale_v, (e, t, vel[k], v)


def test_kepler_drift_composes_and_conserves():
    # many short drifts equal one long one (a flow), and energy and angular momentum are kept
    rng = np.random.default_rng(4)
    pos = rng.normal(size=(200, 3)) * 3.0
    vel = rng.normal(size=(200, 3)) * 0.7
    one_p, one_v = pos.copy(), vel.copy()
    kepler_drift(one_p, one_v, np.zeros(3), 1.0, np.full(200, 5.0))
    many_p, many_v = pos.copy(), vel.copy()
    for _ in range(50):
        kepler_drift(many_p, many_v, np.zeros(3), 1.0, np.full(200, 0.1))
    scale = np.linalg.norm(one_p, axis=1)
    assert np.max(np.linalg.norm(many_p - one_p, axis=1) / scale) < 1e-9

    def energy(p, v):
        return 0.5 * np.einsum("ij,ij->i", v, v) - 1.0 / np.linalg.norm(p, axis=1)

    e0, e1 = energy(pos, vel), energy(one_p, one_v)
    assert np.max(np.abs(e1 - e0) / np.maximum(np.abs(e0), 0.5 * np.einsum("ij,ij->i", vel, vel))) < 1e-12
    L0, L1 = np.cross(pos, vel), np.cross(one_p, one_v)
    assert np.max(np.linalg.norm(L1 - L0, axis=1) / np.linalg.norm(L0, axis=1)) < 1e-12


def test_kepler_drift_refuses_bad_arrays():
    with pytest.raises(ValueError, match="mu"):
        kepler_drift(np.ones((1, 3)), np.ones((1, 3)), np.zeros(3), 0.0, np.ones(1))
    with pytest.raises(ValueError, match="same particles"):
        kepler_drift(np.ones((2, 3)), np.ones((1, 3)), np.zeros(3), 1.0, np.ones(2))
