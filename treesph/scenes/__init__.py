"""Initial conditions: one module per scene generator, each with

* ``PARAMETERS``: the schema of its ``[initial_conditions]`` table,
* ``check(scene)``: cross-checks against the rest of the scene (SceneError),
* ``build(scene)``: (ParticleSet, periods (d,) with inf on open axes, info dict);

and optionally ``particle_count(scene)`` (how many particles build would make: the memory check
runs before it), ``prepare(scene, comm)`` (one-off work on all ranks: a glass, a relaxed star), ``summary(sim)`` (the
line `treesph run` prints after the run) and ``COMOVING = True`` (cosmology.enabled may use it).
"""
from treesph.scenes import box, evrard, geodesic, homologous, kelvin_helmholtz, nbody, noh, sedov, shocktube, square, star, stream, tde, vortex, zeldovich

GENERATORS = {
    "box": box,
    "evrard": evrard,
    "geodesic": geodesic,
    "homologous": homologous,
    "kelvin_helmholtz": kelvin_helmholtz,
    "shocktube": shocktube,
    "sedov": sedov,
    "square": square,
    "noh": noh,
    "zeldovich": zeldovich,
    "vortex": vortex,
    "nbody": nbody,
    "star": star,
    "stream": stream,
    "tde": tde,
}
