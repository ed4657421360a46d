"""The biaxial specimen against its pure-DEM RVE test: the demos' run-and-compare steps, the q/p and
volumetric deviations, response.png.

Deviation measures (over the multiscale rows, the reference interpolated at their axial strains): RMS of
(q/p)_FEM - (q/p)_DEM relative to the RMS of (q/p)_DEM, and the largest absolute difference of volumetric
strain.
"""
import os
import shutil

import numpy as np
from mpi4py import MPI

from yade_rve.file_io import read_csv, save_figure

from coupling.rve_files import rve_of, yade_rve
from coupling.scenes.biaxial import BiaxialSpecimen


def run_biaxial_with_reference(args, title, observers=()):
    """The demos' shared steps: run the biaxial specimen of ``args`` (watched by ``observers``), then compare
    with pure DEM."""
    from coupling.run import run
    spec = BiaxialSpecimen(nx=args.mesh[0], ny=args.mesh[1], pressure=args.pressure,
                           strain_per_step=args.strain_per_step)
    return run(spec, args, title, alongside=None if args.no_reference else lambda: against_reference(args, title=title),
               observers=observers)


def deviations(ms, ref):
    """(relative RMS of q/p, max abs volumetric-strain difference) of multiscale vs reference columns."""
    ea, er = -ms["axial_strain"], -ref["axial_strain"]
    order = np.argsort(er)
    keep = ea <= er.max() + 1e-12
    ratio_ref = np.interp(ea[keep], er[order], (ref["q"] / ref["p"])[order])
    ev_ref = np.interp(ea[keep], er[order], ref["volumetric_strain"][order])
    ratio = (ms["q"] / ms["p"])[keep]
    rms = np.sqrt(np.mean((ratio - ratio_ref) ** 2)) / np.sqrt(np.mean(ratio_ref ** 2))
    return float(rms), float(np.max(np.abs(ms["volumetric_strain"][keep] - ev_ref)))


def against_reference(args, title, test="biaxial"):
    """Run the pure-DEM reference ``test`` (biaxial, or triaxial for a 3D RVE) on rank 0, write reference.csv
    and response.png, print deviations."""
    if MPI.COMM_WORLD.rank != 0:
        return None
    out = os.path.abspath(args.out)
    ms = read_csv(os.path.join(out, "response.csv"))
    strain = abs(ms["axial_strain"][-1])
    rve = rve_of(args, dim=3 if test == "triaxial" else 2)
    ref_dir = os.path.join(out, "work", "reference")
    yade_rve("reference", "--rve", rve, "--test", test, "--pressure", args.pressure, "--axial-strain",
             strain, "--strain-per-step", args.dem_strain_rate, "--out", ref_dir,
             log=os.path.join(out, "logs", "reference.log"))
    shutil.copyfile(os.path.join(ref_dir, "response.csv"), os.path.join(out, "reference.csv"))
    ref = read_csv(os.path.join(out, "reference.csv"))
    rms, dev_ev = deviations(ms, ref)
    print(f"{title} vs pure DEM to axial strain {strain:.4f}: q/p RMS deviation {100 * rms:.2f} %, "
          f"largest volumetric-strain difference {100 * dev_ev:.3f} % (absolute)")
    plot(ms, ref, os.path.join(out, "response.png"), title,
         "q / p = sqrt(3 J2) / (-tr(sigma) / 3)" if test == "triaxial" else None)
    return rms, dev_ev


def plot(ms, ref, path, title, ratio_label=None):
    """Stress ratio and volumetric strain against axial strain (compression positive), like Fig. 4."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for data, style, label in ((ms, "o-", "multiscale FEM x DEM"), (ref, "-", "pure DEM (one RVE)")):
        ax[0].plot(-100 * data["axial_strain"], data["q"] / data["p"], style, ms=3, label=label)
        ax[1].plot(-100 * data["axial_strain"], 100 * data["volumetric_strain"], style, ms=3, label=label)
    ax[0].set_ylabel(ratio_label or "q / p = (s1 - s3) / ((s1 + s3) / 2)")
    ax[1].set_ylabel("volumetric strain (%), dilation positive")
    for a in ax:
        a.set_xlabel("axial strain (%), compression positive")
        a.grid(alpha=0.3)
    ax[0].legend()
    fig.suptitle(title)
    save_figure(fig, path)
