"""The RVE's own strength, for the scenes' checks against limit-state theory: its pure-DEM biaxial test and
friction angles.

Angles in radians; stresses in Pa, compression positive in p and q (2D: p = (s1 + s3) / 2, q = s1 - s3).
"""
import os
import shutil

import numpy as np


def friction_angle(ref):
    """Peak and last (near critical state) friction angles (rad) of a pure-DEM biaxial test's columns:
    sin phi = (s1 - s3) / (s1 + s3) = q / (2 p)."""
    ratio = np.asarray(ref["q"]) / np.asarray(ref["p"]) / 2
    return float(np.arcsin(min(ratio.max(), 0.999))), float(np.arcsin(min(np.mean(ratio[-10:]), 0.999)))


def rve_friction_angles(args, axial_strain=0.08):
    """Rank 0: run the pure-DEM biaxial test of the demo's RVE at its --pressure to ``axial_strain``, copy it to
    ``reference.csv`` in --out; return (peak, last) friction angles (rad)."""
    from yade_rve.file_io import read_csv
    from coupling.rve_files import rve_of, yade_rve
    out = os.path.abspath(args.out)
    ref_dir = os.path.join(out, "work", "reference")
    yade_rve("reference", "--rve", rve_of(args, dim=2), "--test", "biaxial", "--pressure", args.pressure,
             "--axial-strain", axial_strain, "--strain-per-step", args.dem_strain_rate, "--out", ref_dir,
             log=os.path.join(out, "logs", "reference.log"))
    shutil.copyfile(os.path.join(ref_dir, "response.csv"), os.path.join(out, "reference.csv"))
    return friction_angle(read_csv(os.path.join(out, "reference.csv")))
