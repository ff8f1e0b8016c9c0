"""The SPH kernels by name: the one list the scene schema, the pair loops and the docs share.

Each name maps to its number in `kernels.pxd`'s `KernelKind` (what the Cython loops
switch on) and its default eta in h = eta (m / rho)^(1/d), Phantom's values, which
give 58, 113, 74, 113 and 137 neighbours in 3D (Price et al. 2018, table 1)."""

#: name -> (KernelKind number, default eta)
KERNELS = {
    "m4": (0, 1.2),
    "m6": (1, 1.0),
    "wendland_c2": (2, 1.3),
    "wendland_c4": (3, 1.5),
    "wendland_c6": (4, 1.6),
    "m4_tailored": (5, 1.2),
}
KERNEL_IDS = {name: number for name, (number, _) in KERNELS.items()}
DEFAULT_ETA = {name: eta for name, (_, eta) in KERNELS.items()}
