"""Single-element check (paper Fig. 3): one Q1 element, 4 identical RVEs, against the pure-DEM RVE test.

Steps: prepare the RVE; compress the element with smooth platens under 100 kPa
lateral pressure; run the same RVE alone in a pure-DEM biaxial test at the same
DEM strain rate; compare q/p and volumetric strain.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from coupling import run, compare  # noqa: E402


def main(argv=None):
    ap = run.add_common_options(run.argparse.ArgumentParser(description=__doc__), steps=50, strain=1e-3,
                                mesh=[1, 1], particles=400)
    args = ap.parse_args(argv)
    run.validate(args)
    compare.run_biaxial_with_reference(args, "single-element biaxial test")


if __name__ == "__main__":
    main()
