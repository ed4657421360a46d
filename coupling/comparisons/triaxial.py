"""The 3D triaxial specimen against its pure-DEM RVE test: the demos' run-and-compare steps."""
from coupling.scenes.triaxial import TriaxialSpecimen


def run_triaxial_with_reference(args, title, rough):
    """The 3D demos' shared steps: run the triaxial specimen of ``args``, then (smooth platens, unless
    ``--no-reference``) compare with the pure-DEM triaxial test of the same RVE."""
    from coupling.comparisons.biaxial import against_reference
    from coupling.run import run
    element = {"H8": ("CG", 1), "H20": ("S", 2)}[getattr(args, "element", "H8")]
    spec = TriaxialSpecimen(nx=args.mesh[0], ny=args.mesh[1], nz=args.mesh[2], pressure=args.pressure,
                            strain_per_step=args.strain_per_step, rough=rough, element=element)
    return run(spec, args, title,
               alongside=None if args.no_reference else lambda: against_reference(args, title=title, test="triaxial"))
