"""Cyclic simple shear of a loose sand specimen (paper Figs. 7 to 9): hysteresis, cyclic mobility, liquefaction.

Steps: prepare a loose RVE; mesh the specimen; hold the top's normal stress at
the confining value (a rigid top platen), fix the bottom, tie the sides to a
simple-shear box; shear the top back and forth between shear stresses of
+-amplitude for the given cycles (``--constant-volume``: shear strain between
+-strain amplitude with the top held, and watch the mean stress fall towards
liquefaction); write response.csv, the loops (response.png), fields.xdmf and the
micro output of the middle Gauss point.  ``--single-element``: one element,
compared with the pure-DEM cyclic test of the same RVE under the same control.
``--paper``: 15 x 10 elements of 400-disc RVEs.
"""
import argparse
import sys

from coupling import options, run
from coupling.scenes.simple_shear import SimpleShearSpecimen
from coupling.comparisons.simple_shear import cyclic_report

QUICK = dict(mesh=[3, 2], particles=100, steps=1000, strain=4e-3, rtol=1e-2)
# --paper's defaults, {option destination: value}: what it sets, and what its help lists
PAPER = dict(mesh=[15, 10], particles=400, strain_per_step=1e-3)


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), **QUICK)
    ap.add_argument("--amplitude", type=float, default=3e4, help="shear stress amplitude, Pa")
    ap.add_argument("--cycles", type=int, default=2, help="cycles (two turning points each)")
    ap.add_argument("--constant-volume", action="store_true", help="strain-controlled, top held: liquefaction")
    ap.add_argument("--strain-amplitude", type=float, default=0.02, help="shear strain amplitude (constant volume)")
    ap.add_argument("--single-element", action="store_true", help="one element, against the pure-DEM test")
    argv = sys.argv[1:] if argv is None else argv
    options.add_paper_option(ap, PAPER, argv, "the paper's 15 x 10 mesh of 400-disc RVEs")
    if "--single-element" in argv:
        ap.set_defaults(mesh=[1, 1])
    args = ap.parse_args(argv)
    args.loose = True
    options.validate(args)
    for name in ("amplitude", "strain_amplitude"):
        if not getattr(args, name) > 0:
            options.bad_option("--" + name.replace("_", "-"), f"must be positive, got {getattr(args, name)}")
    if args.cycles < 1:
        options.bad_option("--cycles", f"must be at least 1, got {args.cycles}")
    spec = SimpleShearSpecimen(nx=args.mesh[0], ny=args.mesh[1], pressure=args.pressure,
                               amplitude=args.strain_amplitude if args.constant_volume else args.amplitude,
                               cycles=args.cycles, shear_per_step=args.strain_per_step,
                               constant_volume=args.constant_volume)
    kind = "constant-volume" if args.constant_volume else "stress-controlled"
    run.run(spec, args, f"{kind} cyclic simple shear")
    cyclic_report(args, spec, f"{kind} cyclic simple shear", reference=args.single_element)


if __name__ == "__main__":
    main()
