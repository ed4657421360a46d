"""Why the bonded biaxial specimen is hard to converge, per Newton iteration and per RVE (issue 44).

The documented bonded biaxial command (``demos/biaxial.py --material bonded.json --mesh 4 8 --particles 400
--steps 40``: 128 RVEs of 400 discs bonded at 2e7 Pa, packing 1; micro output, pictures, checkpoints and the
pure-DEM reference off) run in this process, watched by an observer (coupling.api.Observer: the run is
unchanged).  For every RVE evaluation of every (sub)step attempt, at every Gauss point: the strain change
since the attempt's evaluation before (its first: since the converged state), the stress change the RVE
answered (the secant) and the change the tangent the Newton iteration used predicted (the Eq. 5 tangent of that
evaluation before, or of the converged state).  Their ratio ``secant . predicted / |predicted|^2`` is 1 where the
tangent is right, 0 where the RVE did not respond, below 0 where it softened against the tangent.  Per load
step, from the micro state the RVEs commit (yade_rve.homogenise.intact_bonds): which RVEs lost bonds in it,
how many.  At the end, the band: the cells' deviatoric strain against the share of their bonds broken.

Writes results/bonded_iterations.csv (per evaluation: step, attempt, iteration, continued, the medians of the
ratio over the RVEs that broke bonds in the step and over the others, the share below 0 of each, the relative
tangent error), results/bonded_iterations_steps.csv (per load step: strain, q/p, bonds broken, RVEs breaking,
evaluations, cuts) and results/bonded_iterations.png.
Usage: scripts/py benchmarks/bonded_iterations.py [--out DIR] [--plot-only]   (about 10 min)
"""
import argparse
import os
import runpy
import tempfile

import numpy as np

import bonded_runs
from coupling.api import Observer
from runner import ROOT, read_rows, write_figure, write_rows

STRENGTH = 2e7
COMMAND = ["--mesh", "4", "8", "--particles", "400", "--steps", "40"]
NOISE = 50.0  # Pa: a predicted stress change below this is not judged (the RVEs' stress noise is about this)


def strain_voigt(dH):
    """Small-strain Voigt strains [exx, eyy, gxy] (engineering shear) of displacement-gradient increments (n, 2, 2)."""
    return np.stack([dH[:, 0, 0], dH[:, 1, 1], dH[:, 0, 1] + dH[:, 1, 0]], axis=1)


def secant_ratios(d_strain, d_stress, tangent):
    """(ratio, relative error) per Gauss point of the stress change ``d_stress`` (n, 3) against the tangent's
    prediction ``tangent`` (n, 3, 3) @ ``d_strain`` (n, 3); NaN where the prediction is below NOISE."""
    pred = np.einsum("nij,nj->ni", tangent, d_strain)
    size = np.linalg.norm(pred, axis=1)
    ok = size > NOISE
    ratio = np.full(len(pred), np.nan)
    error = np.full(len(pred), np.nan)
    ratio[ok] = np.sum(d_stress[ok] * pred[ok], axis=1) / size[ok] ** 2
    error[ok] = np.linalg.norm(d_stress[ok] - pred[ok], axis=1) / np.maximum(np.linalg.norm(d_stress[ok], axis=1),
                                                                              NOISE)
    return ratio, error


class IterationRecorder(Observer):
    """Each (sub)step attempt's evaluations (strain, stress, tangent per Gauss point) and each load step's intact
    bonds per Gauss point; attempts begin where the Newton loop calls the solver's ``start``."""

    def __init__(self):
        self.attempts, self.step_bonds, self.rows, self.wrapped = [], [], [], False

    def _begin(self, solver, fraction):
        """A (sub)step attempt of ``fraction`` begins, from the solver's converged stress and tangent."""
        self.attempts.append(dict(step=solver.step_count + 1, fraction=float(fraction), evaluations=[],
                                  base=(np.array(solver.stress_conv, dtype=float).reshape(solver.q.n, -1),
                                        np.array(solver.tangent_conv, dtype=float).reshape(solver.q.n, 3, 3))))

    def _watch(self, solver):
        start = solver.start

        def watched(fraction):
            self._begin(solver, fraction)
            return start(fraction)
        solver.start = watched
        self.step_bonds.append(np.array(solver.micro["bonds"], dtype=float))
        self.wrapped = True

    def evaluation(self, solver, increments, stress, tangent, info, continued):
        if not self.wrapped:  # the first evaluation (the first step's predictor) precedes the first watched start
            self._watch(solver)
            self._begin(solver, 1.0)
        n = len(increments)
        self.attempts[-1]["evaluations"].append(dict(
            strain=strain_voigt(np.array(increments, dtype=float).reshape(n, 2, 2)), continued=bool(continued),
            stress=np.array(stress, dtype=float).reshape(n, -1), tangent=np.array(tangent, dtype=float).reshape(n, 3, 3)))

    def step(self, row, report, solver):
        self.step_bonds.append(np.array(solver.micro["bonds"], dtype=float))
        self.rows.append(dict(row))


