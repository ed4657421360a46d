"""A saturated biaxial test (the original authors' undrain.py): the effective stress path and the excess pore
pressure of dense sand, undrained or drained.

Steps: prepare the RVE at the effective pressure (``--pressure`` total confining minus ``--pore-pressure``);
compress the specimen with smooth platens (``--axial-rate`` m/s of the top, ``--time-step`` s per load step)
with the pore fluid in a u-p problem (eight-node quadrilaterals, Q1 pore pressure, backward Euler,
Kozeny-Carman permeability from each RVE's porosity); write response.csv (axial strain, q, p', excess pore
pressure, volumetric strain, iterations), fields.xdmf (pore pressure nodal; Darcy flux, effective stress cell
fields); then the pure-DEM test of the same RVE (undrained: the pore fluid as a volumetric spring; with
``--drained`` boundaries: the drained biaxial test) and response.png (q - p' and excess pore pressure).
Undrained by the boundaries (none drained, the default, as the authors'), or through the permeability and the
loading rate (``--drained top`` with a small ``--permeability`` and a fast ``--axial-rate``: undrained; a
large one and a slow rate: drained).  ``--paper``: the authors' 8 x 16 mesh, 400 steps of 0.1 s at 1e-4 m/s.
"""
import argparse
import sys

from coupling import options, run
from coupling.porous import KOZENY_CARMAN_PREFACTOR, PoreFluid
from coupling.scenes.undrained import SaturatedBiaxialSpecimen
from coupling.comparisons.undrained import against_undrained_reference

QUICK = dict(mesh=[2, 4], particles=400, steps=40, strain=None, rtol=3e-3)  # rtol: the force residual stalls
# near 1e-3 past 1.5 % strain here (the 400-disc RVEs' stress noise; the fluid residual is then below 1e-4)
BOUNDARIES = ("left", "right", "bottom", "top")
# --paper's defaults, {option destination: value}: what it sets, and what its help lists
PAPER = dict(mesh=[8, 16], steps=400, time_step=0.1, rtol=1e-2)
HEIGHT = SaturatedBiaxialSpecimen.height  # m: the top's displacement per step over it is the step's axial strain


def load_step(args):
    """The load step (--axial-rate x --time-step) as the axial strain, for the step limit."""
    per_step, most = args.axial_rate * args.time_step, options.STEP_LIMIT * HEIGHT
    return [options.displacement_increment(
        "--axial-rate/--time-step", per_step, HEIGHT, "the specimen's height",
        given=f"{args.axial_rate:g} m/s x {args.time_step:g} s = {per_step:g} m per load step",
        limit=f"{most:g} m per load step: --time-step at most {most / args.axial_rate:g} s at this rate")]


def fluid_of(args):
    """The pore fluid of the options."""
    return PoreFluid(pore_pressure=args.pore_pressure, bulk_modulus=args.fluid_modulus,
                     permeability=args.permeability, time_step=args.time_step, drained=tuple(args.drained),
                     kozeny_carman=not args.constant_permeability)


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), **QUICK)
    ap.add_argument("--pore-pressure", type=float, default=1e5, help="initial pore pressure, Pa")
    ap.add_argument("--fluid-modulus", type=float, default=2.2e9, help="fluid bulk modulus K_f, Pa")
    ap.add_argument("--permeability", type=float, default=KOZENY_CARMAN_PREFACTOR,
                    help="Kozeny-Carman prefactor d^2/(180 mu), m^2/(Pa s) (default: d = 1 mm, water); with "
                         "--constant-permeability the conductivity k/mu itself")
    ap.add_argument("--constant-permeability", action="store_true", help="no Kozeny-Carman porosity factor")
    ap.add_argument("--time-step", type=float, default=1.0, help=f"s per load step (--paper: {PAPER['time_step']:g})")
    ap.add_argument("--axial-rate", type=float, default=1e-4,
                    help="top platen's speed, m/s (compression); --axial-rate x --time-step "
                         + options.displacement_limit_help(HEIGHT, "the specimen's height"))
    ap.add_argument("--drained", nargs="*", default=[], metavar="BOUNDARY",
                    help=f"boundaries where the pore pressure is held ({', '.join(BOUNDARIES)}); default none")
    ap.set_defaults(pressure=2e5)
    argv = sys.argv[1:] if argv is None else argv
    options.add_paper_option(ap, PAPER, argv, "the authors' 8 x 16 mesh, 400 steps of 0.1 s")
    args = ap.parse_args(argv)
    for problem in fluid_of(args).problems(BOUNDARIES):
        options.bad_option(problem.split(" ", 1)[0], problem.split(" ", 1)[1])
    if not args.axial_rate > 0:
        options.bad_option("--axial-rate", f"must be positive, got {args.axial_rate}")
    if not args.pressure > args.pore_pressure:
        options.bad_option("--pressure", f"the total confining pressure {args.pressure} Pa must exceed the pore "
                                         f"pressure {args.pore_pressure} Pa (the RVEs' effective pressure)")
    args.rve_pressure = args.pressure - args.pore_pressure  # the RVEs are prepared at the effective pressure
    options.validate(args, increments=load_step)  # (a resumed run's own options are restored here)
    spec = SaturatedBiaxialSpecimen(nx=args.mesh[0], ny=args.mesh[1], pressure=args.pressure, fluid=fluid_of(args))
    spec.strain_per_step = args.axial_rate * args.time_step / spec.height
    title = "saturated biaxial test, " + ("drained at " + ", ".join(args.drained) if args.drained else "undrained")
    run.run(spec, args, title,
            alongside=None if args.no_reference else lambda: against_undrained_reference(args, spec, title))


if __name__ == "__main__":
    main()
