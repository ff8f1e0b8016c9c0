"""Hydrodynamics: SPH (sph.pyx), ASPH and tensor SPH (asph.pyx, anisotropic.py), the equations of
state (eos.py), the schemes as the integrator sees them (scheme.py) and the driver that runs them
on one rank or many (driver.py)."""
