"""Single-element check (paper Fig. 3): one element of identical RVEs against the pure-DEM test of the RVE.

Steps: prepare the RVE; compress the element with smooth platens under 100 kPa
lateral pressure; run the same RVE alone in a pure-DEM test at the same
DEM strain rate; compare q/p and volumetric strain.  2D (default): one Q1
element of 4 disc RVEs against the biaxial test.  ``--dim 3``: one 8-node brick
of 8 sphere RVEs against the triaxial test (lateral stresses held, free shears).
"""
import argparse

from coupling import options
from coupling.comparisons.biaxial import run_biaxial_with_reference
from coupling.comparisons.triaxial import run_triaxial_with_reference

PARTICLES = {2: 400, 3: 1000}  # 3D: the RVE size study (benchmarks/README.md)


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), steps=50, strain=1e-3,
                                    mesh=None, particles=None)
    ap.add_argument("--dim", type=int, default=2, help="2: one Q1 element of discs; 3: one brick of spheres")
    args = ap.parse_args(argv)
    args.mesh = args.mesh or [1] * args.dim
    args.particles = args.particles or PARTICLES.get(args.dim, 400)
    options.validate(args)
    if args.dim == 3:
        run_triaxial_with_reference(args, "single-element triaxial test", rough=False)
    else:
        run_biaxial_with_reference(args, "single-element biaxial test")


if __name__ == "__main__":
    main()
