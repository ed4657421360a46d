"""Single-element check (paper Fig. 3): one Q1 element, 4 identical RVEs, against the pure-DEM RVE test.

Steps: prepare the RVE; compress the element with smooth platens under 100 kPa
lateral pressure; run the same RVE alone in a pure-DEM biaxial test at the same
DEM strain rate; compare q/p and volumetric strain.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import argparse  # noqa: E402

from coupling import options  # noqa: E402
from coupling.biaxial import run_biaxial_with_reference  # noqa: E402


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), steps=50, strain=1e-3,
                                mesh=[1, 1], particles=400)
    args = ap.parse_args(argv)
    options.validate(args)
    run_biaxial_with_reference(args, "single-element biaxial test")


if __name__ == "__main__":
    main()
