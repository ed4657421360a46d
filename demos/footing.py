"""A rigid rough strip footing on dense sand (the original authors' footing.py): bearing pressure against
settlement, and the failure mechanism.

Steps: make the half-domain's mesh with gmsh (six-node triangles refined towards the footing) or read
``--mesh-file``; prepare the RVE at the surcharge (``--pressure``, 20 kPa); push the footing down
``--settlement-per-step`` each step with the surcharge beside it; write response.csv (settlement, bearing
pressure), fields.xdmf (the mechanism: accumulated deviatoric strain, void ratio, rotation), then the RVE's
pure-DEM biaxial test and Prandtl's bearing capacity with its friction angle (bearing.json, response.png).
``--paper``: the authors' mesh size (2406 triangles: 7218 RVEs; theirs has 2500) and 58 steps of 0.25 mm.
"""
import argparse
import sys

from mpi4py import MPI

from coupling import options, run
from coupling.scenes.footing import FootingSpecimen
from coupling.comparisons.footing import footing_report
from coupling.io.mesh_files import MeshError

QUICK = dict(mesh=[1, 1], particles=100, steps=20, strain=None, rtol=3e-2)  # rtol: the small RVEs' stress noise
QUICK_SIZES = (0.025, 0.15)   # m: element size at the footing and far from it
PAPER_SIZES = (0.005, 0.025)  # 2406 six-node triangles (measured), the authors' footing.msh has 2500
# --paper's defaults, {option destination: value}: what it sets, and what its help lists
PAPER = dict(mesh_size=list(PAPER_SIZES), steps=58, settlement_per_step=2.5e-4, particles=400, rtol=1e-2)
HALF_WIDTH = FootingSpecimen.half_width  # m: the settlement per step over it is the load step's strain


def load_step(args):
    """The load step (--settlement-per-step) as a strain, over the footing's half-width, for the step limit."""
    return [options.displacement_increment("--settlement-per-step", args.settlement_per_step, HALF_WIDTH,
                                           "the footing's half-width")]


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), **QUICK)
    ap.add_argument("--settlement-per-step", type=float, default=5e-4,
                    help="footing displacement per step, m, "
                         + options.displacement_limit_help(HALF_WIDTH, "the footing's half-width"))
    ap.add_argument("--mesh-size", type=float, nargs=2, default=None, metavar=("AT_FOOTING", "FAR"),
                    help=f"gmsh element sizes, m (default {QUICK_SIZES[0]} {QUICK_SIZES[1]})")
    ap.add_argument("--mesh-file", default=None, help="a Gmsh .msh instead (physical groups bottom, right, "
                                                      "surface, footing, left)")
    ap.set_defaults(pressure=2e4, dem_strain_rate=3e-5)
    argv = sys.argv[1:] if argv is None else argv
    options.add_paper_option(ap, PAPER, argv, "the authors' mesh size and 58 steps of 0.25 mm",
                             quick=dict(mesh_size=list(QUICK_SIZES)))
    args = ap.parse_args(argv)
    args.mesh = [1, 1]  # the mesh comes from gmsh (--mesh-size, --mesh-file)
    options.validate(args, increments=load_step)
    if not 0 < args.settlement_per_step < 0.01:
        options.bad_option("--settlement-per-step", f"must be between 0 and 0.01 m, got {args.settlement_per_step}")
    sizes = args.mesh_size or QUICK_SIZES
    if min(sizes) <= 0:
        options.bad_option("--mesh-size", f"must be positive, got {sizes}")
    spec = FootingSpecimen(surcharge=args.pressure, settlement_per_step=args.settlement_per_step,
                           size_footing=sizes[0], size_far=sizes[1], mesh_file=args.mesh_file)
    try:
        spec.mesh(MPI.COMM_WORLD)  # made or read, and checked, before any YADE process starts
    except MeshError as e:
        options.bad_option("--mesh-file" if args.mesh_file else "--mesh-size", str(e))
    run.run(spec, args, "strip footing", alongside=None if args.no_reference else lambda: footing_report(args, spec))


if __name__ == "__main__":
    main()
