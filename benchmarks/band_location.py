"""Where the shear band forms: one packing everywhere against a field of packings, on 1 and 2 MPI ranks and
1 and 2 workers (issue 18, ``--rve-field``).

Case: biaxial compression, 4 x 8 Q1 elements (128 Gauss points) of 100-disc RVEs, 32 steps of 0.125 % to
4 % axial strain, well past the peak; no reference, micro output or checkpoints.  Each run's band is its
last step's accumulated deviatoric strain per cell (fields.xdmf, read with meshio).  Against the first run
of its kind (1 rank, 2 workers) it is compared by the correlation of the two cell fields and by the
distance between the centroids of their 15 % most strained cells (mm).  With one packing the material is
uniform and the band's place is picked by round-off, which differs between partitions and between worker
counts (migrated RVEs restart from scene strings); with ``--rve-field 8`` it is picked by the material.

Usage: scripts/py benchmarks/band_location.py
Writes benchmarks/results/band_location.csv and band_location.png.
"""
import os
import shutil
import subprocess
import tempfile

import numpy as np

from runner import PY, ROOT, write_figure, write_rows

CASE = ["--mesh", 4, 8, "--particles", 100, "--steps", 32, "--strain-per-step", 1.25e-3]
MATERIALS = {"one packing": [], "field of 8 packings": ["--rve-field", 8]}
LAYOUTS = [("1 rank, 2 workers", 0, 2), ("1 rank, 1 worker", 0, 1), ("2 ranks, 1 worker each", 2, 1)]
TOP = 0.15  # the share of the most strained cells that marks the band


def run(out, opts, ranks, workers):
    cmd = ([shutil.which("mpirun"), "-n", str(ranks), "--oversubscribe"] if ranks else []) + [
        PY, os.path.join(ROOT, "demos", "biaxial.py"), "--out", out, "--overwrite", "--no-reference", "--no-micro",
        "--checkpoint-every", "0", "--workers", str(workers), *map(str, CASE + opts)]
    print("running", " ".join(cmd[-len(CASE) - len(opts) - 2:]), f"ranks {ranks or 1}", flush=True)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if p.returncode != 0:
        raise SystemExit(f"run failed ({p.returncode}):\n{p.stdout[-3000:]}")


def band(out):
    """(cell centres (m, 2), last step's accumulated deviatoric strain per cell) of a run's fields.xdmf."""
    import meshio
    with meshio.xdmf.TimeSeriesReader(os.path.join(out, "fields.xdmf")) as reader:
        points, cells = reader.read_points_cells()
        _, _, cell_data = reader.read_data(reader.num_steps - 1)
    centres = points[cells[0].data][:, :, :2].mean(axis=1)
    return centres, np.asarray(cell_data["deviatoric_strain"][0], dtype=float)


def centroid(centres, strain):
    top = strain >= np.quantile(strain, 1 - TOP)
    return centres[top].mean(axis=0)


def main():
    rows, fields = [], {}
    with tempfile.TemporaryDirectory() as work:
        for mat, mopts in MATERIALS.items():
            for layout, ranks, workers in LAYOUTS:
                out = os.path.join(work, f"{mat}_{layout}".replace(" ", "_").replace(",", ""))
                run(out, mopts, ranks, workers)
                fields[mat, layout] = band(out)
    for mat in MATERIALS:
        c0, s0 = fields[mat, LAYOUTS[0][0]]
        for layout, _, _ in LAYOUTS:
            c, s = fields[mat, layout]
            rows.append(dict(material=mat, layout=layout, correlation=float(np.corrcoef(s0, s)[0, 1]),
                             centroid_shift_mm=1e3 * float(np.linalg.norm(centroid(c, s) - centroid(c0, s0))),
                             max_strain=float(s.max())))
            print(f"{mat:>20}, {layout:>24}: correlation {rows[-1]['correlation']:.3f}, band centroid moved "
                  f"{rows[-1]['centroid_shift_mm']:.1f} mm")
    write_rows("band_location.csv", rows)
    chart(fields)


def chart(fields):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(MATERIALS), len(LAYOUTS), figsize=(2.3 * len(LAYOUTS), 4.4 * len(MATERIALS)))
    for i, mat in enumerate(MATERIALS):
        top = max(fields[mat, layout][1].max() for layout, _, _ in LAYOUTS)  # one colour scale per row
        for j, (layout, _, _) in enumerate(LAYOUTS):
            c, s = fields[mat, layout]
            ax = axes[i, j]
            ax.scatter(1e3 * c[:, 0], 1e3 * c[:, 1], c=s, s=260, marker="s", cmap="viridis", vmin=0, vmax=top)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{mat}\n{layout}", fontsize=8)
    fig.suptitle("accumulated deviatoric strain at 4 % axial strain (cell values; one colour scale per row)",
                 fontsize=9)
    write_figure(fig, "band_location.png")


if __name__ == "__main__":
    main()
