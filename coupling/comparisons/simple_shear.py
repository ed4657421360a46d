"""Cyclic simple shear against the pure-DEM cyclic test of the same RVE: deviations, plot and report."""
import os
import shutil

import numpy as np
from mpi4py import MPI

from yade_rve.file_io import read_csv, save_figure

from coupling.rve_files import rve_of, yade_rve


def path_length(shear_strain):
    """Accumulated |d gamma| along a response (the parameter that orders a cyclic path)."""
    g = np.asarray(shear_strain, float)
    return np.concatenate([[0.0], np.cumsum(np.abs(np.diff(g)))])


def cyclic_deviations(ms, ref, amplitude_stress):
    """Multiscale single element vs pure-DEM cyclic simple shear.

    Returns dict: ``tau_rms`` (RMS of the shear-stress difference at equal accumulated shear strain,
    relative to ``amplitude_stress``), ``sn_rms`` (the same for the normal stress, relative to the initial
    normal stress), ``turning_strain`` (largest difference of the shear strain at the matching turning
    points, absolute) and the number of turning points compared."""
    lam_m, lam_r = path_length(ms["shear_strain"]), path_length(ref["shear_strain"])
    keep = lam_m <= lam_r[-1] + 1e-12
    tau_r = np.interp(lam_m[keep], lam_r, ref["sxy"])
    sn_r = np.interp(lam_m[keep], lam_r, ref["syy"])
    sn0 = abs(ref["syy"][0])
    tau_rms = float(np.sqrt(np.mean((ms["shear_stress"][keep] - tau_r) ** 2)) / amplitude_stress)
    sn_rms = float(np.sqrt(np.mean((ms["normal_stress"][keep] - sn_r) ** 2)) / sn0)
    tm = np.where(np.diff(ms["reversals"]) > 0)[0] + 1  # the multiscale row that reached the turn
    tr = np.where(np.diff(ref["cycle"]) > 0)[0]          # the reference's last row before it turned
    n = min(len(tm), len(tr))
    gap = float(np.max(np.abs(ms["shear_strain"][tm[:n]] - ref["shear_strain"][tr[:n]]))) if n else float("nan")
    return dict(tau_rms=tau_rms, sn_rms=sn_rms, turning_strain=gap, turning_points=n)


def plot_cyclic(ms, ref, path, title):
    """Fig. 8: (a) shear stress against shear strain loops, (b) the stress path: shear stress against
    the mean stress p of the RVEs (kPa, compression positive), multiscale and (if given) pure DEM."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    series = [(ms["shear_strain"], ms["shear_stress"], ms["p"], "o-", "multiscale FEM x DEM")]
    if ref is not None:
        series.append((ref["shear_strain"], ref["sxy"], ref["p"], "-", "pure DEM (one RVE)"))
    for g, tau, p, style, label in series:
        ax[0].plot(100 * g, tau / 1e3, style, ms=2, lw=1, label=label)
        ax[1].plot(p / 1e3, tau / 1e3, style, ms=2, lw=1, label=label)
    ax[0].set_xlabel("shear strain (%)")
    ax[0].set_ylabel("shear stress (kPa)")
    ax[1].set_xlabel("mean stress p (kPa, compression positive)")
    ax[1].set_ylabel("shear stress (kPa)")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle(title)
    save_figure(fig, path)


def cyclic_report(args, spec, title, reference=False):
    """After a cyclic simple-shear run (rank 0): liquefaction report, loops plot and, with ``reference``,
    the pure-DEM cyclic test of the same RVE under the same control (reference.csv) and the deviations."""
    if MPI.COMM_WORLD.rank != 0:
        return None
    out = os.path.abspath(args.out)
    ms = read_csv(os.path.join(out, "response.csv"))
    ref, dev = None, None
    if reference and not args.no_reference:
        rve = rve_of(args, dim=2, loose=True)
        ref_dir = os.path.join(out, "work", "reference")
        control = (["--constant-volume", "--amplitude", spec.amplitude] if spec.constant_volume
                   else ["--amplitude", spec.amplitude])
        yade_rve("reference", "--rve", rve, "--test", "cyclic-simple-shear", "--pressure", args.pressure,
                 "--cycles", spec.cycles, "--strain-per-step", args.dem_strain_rate, *control, "--out", ref_dir,
                 log=os.path.join(out, "logs", "reference.log"))
        shutil.copyfile(os.path.join(ref_dir, "response.csv"), os.path.join(out, "reference.csv"))
        ref = read_csv(os.path.join(out, "reference.csv"))
        scale = spec.amplitude if not spec.constant_volume else float(np.max(np.abs(ref["sxy"])))
        dev = cyclic_deviations(ms, ref, scale)
        print(f"{title} vs pure DEM: shear stress RMS {100 * dev['tau_rms']:.2f} % of "
              f"{scale / 1e3:.1f} kPa, normal stress RMS {100 * dev['sn_rms']:.2f} % of the initial, "
              f"largest turning-point shear strain difference {100 * dev['turning_strain']:.3f} % "
              f"over {dev['turning_points']} turning points")
    liquefied = np.where(ms["liquefied"] > 0)[0]
    if len(liquefied):
        i = liquefied[0]
        print(f"liquefaction (mean p below {100 * spec.liquefaction_ratio:g} % of its initial "
              f"{ms['p'][0] / 1e3:.1f} kPa) at step {int(ms['step'][i])}, cycle {ms['cycle'][i]:.1f}")
    else:
        print(f"no liquefaction: mean p went from {ms['p'][0] / 1e3:.1f} to {ms['p'][-1] / 1e3:.1f} kPa "
              f"(lowest {ms['p'].min() / 1e3:.1f} kPa) over {ms['cycle'][-1]:.1f} cycles")
    plot_cyclic(ms, ref, os.path.join(out, "response.png"), title)
    return dev
