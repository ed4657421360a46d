"""Heterogeneous RVE fields: several prepared packings assigned to the Gauss points (``--rve-field N``).

Each Gauss point ``gp = (original cell index, quadrature point index)`` draws its packing from a random
generator seeded by (field seed, cell, point): the assignment depends on the Gauss point alone, never on
the partition or the number of workers, so a run on any number of MPI ranks and workers gets the same
material, and localisation starts where the material is weakest instead of where round-off puts it.
"""
import numpy as np


def assignment(gps, n, seed):
    """Index (0 .. n-1) of the packing of each Gauss point of ``gps`` ((m, 2) ids), for field seed ``seed``."""
    return np.array([int(np.random.default_rng([int(seed), int(c), int(k)]).integers(n)) for c, k in gps],
                    dtype=int)


def field_states(gps, paths, seed):
    """{gp: RVE file}: the packings ``paths`` spread over ``gps`` by :func:`assignment`."""
    index = assignment(gps, len(paths), seed)
    return {(int(c), int(k)): paths[i] for (c, k), i in zip(gps, index)}
