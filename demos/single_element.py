"""Single-element check (paper Fig. 3): one Q1 element, 4 identical RVEs, against the pure-DEM RVE test.

Steps: prepare the RVE; compress the element with smooth platens under 100 kPa
lateral pressure; run the same RVE alone in a pure-DEM biaxial test at the same
DEM strain rate; compare q/p and volumetric strain.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from coupling import run, compare  # noqa: E402
from coupling.specimen import BiaxialSpecimen  # noqa: E402


def main(argv=None):
    ap = run.add_common_options(run.argparse.ArgumentParser(description=__doc__), steps=50, strain=1e-3,
                                mesh=[1, 1], particles=400)
    args = ap.parse_args(argv)
    run.validate(args)
    spec = BiaxialSpecimen(nx=args.mesh[0], ny=args.mesh[1], pressure=args.pressure,
                           strain_per_step=args.strain_per_step)
    run.run(spec, args, "single-element biaxial test")
    if not args.no_reference:
        compare.against_reference(args, title="single element")


if __name__ == "__main__":
    main()
