"""Biaxial compression of a dense sand specimen (paper Figs. 4 to 6): the main job.

Steps: prepare the RVE; mesh the 50 x 100 mm specimen; compress it with smooth
platens under 100 kPa lateral pressure, a DEM RVE at every Gauss point; compare
the global response with the pure-DEM RVE test; write response.csv, response.png
and fields.xdmf.  ``--paper``: 8 x 16 elements, 400-disc RVEs, 100 steps of 1e-3.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import argparse  # noqa: E402

from coupling import options  # noqa: E402
from coupling.scenes.biaxial import run_biaxial_with_reference  # noqa: E402

QUICK = dict(mesh=[2, 4], particles=100, steps=40, strain=1.25e-3, rtol=1e-2)  # on the Pareto front (README)
QUICK_DEM_RATE = 3e-5  # strain per DEM step: as accurate as 1e-5 on the single element, a third of the DEM work
# checkpoints by wall time (coupling.io.checkpoint.Policy): one of 512 RVEs writes 512 .xml.bz2 files (~100 s).
# DEM rate 3e-5 strain per DEM step (the original authors used 1e-5): as accurate on the single element
# (README, speed and accuracy) and a third of the DEM work, which brings the paper scale within an hour.
# --paper's defaults, {option destination: value}: what it sets, and what its help lists
PAPER = dict(mesh=[8, 16], particles=400, steps=100, strain_per_step=1e-3, dem_strain_rate=3e-5)


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), **QUICK)
    ap.set_defaults(dem_strain_rate=QUICK_DEM_RATE)
    argv = sys.argv[1:] if argv is None else argv
    options.add_paper_option(ap, PAPER, argv, "the original authors' scale (512 RVEs)")
    args = ap.parse_args(argv)
    options.validate(args)
    run_biaxial_with_reference(args, "biaxial compression")


if __name__ == "__main__":
    main()
