"""Cavity inflation in a thick-walled hollow cylinder of dense sand (paper Figs. 10 and 11).

Steps: prepare a dense RVE; mesh a quarter of the cylinder (inner radius 15 mm,
outer 150 mm, graded towards the cavity); fix the symmetry lines' normal
displacements; hold 100 kPa on the outer surface; push the cavity wall out
radially until ``--inflation`` (10 mm); write the differential cavity pressure
against inflation (response.csv, response.png), fields.xdmf (shear strain, void
ratio, particle rotation, ...) and the step where localisation starts.
``--mesh NR NT``: element rings and sectors.  ``--paper``: 16 x 16 eight-node
elements of 400-disc RVEs in 100 steps.
"""
import argparse
import math
import sys

from coupling import options, run
from coupling.scenes.cavity import CavitySpecimen
from coupling.comparisons.cavity import cavity_report

QUICK = dict(mesh=[4, 3], particles=100, steps=20, strain=None, rtol=3e-2)
QUICK_DEM_RATE = 3e-5  # the single-element study: as accurate as 1e-5, fewer DEM steps (README)
# --paper's defaults, {option destination: value}: what it sets, and what its help lists
PAPER = dict(mesh=[16, 16], particles=400, steps=100, dem_strain_rate=1e-5)
RADIUS = CavitySpecimen.r_in  # m: a load step's radial displacement over it is the hoop strain at the cavity wall


def load_step(args):
    """The load step (--inflation / --steps) as the hoop strain at the cavity wall, for the step limit."""
    per_step, most = args.inflation / args.steps, options.STEP_LIMIT * RADIUS
    return [options.displacement_increment(
        "--inflation/--steps", per_step, RADIUS, "the cavity's radius",
        given=f"{per_step:g} m per load step ({args.inflation:g} m in {args.steps} steps)",
        limit=f"{most:g} m per load step: at least {math.ceil(args.inflation / most)} steps for {args.inflation:g} m")]


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), **QUICK)
    ap.add_argument("--inflation", type=float, default=0.010,
                    help="final radial displacement of the cavity, m; --inflation / --steps "
                         + options.displacement_limit_help(RADIUS, "the cavity's radius"))
    ap.add_argument("--grading", type=float, default=None,
                    help="outer / inner radial element size (default: logarithmic spacing)")
    ap.add_argument("--element", default="S2", choices=["S2", "CG2"],
                    help="eight-node serendipity (2 x 2 Gauss points) or nine-node Lagrange (3 x 3)")
    ap.set_defaults(dem_strain_rate=QUICK_DEM_RATE)
    argv = sys.argv[1:] if argv is None else argv
    options.add_paper_option(ap, PAPER, argv, "16 x 16 elements of 400-disc RVEs, 100 steps")
    args = ap.parse_args(argv)
    options.validate(args, increments=load_step)
    if not 0 < args.inflation < 0.05:
        options.bad_option("--inflation", f"must be between 0 and 0.05 m, got {args.inflation}")
    if args.grading is not None and not args.grading > 0:
        options.bad_option("--grading", f"must be positive, got {args.grading}")
    element, qdegree = {"S2": (("S", 2), 2), "CG2": (("CG", 2), 4)}[args.element]
    spec = CavitySpecimen(nr=args.mesh[0], nt=args.mesh[1], grading=args.grading, pressure=args.pressure,
                          inflation=args.inflation, steps=args.steps, element=element, qdegree=qdegree)
    run.run(spec, args, "cavity inflation")
    cavity_report(args, spec)


if __name__ == "__main__":
    main()
