import numpy as np

from treesph.hydro.eos import IdealGas, Isothermal, Polytropic, StiffenedGas


def test_ideal_gas():
    eos = IdealGas(1.4)
    rho, u = np.array([1.0, 0.125]), np.array([2.5, 2.0])
    assert np.allclose(eos.pressure(rho, u), [1.0, 0.1])
    assert np.allclose(eos.sound_speed(rho, u), np.sqrt(1.4 * eos.pressure(rho, u) / rho))
    assert np.allclose(eos.internal_energy(rho, eos.pressure(rho, u)), u)


def test_isothermal_and_polytropic():
    iso = Isothermal(0.5)
    rho = np.array([1.0, 3.0])
    assert np.allclose(iso.pressure(rho, None), 0.25 * rho) and not iso.evolves_energy
    assert np.allclose(iso.sound_speed(rho, None), 0.5)
    poly = Polytropic(2.0, 5.0 / 3.0)
    assert np.allclose(poly.pressure(rho, None), 2.0 * rho ** (5.0 / 3.0))
    # c^2 = dP/drho
    d = 1e-6
    dpdrho = (poly.pressure(rho + d, None) - poly.pressure(rho - d, None)) / (2 * d)
    assert np.allclose(poly.sound_speed(rho, None) ** 2, dpdrho, rtol=1e-6)


def test_stiffened_gas_goes_negative():
    eos = StiffenedGas(7.0, 100.0)
    rho = np.array([1.0, 1.0])
    u = np.array([105.0, 200.0])  # in tension (P < 0) yet c^2 = gamma (P + p_inf) / rho > 0
    p = eos.pressure(rho, u)
    assert p[0] < 0 < p[1]
    assert np.allclose(p, 6.0 * u - 700.0)
    # adiabatic sound speed c^2 = dP/drho at constant entropy: gamma (P + p_inf) / rho
    assert np.allclose(eos.sound_speed(rho, u), np.sqrt(7.0 * (p + 100.0)))
    assert np.allclose(eos.internal_energy(rho, p), u)