def iteration_rows(recorder):
    """Per evaluation: the ratio's medians and shares below 0 over the breaking and the other RVEs of its step."""
    out = []
    for a_index, attempt in enumerate(recorder.attempts):
        k = attempt["step"]
        if k >= len(recorder.step_bonds):
            continue  # a step the run did not finish
        breaking = recorder.step_bonds[k - 1] - recorder.step_bonds[k] > 0
        stress, tangent = attempt["base"]
        strain = np.zeros((len(stress), 3))
        for i, ev in enumerate(attempt["evaluations"]):
            ratio, error = secant_ratios(ev["strain"] - strain, ev["stress"] - stress, tangent)
            row = dict(step=k, attempt=a_index, fraction=attempt["fraction"], iteration=i + 1, continued=ev["continued"],
                       judged=int(np.isfinite(ratio).sum()), breaking=int(breaking.sum()))
            for name, mask in (("breaking", breaking), ("intact", ~breaking)):
                r = ratio[mask & np.isfinite(ratio)]
                row[f"ratio_{name}"] = float(np.median(r)) if len(r) else np.nan
                row[f"below_0_{name}"] = float(np.mean(r < 0)) if len(r) else np.nan
                row[f"error_{name}"] = float(np.nanmedian(error[mask])) if np.isfinite(error[mask]).any() else np.nan
            out.append(row)
            strain, stress, tangent = ev["strain"], ev["stress"], ev["tangent"]
    return out


def step_rows(recorder):
    """Per load step: strain, q/p, the bonds broken in it (all RVEs), the RVEs breaking any and >= 5, evaluations."""
    out = []
    b = recorder.step_bonds
    for k, row in enumerate(recorder.rows, start=1):
        lost = b[k - 1] - b[k]
        out.append(dict(step=k, axial_strain=-row["axial_strain"], qp=row["q"] / row["p"], bonds_per_rve=float(b[k].mean()),
                        broken=float(lost.sum()), rves_breaking=int((lost > 0).sum()),
                        rves_breaking_5=int((lost >= 5).sum()), evaluations=int(row["iterations"]),
                        cuts=int(row["cuts"])))
    return out


def band(out):
    """(cell polygons, last deviatoric strain per cell, share of bonds broken per cell, their correlation)."""
    import meshio
    with meshio.xdmf.TimeSeriesReader(os.path.join(out, "fields.xdmf")) as reader:
        points, cells = reader.read_points_cells()
        first = reader.read_data(0)[2]
        _, u, last = reader.read_data(reader.num_steps - 1)
    xy = points[:, :2] + u["displacement"][:, :2]
    poly = xy[cells[0].data]
    dev = np.concatenate(last["deviatoric_strain"]).ravel()
    b0, b1 = (np.concatenate(f["intact_bonds"]).ravel() for f in (first, last))
    broken = 1 - b1 / b0
    return poly, dev, broken, float(np.corrcoef(dev, broken)[0, 1])


