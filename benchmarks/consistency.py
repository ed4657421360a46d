"""What the consistent updated Lagrangian changes: the cavity quick default, this code against a previous one.

The previous formulation (before issue 15) integrated the end-of-step Cauchy stress on the last converged
mesh and the outer pressure on its faces; the current one uses the step's first Piola stress there and
follower pressures on the current surface (Nanson), and takes the cavity pressure from the solver's own
residual.  Runs ``demos/cavity_inflation.py`` (quick default, no micro output) in this checkout and, with
``--previous DIR``, in another checkout (e.g. ``git worktree add DIR 28f87f5``), in one session.

Usage: scripts/py benchmarks/consistency.py [--previous DIR]
Writes benchmarks/results/cavity_consistency.csv and .png, and the current quick default's response as
cavity_quick.csv and .png (the README's cavity figure).
"""
import argparse
import os
import shutil
import subprocess
import tempfile

import numpy as np

from runner import RESULTS, ROOT, write_rows


def cavity(checkout, out):
    from yade_rve.file_io import read_csv
    cmd = [os.path.join(checkout, "scripts", "py"), os.path.join(checkout, "demos", "cavity_inflation.py"),
           "--out", out, "--overwrite", "--no-micro"]
    print("running", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=checkout)
    return read_csv(os.path.join(out, "response.csv"))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--previous", help="a checkout of the previous formulation")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as work:
        runs = {"consistent": cavity(ROOT, os.path.join(work, "now"))}
        for ext in ("csv", "png"):
            shutil.copyfile(os.path.join(work, "now", "response." + ext), os.path.join(RESULTS, "cavity_quick." + ext))
        if args.previous:
            runs["previous"] = cavity(os.path.abspath(args.previous), os.path.join(work, "before"))
    now = runs["consistent"]
    rows = []
    for i in range(len(now["step"])):
        row = dict(step=int(now["step"][i]), inflation=now["inflation"][i],
                   differential_pressure=now["differential_pressure"][i],
                   ring_ratio=now["localisation_ratio"][i], iterations=now["iterations"][i])
        if "previous" in runs:
            b = runs["previous"]
            row.update(previous_differential_pressure=b["differential_pressure"][i],
                       previous_ring_ratio=b["localisation_ratio"][i], previous_iterations=b["iterations"][i])
        rows.append(row)
    write_rows("cavity_consistency.csv", rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from yade_rve.file_io import save_figure
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name, style in (("consistent", "C0o-"), ("previous", "C3s--")):
        if name in runs:
            r = runs[name]
            ax[0].plot(1e3 * r["inflation"], r["differential_pressure"] / 1e3, style, ms=3, label=name)
            ax[1].plot(1e3 * r["inflation"], r["localisation_ratio"], style, ms=3, label=name)
    ax[0].set_ylabel("p_c - p0 (kPa)")
    ax[1].set_ylabel("ring ratio (max / median deviatoric increment)")
    for a in ax:
        a.set_xlabel("cavity inflation (mm)")
        a.grid(alpha=0.3)
        a.legend()
    fig.suptitle("cavity quick default: consistent updated Lagrangian vs the previous formulation")
    save_figure(fig, os.path.join(RESULTS, "cavity_consistency.png"))
    if "previous" in runs:
        a, b = now["differential_pressure"][1:], runs["previous"]["differential_pressure"][1:]
        print(f"p_c - p0: largest difference {np.max(np.abs(a - b)) / 1e3:.2f} kPa "
              f"({100 * np.max(np.abs(a - b) / np.abs(b)):.1f} % of the previous), peak {a.max() / 1e3:.1f} against "
              f"{b.max() / 1e3:.1f} kPa")


if __name__ == "__main__":
    main()
