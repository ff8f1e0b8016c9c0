"""Build the Cython extensions of treesph.

Hot modules are compiled with bounds and wraparound checks off, C division and
-O3.  The flags let gcc vectorise the float64 reductions of the gravity and
neighbour loops (associative maths without -ffinite-math-only, so NaN checks
keep working).  Set TREESPH_PORTABLE=1 to build without -march=native, e.g.
when a cluster's login node and compute nodes have different CPUs.
"""
import glob
import os
import sys

import numpy
from Cython.Build import cythonize
from setuptools import Extension, setup

MODULES = [
    "treesph.tree.keys",
    "treesph.tree.hot",
    "treesph.tree.neighbors",
    "treesph.gravity.walk",
    "treesph.gravity.direct",
    "treesph.gravity.kepler",
    "treesph.gravity.kerr",
    "treesph.gravity.mesh",
    "treesph.gravity.shortrange",
    "treesph.hydro.sph",
    "treesph.hydro.asph",
    "treesph.integrate.timesteps",
    "treesph.integrate.drift",
    "treesph.render.pixels",
]

compile_args = ["-O3", "-fno-math-errno", "-fno-trapping-math", "-fno-signed-zeros", "-fassociative-math"]
if os.environ.get("TREESPH_PORTABLE", "0") != "1" and sys.platform.startswith("linux"):
    compile_args.append("-march=native")

directives = {
    "language_level": 3,
    "boundscheck": False,
    "wraparound": False,
    "cdivision": True,
    "initializedcheck": False,
    "nonecheck": False,
}

extensions = [
    Extension(
        name,
        [name.replace(".", "/") + ".pyx"],
        include_dirs=[numpy.get_include(), os.path.dirname(name.replace(".", "/"))],
        extra_compile_args=compile_args,
        define_macros=[("NPY_NO_DEPRECATED_API", "NPY_1_7_API_VERSION")],
    )
    for name in MODULES
]

# the shipped scene files (runs/*.toml) go to <prefix>/share/treesph/runs in a normal install or a
# wheel, where treesph/scenes/shipped.py finds them (an editable install reads runs/ itself)
setup(ext_modules=cythonize(extensions, compiler_directives=directives, nthreads=os.cpu_count() or 1),
      data_files=[("share/treesph/runs", sorted(glob.glob("runs/*.toml")))],
      # compile the extensions in parallel (one per core)
      options={"build_ext": {"parallel": os.cpu_count() or 1}})
