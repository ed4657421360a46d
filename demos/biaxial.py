"""Biaxial compression of a dense sand specimen (paper Figs. 4 to 6): the main job.

Steps: prepare the RVE; mesh the 50 x 100 mm specimen; compress it with smooth
platens under 100 kPa lateral pressure, a DEM RVE at every Gauss point; compare
the global response with the pure-DEM RVE test; write response.csv, response.png
and fields.xdmf.  ``--paper``: 8 x 16 elements, 400-disc RVEs, 100 steps of 1e-3.
"""
import argparse
import sys

from coupling import options
from coupling.comparisons.biaxial import run_biaxial_with_reference

# the quick default and the DEM rate (strain per DEM step; the original authors used 1e-5): chosen on the speed
# against accuracy chart, benchmarks/README.md; checkpoints by wall time (coupling.io.checkpoint.Policy)
QUICK = dict(mesh=[2, 4], particles=100, steps=40, strain=1.25e-3, rtol=1e-2)
QUICK_DEM_RATE = 3e-5
# --paper's defaults, {option destination: value}: what it sets, and what its help lists
PAPER = dict(mesh=[8, 16], particles=400, steps=100, strain_per_step=1e-3, dem_strain_rate=3e-5)


def arguments(argv=None):
    """The demo's options, validated (exits 2 naming a bad one)."""
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), **QUICK)
    ap.set_defaults(dem_strain_rate=QUICK_DEM_RATE)
    argv = sys.argv[1:] if argv is None else argv
    options.add_paper_option(ap, PAPER, argv, "the original authors' scale (512 RVEs)")
    args = ap.parse_args(argv)
    options.validate(args)
    return args


def main(argv=None):
    run_biaxial_with_reference(arguments(argv), "biaxial compression")


if __name__ == "__main__":
    main()
