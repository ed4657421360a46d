"""Terzaghi consolidation on the u-p solver (elastic test double): the error's convergence with the mesh and
the time step.  Prints and saves results/consolidation.csv and .png.

Errors at T = 0.1, 0.3 and 0.6: the pore pressure's largest deviation along the column's axis relative to
the initial excess p0, and the settlement's relative deviation, against the series solution
(coupling/scenes/consolidation.py).  Mesh study at dT = 0.0005; time-step study on 32 elements.
"""
import csv
import os
import time

from benchmarks.runner import RESULTS
from coupling.scenes.consolidation import Column, run_column
from coupling.comparisons.consolidation import errors

FACTORS = (0.1, 0.3, 0.6)


def main():
    c = Column()
    times = [c.time_of(T) for T in FACTORS]
    rows = []
    for study, cells, dT in ([("mesh", n, 0.0005) for n in (4, 8, 16, 32)]
                             + [("time step", 32, d) for d in (0.008, 0.004, 0.002, 0.001)]):
        t0 = time.perf_counter()
        res, _ = run_column(c, cells, c.time_of(dT), times)
        err = errors(c, res)
        for T, t in zip(FACTORS, times):
            rows.append(dict(study=study, cells=cells, dT=dT, T=T, pressure_error=err[t][0],
                             settlement_error=err[t][1], seconds=time.perf_counter() - t0))
            print(f"{study:9s} cells {cells:3d} dT {dT:.4f} T {T:.1f}: pore pressure {100 * err[t][0]:.3f} % of p0, "
                  f"settlement {100 * err[t][1]:.3f} %", flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "consolidation.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, study, key in ((axes[0], "mesh", "cells"), (axes[1], "time step", "dT")):
        for T in FACTORS:
            sel = [r for r in rows if r["study"] == study and r["T"] == T]
            x = [1 / r["cells"] if key == "cells" else r["dT"] for r in sel]
            ax.loglog(x, [r["pressure_error"] for r in sel], "o-", label=f"pore pressure, T = {T}")
            ax.loglog(x, [r["settlement_error"] for r in sel], "s--", label=f"settlement, T = {T}")
        ax.set_xlabel("element size / H" if key == "cells" else "time step dT = c_v dt / H^2")
        ax.set_ylabel("error (relative)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        ax.set_title(f"Terzaghi consolidation: {study} study")
    fig.tight_layout()
    fig.savefig(os.path.join(RESULTS, "consolidation.png"), dpi=90)
    print("wrote", os.path.join(RESULTS, "consolidation.csv"))


if __name__ == "__main__":
    main()
