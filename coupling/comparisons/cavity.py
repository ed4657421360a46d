"""Cavity inflation against Lame's elastic solution and the RVE's strength: the demo's report and pictures."""
import os

import numpy as np
from mpi4py import MPI

from yade_rve.file_io import read_csv, save_figure


def lame_radial_displacement(r, r_in, r_out, u_in, p_out, young, poisson):
    """Plane-strain Lame solution u(r) = A r + B / r with u(r_in) = u_in and sigma_rr(r_out) = -p_out."""
    lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
    mu = young / (2 * (1 + poisson))
    # sigma_rr = 2 (lam + mu) A - 2 mu B / r^2
    m = np.array([[r_in, 1 / r_in], [2 * (lam + mu), -2 * mu / r_out ** 2]])
    a, b = np.linalg.solve(m, [u_in, -p_out])
    return a * np.asarray(r) + b / np.asarray(r)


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
