"""Comparison of a multiscale biaxial run with the pure-DEM biaxial test of its RVE.

Deviation measures (over the multiscale rows, the reference interpolated at
their axial strains): RMS of (q/p)_FEM - (q/p)_DEM relative to the RMS of
(q/p)_DEM, and the largest absolute difference of volumetric strain.
"""
import os
import shutil

import numpy as np
from mpi4py import MPI

from .run import read_csv
from .rve_files import prepared_rve, yade_rve


def run_biaxial_with_reference(args, title):
    """The demos' shared steps: run the biaxial specimen of ``args``, then compare with pure DEM."""
    from .run import run
    from .specimen import BiaxialSpecimen
    spec = BiaxialSpecimen(nx=args.mesh[0], ny=args.mesh[1], pressure=args.pressure,
                           strain_per_step=args.strain_per_step)
    rows = run(spec, args, title)
    if not args.no_reference:
        against_reference(args, title=title)
    return rows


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


def against_reference(args, title):
    """Run the pure-DEM reference (rank 0), write reference.csv and response.png, print deviations."""
    if MPI.COMM_WORLD.rank != 0:
        return None
    out = os.path.abspath(args.out)
    ms = read_csv(os.path.join(out, "response.csv"))
    strain = abs(ms["axial_strain"][-1])
    rve = args.rve or prepared_rve(args.particles, args.pressure, args.seed)
    ref_dir = os.path.join(out, "work", "reference")
    yade_rve("reference", "--rve", rve, "--test", "biaxial", "--pressure", args.pressure, "--axial-strain",
             strain, "--strain-per-step", args.dem_strain_rate, "--out", ref_dir,
             log=os.path.join(out, "logs", "reference.log"))
    shutil.copyfile(os.path.join(ref_dir, "response.csv"), os.path.join(out, "reference.csv"))
    ref = read_csv(os.path.join(out, "reference.csv"))
    rms, dev_ev = deviations(ms, ref)
    print(f"{title} vs pure DEM to axial strain {strain:.4f}: q/p RMS deviation {100 * rms:.2f} %, "
          f"largest volumetric-strain difference {100 * dev_ev:.3f} % (absolute)")
    plot(ms, ref, os.path.join(out, "response.png"), title)
    return rms, dev_ev


def plot(ms, ref, path, title):
    """Stress ratio and volumetric strain against axial strain (compression positive), like Fig. 4."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for data, style, label in ((ms, "o-", "multiscale FEM x DEM"), (ref, "-", "pure DEM (one RVE)")):
        ax[0].plot(-100 * data["axial_strain"], data["q"] / data["p"], style, ms=3, label=label)
        ax[1].plot(-100 * data["axial_strain"], 100 * data["volumetric_strain"], style, ms=3, label=label)
    ax[0].set_ylabel("q / p = (s1 - s3) / ((s1 + s3) / 2)")
    ax[1].set_ylabel("volumetric strain (%), dilation positive")
    for a in ax:
        a.set_xlabel("axial strain (%), compression positive")
        a.grid(alpha=0.3)
    ax[0].legend()
    fig.suptitle(title)
    save_figure(fig, path)


def save_figure(fig, path, dpi=110):
    """Lay out, write atomically (temporary name, then rename) and close a matplotlib figure."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    os.replace(tmp, path)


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
        rve = args.rve or prepared_rve(args.particles, args.pressure, args.seed, loose=True)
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


def cavity_report(args, spec):
    """After a cavity-inflation run (rank 0): peak and localisation report, and response.png (Fig. 10b)."""
    if MPI.COMM_WORLD.rank != 0:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = os.path.abspath(args.out)
    r = read_csv(os.path.join(out, "response.csv"))
    i = int(np.argmax(r["differential_pressure"]))
    loc = np.where(r["localised"] > 0)[0]
    print(f"peak differential cavity pressure {r['differential_pressure'][i] / 1e3:.1f} kPa at inflation "
          f"{1e3 * r['inflation'][i]:.2f} mm (step {int(r['step'][i])}); "
          + (f"localisation starts at step {int(r['step'][loc[0]])} (inflation {1e3 * r['inflation'][loc[0]]:.2f} mm, "
             f"ring ratio {r['localisation_ratio'][loc[0]]:.2f} > {spec.localisation_ratio:g})" if len(loc)
             else f"no localisation detected (largest ring ratio {r['localisation_ratio'].max():.2f})"))
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.plot(1e3 * r["inflation"], r["differential_pressure"] / 1e3, "o-", ms=3)
    if len(loc):
        ax.axvline(1e3 * r["inflation"][loc[0]], color="k", ls=":", lw=1, label="localisation starts")
        ax.legend(fontsize=8)
    ax.set_xlabel("cavity inflation u_c (mm)")
    ax.set_ylabel("differential cavity pressure p_c - p_0 (kPa)")
    ax.set_title(f"cavity inflation, {spec.nr} x {spec.nt} elements", fontsize=9)
    ax.grid(alpha=0.3)
    save_figure(fig, os.path.join(out, "response.png"))
    return r
