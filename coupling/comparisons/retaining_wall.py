"""The retaining wall against Rankine's earth pressures with the RVE's friction angles: the demo's report."""
import math

import numpy as np


def rankine(phi):
    """Rankine's active and passive earth-pressure coefficients (K_a, K_p) for the friction angle ``phi``
    (rad), a smooth vertical wall and a horizontal surface."""
    ka = (1 - math.sin(phi)) / (1 + math.sin(phi))
    return ka, 1 / ka


def wall_report(out, runs, spec, phi_peak, phi_last):
    """Rank 0: K against wall displacement for the finished ``runs`` ({mode: response columns}) with
    Rankine's K_a and K_p at the RVE's peak and last friction angles; returns the comparison (written as
    earth_pressure.json and response.png in ``out``)."""
    import json
    import os
    from yade_rve.file_io import atomic_write_text, save_figure
    result = dict(phi_peak_deg=math.degrees(phi_peak), phi_last_deg=math.degrees(phi_last),
                  rankine_peak=dict(zip(("Ka", "Kp"), rankine(phi_peak))),
                  rankine_last=dict(zip(("Ka", "Kp"), rankine(phi_last))),
                  K_at_rest=float(next(iter(runs.values()))["earth_pressure_coefficient"][0]),
                  jaky_K0=1 - math.sin(phi_peak))
    for mode, ms in runs.items():
        k = ms["earth_pressure_coefficient"]
        result[mode] = dict(K_min=float(np.min(k)), K_max=float(np.max(k)), K_last=float(k[-1]),
                            displacement_last=float(ms["wall_displacement"][-1]))
    atomic_write_text(os.path.join(out, "earth_pressure.json"), json.dumps(result, indent=1))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for mode, ms in runs.items():
        ax.plot(100 * ms["displacement_ratio"], ms["earth_pressure_coefficient"], "o-", ms=3,
                label=f"multiscale, {mode}")
    for key, style, phi in (("rankine_peak", "--", result["phi_peak_deg"]),
                            ("rankine_last", ":", result["phi_last_deg"])):
        for which in ("Ka", "Kp"):
            if (which == "Ka" and "active" in runs) or (which == "Kp" and "passive" in runs):
                ax.axhline(result[key][which], ls=style, color="k", lw=1,
                           label=f"Rankine {which}, phi = {phi:.1f} deg")
    ax.set_yscale("log")
    ax.set_xlabel("wall displacement / wall height (%), away from the soil positive")
    ax.set_ylabel("K = earth pressure / surcharge")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title(f"smooth retaining wall, surcharge {spec.surcharge / 1e3:.0f} kPa")
    save_figure(fig, os.path.join(out, "response.png"))
    return result