def plot(iters, steps, mapped, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    from matplotlib.collections import PolyCollection
    fig, axes = plt.subplots(1, 4, figsize=(12, 4.4), gridspec_kw=dict(width_ratios=[3, 3, 1.1, 1.1]))
    ax1, ax2 = axes[:2]
    e = {int(s["step"]): 100 * float(s["axial_strain"]) for s in steps}
    ax1.plot(list(e.values()), [float(s["qp"]) for s in steps], "k-o", ms=3, label="q/p (specimen)")
    ax1.set_xlabel("axial strain (%)")
    ax1.set_ylabel("q/p")
    tw = ax1.twinx()
    tw.bar(list(e.values()), [float(s["rves_breaking_5"]) for s in steps], width=0.08, color="tab:red", alpha=0.5,
           label="RVEs losing >= 5 bonds in the step")
    tw.set_ylabel("RVEs losing >= 5 bonds (of 128)")
    ax1.legend(fontsize=7, loc="upper left")
    tw.legend(fontsize=7, loc="lower right")
    for name, colour in (("breaking", "tab:red"), ("intact", "tab:blue")):
        x = [e[int(r["step"])] + 0.1 * (float(r["iteration"]) - 1) / 10 for r in iters]
        ax2.plot(x, [float(r[f"ratio_{name}"]) for r in iters], ".", color=colour, ms=4,
                 label=f"RVEs {'breaking bonds' if name == 'breaking' else 'keeping them'} in the step")
    ax2.axhline(1, color="k", lw=0.5)
    ax2.axhline(0, color="k", lw=0.5, ls=":")
    ax2.set_ylim(-0.6, 1.6)
    ax2.set_xlabel("axial strain (%) (+ iteration / 100)")
    ax2.set_ylabel("secant / tangent, median over RVEs")
    ax2.set_title("per Newton iteration", fontsize=9)
    ax2.legend(fontsize=7)
    if mapped is not None:
        poly, dev, broken, corr = mapped
        for j, (values, label) in enumerate(((dev, "deviatoric strain"), (broken, "share of bonds broken"))):
            ax = axes[2 + j]
            pc = PolyCollection(poly, array=values, cmap="viridis", edgecolors="none")
            ax.add_collection(pc)
            ax.autoscale()
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(label + (f"\n(correlation {corr:.2f})" if j else ""), fontsize=8)
            bar = fig.colorbar(pc, ax=ax, fraction=0.1, orientation="horizontal", pad=0.03)
            bar.locator = matplotlib.ticker.MaxNLocator(3)
            bar.update_ticks()
    fig.suptitle("bonded biaxial specimen (4 x 8, 400-disc RVEs, 2e7 Pa): tangent against secant, bonds broken",
                 fontsize=9)
    write_figure(fig, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", help="the run's output folder (kept; default a temporary one)")
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args()
    if args.plot_only:
        iters, steps = read_rows("bonded_iterations.csv"), read_rows("bonded_iterations_steps.csv")
        mapped = band(args.out) if args.out else None
    else:
        from coupling.comparisons.biaxial import run_biaxial_with_reference
        with tempfile.TemporaryDirectory() as scratch:
            out = args.out or os.path.join(scratch, "run")
            demo = runpy.run_path(os.path.join(ROOT, "demos", "biaxial.py"))
            argv = ["--out", out, *COMMAND, "--no-reference", "--no-micro", "--no-render", "--checkpoint-every", "0",
                    *bonded_runs.material_options(STRENGTH, scratch)]
            recorder = IterationRecorder()
            try:
                run_biaxial_with_reference(demo["arguments"](argv), "bonded biaxial, per iteration",
                                           observers=[recorder])
            except SystemExit as stop:  # a stopped run: what it did is still measured
                print(f"the run stopped ({stop}); its steps so far are measured")
            iters, steps = iteration_rows(recorder), step_rows(recorder)
            write_rows("bonded_iterations.csv", iters)
            write_rows("bonded_iterations_steps.csv", steps)
            mapped = band(out)
    for s in steps:
        print(f"step {int(s['step'])}: {100 * float(s['axial_strain']):.3f} %, q/p {float(s['qp']):.3f}, "
              f"{float(s['broken']):.0f} bonds broken in {int(s['rves_breaking'])} RVEs "
              f"({int(s['rves_breaking_5'])} losing >= 5), {int(s['evaluations'])} evaluations, {int(s['cuts'])} cuts")
    if mapped is not None:
        print(f"band: correlation of the cells' deviatoric strain with their share of bonds broken {mapped[3]:.3f}")
    plot(iters, steps, mapped, "bonded_iterations.png")


if __name__ == "__main__":
    main()
