"""Rough-ended triaxial compression of a dense sand specimen in 3D (the original authors' triaxialRough).

Steps: prepare a 3D RVE of spheres; mesh the 50 x 50 x 100 mm specimen with
hexahedra; compress it between rough rigid platens (every displacement
component prescribed on the top and the bottom) under 100 kPa lateral
pressure, a DEM RVE at every Gauss point; write response.csv (axial and
volumetric strain, sxx, syy, szz, p, q, iterations, ...), response.png and
fields.xdmf.  ``--paper``: the authors' 8 x 8 x 16 bricks (20-node, 8 Gauss
points: 8192 RVEs), 100 steps of 1e-4 m; see the README for its measured cost.
"""
import argparse
import sys

from coupling import options
from coupling.comparisons.triaxial import run_triaxial_with_reference

# 500 spheres: 5 % seed-to-seed q/p scatter (README)
QUICK = dict(mesh=[2, 2, 4], particles=500, steps=20, strain=1e-3, rtol=1e-2)
# --paper's defaults, {option destination: value}: what it sets, and what its help lists
PAPER = dict(mesh=[8, 8, 16], particles=1000, steps=100, strain_per_step=1e-3, element="H20")


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), dim=3, **QUICK)
    ap.add_argument("--element", default="H8", choices=["H8", "H20"],
                    help="8-node bricks (2 x 2 x 2 Gauss points) or 20-node serendipity bricks (the same rule)")
    ap.set_defaults(no_reference=True, dem_strain_rate=3e-5)
    argv = sys.argv[1:] if argv is None else argv
    options.add_paper_option(ap, PAPER, argv, "the original authors' scale (8192 RVEs)")
    args = ap.parse_args(argv)
    options.validate(args)
    run_triaxial_with_reference(args, "rough-ended triaxial compression", rough=True)


if __name__ == "__main__":
    main()
