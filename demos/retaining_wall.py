"""A smooth rigid retaining wall (the original authors' retainingSmooth.py): active and passive earth pressure
against the wall's displacement, against Rankine's K_a and K_p with the RVE's own friction angle.

Steps: prepare the RVE at the surcharge (``--pressure``, 20 kPa: the state at rest); move the wall away from
the backfill (active) and, in a second run from the same initial state, towards it (passive),
``--wall-per-step`` each step; write each run's response.csv (wall displacement, earth pressure, K) and
fields.xdmf (the failure wedge: accumulated deviatoric strain) in OUT/active and OUT/passive; then the RVE's
pure-DEM biaxial test at the surcharge, its friction angles and Rankine's coefficients (earth_pressure.json,
response.png in OUT).  ``--mode active`` or ``passive`` runs one of the two (in OUT itself; resumable with
``--resume``).  ``--paper``: the authors' 40 x 20 eight-node quadrilaterals (3200 RVEs) and 100 steps of
0.17 mm.
"""
import argparse
import copy
import os
import shutil
import sys

from mpi4py import MPI

from coupling import options, run
from coupling.scenes.retaining_wall import MODES, RetainingWallSpecimen
from coupling.comparisons.retaining_wall import wall_report

QUICK = dict(mesh=[8, 4], particles=100, steps=40, strain=None, rtol=3e-2)  # rtol: the small RVEs' stress noise
# --paper's defaults, {option destination: value}: what it sets, and what its help lists
PAPER = dict(mesh=[40, 20], steps=100, particles=400, rtol=3e-2)  # rtol: the 400-disc RVEs stall near 3e-2 at 20 kPa
WALL_HEIGHT = RetainingWallSpecimen.wall_height  # m: the wall's displacement per step over it is the step's strain


def load_step(args):
    """The load step (--wall-per-step) as a strain, over the wall's height, for the step limit."""
    return [options.displacement_increment("--wall-per-step", args.wall_per_step, WALL_HEIGHT, "the wall's height")]


def main(argv=None):
    ap = options.add_common_options(argparse.ArgumentParser(description=__doc__), **QUICK)
    ap.add_argument("--mode", choices=MODES + ("both",), default="both",
                    help="active (wall away from the soil), passive (towards it), or both (two runs)")
    ap.add_argument("--wall-per-step", type=float, default=1.7e-4,
                    help="wall displacement per step, m, "
                         + options.displacement_limit_help(WALL_HEIGHT, "the wall's height"))
    ap.set_defaults(pressure=2e4, dem_strain_rate=3e-5)
    argv = sys.argv[1:] if argv is None else argv
    options.add_paper_option(ap, PAPER, argv, "the authors' 40 x 20 mesh and 100 steps, 400-disc RVEs")
    args = ap.parse_args(argv)
    if args.mode == "both" and args.resume:
        options.bad_option("--resume", "resumes one run: --mode active --resume OUT/active (or passive)")
    options.validate(args, increments=load_step)
    if not 0 < args.wall_per_step < 0.01:
        options.bad_option("--wall-per-step", f"must be between 0 and 0.01 m, got {args.wall_per_step}")
    if args.mesh[1] < 2:
        options.bad_option("--mesh", f"needs at least 2 rows (one below the wall's foot), got {args.mesh}")
    comm = MPI.COMM_WORLD
    top = os.path.abspath(args.out)
    modes = MODES if args.mode == "both" else (args.mode,)
    if comm.rank == 0:
        if args.overwrite and os.path.exists(top) and not args.resume:
            shutil.rmtree(top)
        os.makedirs(os.path.join(top, "logs"), exist_ok=True)
    comm.barrier()
    runs = {}

    def report():
        """The earth pressures against Rankine's for the RVE's own friction angles (after the last run)."""
        if comm.rank != 0 or args.no_reference:
            return
        from yade_rve.file_io import read_csv
        from coupling.comparisons.friction_angles import rve_friction_angles
        phi_peak, phi_last = rve_friction_angles(args)
        result = wall_report(top, {m: read_csv(p) for m, p in runs.items()}, spec, phi_peak, phi_last)
        print(f"retaining wall: K at rest {result['K_at_rest']:.3f}; RVE friction angle {result['phi_peak_deg']:.1f} "
              f"deg (peak), {result['phi_last_deg']:.1f} deg (last): Rankine Ka {result['rankine_peak']['Ka']:.3f} / "
              f"{result['rankine_last']['Ka']:.3f}, Kp {result['rankine_peak']['Kp']:.2f} / "
              f"{result['rankine_last']['Kp']:.2f}; " + "; ".join(
                  f"{m}: K from {result[m]['K_min']:.3f} to {result[m]['K_max']:.3f}, last {result[m]['K_last']:.3f}"
                  for m in runs))

    for mode in modes:
        sub = copy.copy(args)
        sub.mode = mode
        if args.mode == "both":
            sub.out = os.path.join(top, mode)
        spec = RetainingWallSpecimen(nx=args.mesh[0], ny=args.mesh[1], surcharge=args.pressure,
                                     wall_per_step=args.wall_per_step, mode=mode)
        runs[mode] = os.path.join(sub.out, "response.csv")  # written by its run, before ``alongside``
        run.run(spec, sub, f"retaining wall, {mode}", alongside=report if mode == modes[-1] else None)


if __name__ == "__main__":
    main()
