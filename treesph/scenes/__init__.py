"""Initial conditions: one module per scene generator, each with

* ``PARAMETERS``: the schema of its ``[initial_conditions]`` table,
* ``check(scene)``: cross-checks against the rest of the scene (SceneError),
* ``build(scene)``: (ParticleSet, periods (d,) with inf on open axes, info dict);

and optionally ``particle_count(scene)`` (how many particles build would make: the memory check
runs before it), ``prepare(scene, comm)`` (one-off work on all ranks: a glass, a relaxed star), ``summary(sim)`` (the
line `treesph run` prints after the run) and ``COMOVING = True`` (cosmology.enabled may use it).
"""
import importlib
from collections.abc import Mapping

#: the generators' names (each a module of this package)
NAMES = ("box", "evrard", "geodesic", "homologous", "kelvin_helmholtz", "shocktube", "sedov", "square", "noh",
         "zeldovich", "vortex", "nbody", "star", "stream", "tde")


class _Generators(Mapping):
    """name -> generator module, each imported when first asked for: a run imports its own
    scene's generator only (the cosmological one alone pulls in astropy.cosmology and scipy,
    ~2.5 s of every start otherwise)."""

    def __getitem__(self, name):
        if name not in NAMES:
            raise KeyError(name)
        return importlib.import_module(f"treesph.scenes.{name}")

    def __iter__(self):
        return iter(NAMES)

    def __len__(self):
        return len(NAMES)


GENERATORS = _Generators()
