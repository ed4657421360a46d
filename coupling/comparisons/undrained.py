"""The undrained biaxial specimen against the pure-DEM constant-volume test: deviations, plot, report."""
import os
import shutil

import numpy as np
from mpi4py import MPI

from yade_rve.file_io import read_csv, save_figure


def undrained_deviations(ms, ref):
    """(q, p', excess pore pressure) RMS deviations of multiscale vs pure-DEM undrained columns, the reference
    interpolated at the multiscale axial strains: q and p' relative to the reference's RMS, the excess pore
    pressure relative to its largest magnitude."""
    ea, er = -ms["axial_strain"], -ref["axial_strain"]
    order = np.argsort(er)
    keep = ea <= er.max() + 1e-12
    out = []
    for col, scale in (("q", None), ("p", None), ("excess_pore_pressure", "peak")):
        r = np.interp(ea[keep], er[order], ref[col][order])
        rms = float(np.sqrt(np.mean((ms[col][keep] - r) ** 2)))
        out.append(rms / (np.max(np.abs(ref[col])) if scale else np.sqrt(np.mean(r ** 2))))
    return tuple(out)


def against_undrained_reference(args, spec, title):
    """Rank 0: the pure-DEM reference of the same RVE (undrained with the pore fluid as a volumetric spring when
    no boundary drains, else the drained biaxial test at the effective pressure), reference.csv, response.png,
    deviations printed; returns them."""
    if MPI.COMM_WORLD.rank != 0:
        return None
    from coupling.comparisons.biaxial import deviations
    from coupling.rve_files import rve_of, yade_rve
    out = os.path.abspath(args.out)
    ms = read_csv(os.path.join(out, "response.csv"))
    strain = abs(ms["axial_strain"][-1])
    ref_dir = os.path.join(out, "work", "reference")
    fl = spec.fluid
    undrained = not fl.drained
    test = (["--test", "undrained-biaxial", "--pressure", args.pressure, "--pore-pressure", fl.pore_pressure,
             "--fluid-modulus", fl.bulk_modulus] if undrained else
            ["--test", "biaxial", "--pressure", args.pressure - fl.pore_pressure])
    yade_rve("reference", "--rve", rve_of(args, dim=2), *test, "--axial-strain", strain, "--strain-per-step",
             args.dem_strain_rate, "--out", ref_dir, log=os.path.join(out, "logs", "reference.log"))
    shutil.copyfile(os.path.join(ref_dir, "response.csv"), os.path.join(out, "reference.csv"))
    ref = read_csv(os.path.join(out, "reference.csv"))
    if undrained:
        dq, dp, du = undrained_deviations(ms, ref)
        result = dict(kind="undrained", q_rms=dq, p_rms=dp, excess_pore_pressure_rms=du)
        print(f"{title} vs pure-DEM undrained test to axial strain {strain:.4f}: q RMS {100 * dq:.2f} %, p' RMS "
              f"{100 * dp:.2f} %, excess pore pressure RMS {100 * du:.2f} % of its peak")
    else:
        rms, dev_ev = deviations(ms, ref)
        result = dict(kind="drained", q_over_p_rms=rms, volumetric_strain_max=dev_ev)
        print(f"{title} vs pure-DEM drained biaxial test to axial strain {strain:.4f}: q/p RMS {100 * rms:.2f} %, "
              f"largest volumetric-strain difference {100 * dev_ev:.3f} %")
    plot(ms, ref, os.path.join(out, "response.png"), title)
    return result


def plot(ms, ref, path, title):
    """response.png: the effective stress path q - p' and the excess pore pressure against axial strain."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(ms["p"] / 1e3, ms["q"] / 1e3, "o-", ms=3, label="multiscale FEM x DEM")
    b.plot(-100 * ms["axial_strain"], ms["excess_pore_pressure"] / 1e3, "o-", ms=3, label="multiscale FEM x DEM")
    if ref is not None:
        a.plot(ref["p"] / 1e3, ref["q"] / 1e3, "k-", lw=1, label="pure DEM, same RVE")
        if "excess_pore_pressure" in ref:
            b.plot(-100 * ref["axial_strain"], ref["excess_pore_pressure"] / 1e3, "k-", lw=1,
                   label="pure DEM, same RVE")
    a.set_xlabel("p' (kPa)")
    a.set_ylabel("q (kPa)")
    b.set_xlabel("axial strain (%)")
    b.set_ylabel("excess pore pressure (kPa)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    save_figure(fig, path)
