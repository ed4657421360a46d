"""The strip footing against Prandtl's bearing capacity with the RVE's friction angles: the demo's report."""
import math

import numpy as np


def prandtl_bearing(phi, surcharge):
    """Weightless-soil bearing capacity (Pa) of a strip footing with the surcharge beside it: q N_q."""
    nq = math.exp(math.pi * math.tan(phi)) * math.tan(math.pi / 4 + phi / 2) ** 2
    return surcharge * nq


def footing_report(args, spec):
    """Rank 0: the RVE's pure-DEM biaxial test at the surcharge, its friction angles, Prandtl's bearing
    capacities, against the peak bearing pressure; writes reference.csv, bearing.json and response.png."""
    import json
    import os
    from mpi4py import MPI
    from yade_rve.file_io import atomic_write_text, read_csv, save_figure
    from coupling.comparisons.friction_angles import rve_friction_angles
    if MPI.COMM_WORLD.rank != 0:
        return None
    out = os.path.abspath(args.out)
    ms = read_csv(os.path.join(out, "response.csv"))
    phi_peak, phi_cv = rve_friction_angles(args)
    result = dict(phi_peak_deg=math.degrees(phi_peak), phi_last_deg=math.degrees(phi_cv),
                  prandtl_peak=prandtl_bearing(phi_peak, spec.surcharge),
                  prandtl_last=prandtl_bearing(phi_cv, spec.surcharge),
                  bearing_max=float(np.max(ms["bearing_pressure"])),
                  settlement_at_max=float(ms["settlement"][int(np.argmax(ms["bearing_pressure"]))]))
    atomic_write_text(os.path.join(out, "bearing.json"), json.dumps(result, indent=1))
    print(f"footing: largest bearing pressure {result['bearing_max'] / 1e3:.1f} kPa "
          f"at {1000 * result['settlement_at_max']:.1f} mm; "
          f"Prandtl (weightless, q N_q) with the RVE's friction angle {result['phi_peak_deg']:.1f} deg (peak): "
          f"{result['prandtl_peak'] / 1e3:.0f} kPa, with {result['phi_last_deg']:.1f} deg (last): "
          f"{result['prandtl_last'] / 1e3:.0f} kPa")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(1000 * ms["settlement"], ms["bearing_pressure"] / 1e3, "o-", ms=3, label="multiscale FEM x DEM")
    for key, style in (("prandtl_peak", "--"), ("prandtl_last", ":")):
        phi = result["phi_peak_deg" if key == "prandtl_peak" else "phi_last_deg"]
        ax.axhline(result[key] / 1e3, ls=style, color="k", lw=1, label=f"Prandtl q N_q, phi = {phi:.1f} deg")
    ax.set_xlabel("settlement (mm)")
    ax.set_ylabel("bearing pressure (kPa)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"strip footing, B = {2 * spec.half_width:.2f} m, surcharge {spec.surcharge / 1e3:.0f} kPa")
    save_figure(fig, os.path.join(out, "response.png"))
    return result
