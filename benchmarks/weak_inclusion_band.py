"""Where the shear band of the weak-inclusion specimen forms, on 1 and 2 MPI ranks and with 1 and 2 workers
(issue 42: the band must start at the imperfection, not where round-off puts it).

Case: ``demos/weak_inclusion.py`` at its quick default (106 six-node triangles of 100-disc RVEs, loose ones in
the inclusion, 40 steps to 5 % axial strain), without the micro output.  Each run's band is its last step's
accumulated deviatoric strain per cell (fields.xdmf, read with meshio).  Against the first layout it is
compared by the correlation of the two cell fields and by the distance between their most strained cells,
in elements (the element size far from the inclusion, 12.5 mm).  Floors: correlation >= 0.98, peaks within
one element.  benchmarks/band_location.py has the same comparison for a uniform specimen.

Usage: scripts/py benchmarks/weak_inclusion_band.py
Writes benchmarks/results/weak_inclusion_band.csv and weak_inclusion_band.png.
"""
import os
import shutil
import subprocess
import tempfile
import time

import numpy as np

from band_location import band
from runner import PY, ROOT, write_figure, write_rows

LAYOUTS = [("1 rank, 2 workers", 0, 2), ("1 rank, 1 worker", 0, 1), ("2 ranks, 1 worker each", 2, 1),
           ("2 ranks, 2 workers each", 2, 2)]
ELEMENT = 0.05 / 4  # m, the quick default's element size away from the inclusion
INCLUSION = (0.018, 0.040)  # m, its centre (demos/weak_inclusion.py)


def run(out, ranks, workers):
    cmd = ([shutil.which("mpirun"), "-n", str(ranks), "--oversubscribe"] if ranks else []) + [
        PY, os.path.join(ROOT, "demos", "weak_inclusion.py"), "--out", out, "--overwrite", "--no-micro",
        "--workers", str(workers)]
    print("running", f"{ranks or 1} rank(s) x {workers} worker(s)", flush=True)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if p.returncode != 0:
        raise SystemExit(f"run failed ({p.returncode}):\n{p.stdout[-3000:]}")
    return time.perf_counter() - t0


def main():
    rows, fields = [], {}
    with tempfile.TemporaryDirectory() as work:
        seconds = {}
        for layout, ranks, workers in LAYOUTS:
            out = os.path.join(work, layout.replace(" ", "_").replace(",", ""))
            seconds[layout] = run(out, ranks, workers)
            fields[layout] = band(out)
    c0, s0 = fields[LAYOUTS[0][0]]
    for layout, _, _ in LAYOUTS:
        c, s = fields[layout]
        peak = c[np.argmax(s)]
        rows.append(dict(layout=layout, correlation=float(np.corrcoef(s0, s)[0, 1]),
                         peak_shift_elements=float(np.linalg.norm(peak - c0[np.argmax(s0)]) / ELEMENT),
                         peak_from_inclusion_mm=1e3 * float(np.linalg.norm(peak - np.array(INCLUSION))),
                         max_strain=float(s.max()), wall_seconds=seconds[layout]))
        print(f"{layout:>24}: correlation {rows[-1]['correlation']:.4f}, peak moved "
              f"{rows[-1]['peak_shift_elements']:.2f} elements, {rows[-1]['peak_from_inclusion_mm']:.1f} mm from "
              f"the inclusion's centre, {seconds[layout]:.0f} s")
    write_rows("weak_inclusion_band.csv", rows)
    chart(fields)


def chart(fields):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle
    fig, axes = plt.subplots(1, len(LAYOUTS), figsize=(2.4 * len(LAYOUTS), 4.6))
    top = max(s.max() for _, s in fields.values())
    for ax, (layout, _, _) in zip(axes, LAYOUTS):
        c, s = fields[layout]
        ax.tricontourf(1e3 * c[:, 0], 1e3 * c[:, 1], s, levels=20, vmin=0, vmax=top, cmap="viridis")
        ax.add_patch(Circle((1e3 * INCLUSION[0], 1e3 * INCLUSION[1]), 7, fill=False, color="w", lw=1))
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(layout, fontsize=8)
    fig.suptitle("weak inclusion: accumulated deviatoric strain at 5 % axial strain (white: the loose zone)",
                 fontsize=9)
    write_figure(fig, "weak_inclusion_band.png")


if __name__ == "__main__":
    main()
