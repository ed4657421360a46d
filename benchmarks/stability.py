"""Where the methods fail: biaxial compression into softening, and constant-volume cyclic shear to liquefaction.

Methods: tangent (Eq. 5 or perturbation) x acceleration (Aitken relaxation or plain Newton corrections)
x step cutting (up to 4 halvings, or none), each at several load-step sizes:

* biaxial: 1 x 2 Q1 elements of 100-disc dense RVEs, 100 kPa, to 10 % axial strain (through the peak
  into softening), load steps 2.5e-3, 5e-3, 1e-2;
* cyclic: constant-volume simple shear of loose 100-disc RVEs, 2 x 2 elements (a single element is
  fully prescribed in this test: no equilibrium iterations at all), shear strain amplitude 2 %, up to
  4 cycles (the pure-DEM RVE liquefies early in its fourth), shear steps 2e-3, 4e-3, 8e-3.

Records for each run: outcome (finished, or the strain where it stopped without convergence), Newton
evaluations per step, cuts, and every iteration's residual.  Newton tolerance 1e-2 (the quick demos').

Usage: scripts/py benchmarks/stability.py [--plot-only] [--only biaxial|cyclic]
Writes benchmarks/results/stability.csv, stability_iterations.csv (one row per load step: strain,
evaluations, cuts and the residual of every iteration, ';'-separated) and stability.png.
"""
import argparse
import os

import re
import sys
import tempfile

import numpy as np

from runner import read_rows, run_demo, write_rows

METHODS = [  # (label, options)
    ("eq5+aitken+cuts", ["--tangent", "eq5", "--acceleration", "aitken", "--max-cuts", 4]),
    ("eq5+aitken", ["--tangent", "eq5", "--acceleration", "aitken", "--max-cuts", 0]),
    ("eq5+plain+cuts", ["--tangent", "eq5", "--acceleration", "none", "--max-cuts", 4]),
    ("eq5+plain", ["--tangent", "eq5", "--acceleration", "none", "--max-cuts", 0]),
    ("perturb+aitken+cuts", ["--tangent", "perturbation", "--acceleration", "aitken", "--max-cuts", 4]),
    ("perturb+aitken", ["--tangent", "perturbation", "--acceleration", "aitken", "--max-cuts", 0]),
]
TESTS = {
    "biaxial": dict(demo="biaxial", strain=0.10, steps=[2.5e-3, 5e-3, 1e-2], column="axial_strain",
                    opts=["--mesh", 1, 2, "--particles", 100, "--rtol", 1e-2]),
    "cyclic": dict(demo="cyclic_simple_shear", strain=None, steps=[2e-3, 4e-3, 8e-3], column="shear_strain",
                   opts=["--mesh", 2, 2, "--particles", 100, "--rtol", 1e-2, "--constant-volume",
                         "--strain-amplitude", 0.02, "--cycles", 4]),
}


def residual_histories(log):
    """[(step, iteration, residual)] from a run's progress log."""
    out, step = [], 0
    for line in log.splitlines():
        m = re.match(r"\s+load step (\d+)", line)
        if m:
            step = int(m.group(1))
        m = re.match(r"\s+iteration (\d+): residual ([0-9.eE+-]+|nan|inf)", line)
        if m:
            out.append((step, int(m.group(1)), float(m.group(2))))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument("--only", choices=list(TESTS), default=None)
    args = ap.parse_args()
    if args.plot_only:
        return plot(read_rows("stability.csv"), read_rows("stability_iterations.csv"))
    runs, iters = [], []
    with tempfile.TemporaryDirectory() as work:
        for test, t in TESTS.items():
            if args.only and test != args.only:
                continue
            for label, mopts in METHODS:
                for step in t["steps"]:
                    opts = t["opts"] + mopts + ["--strain-per-step", step]
                    if t["strain"]:
                        opts += ["--steps", int(round(t["strain"] / step))]
                    name = f"{test}_{label}_{step:g}"
                    code, resp, timing, log = run_demo(t["demo"], os.path.join(work, name), opts, check=False)
                    reached = float(np.max(np.abs(resp[t["column"]]))) if resp is not None else 0.0
                    extra = {}
                    if test == "cyclic" and resp is not None:
                        liq = np.where(resp["liquefied"] > 0)[0]
                        extra = dict(cycles_done=float(resp["cycle"][-1]),
                                     liquefied_cycle=float(resp["cycle"][liq[0]]) if len(liq) else float("nan"),
                                     lowest_p=float(resp["p"].min()))
                    outcome = {0: "finished", 3: "no convergence"}.get(code, f"error {code}")
                    row = dict(test=test, method=label, step=step, outcome=outcome, exit_code=code,
                               strain_reached=reached,
                               steps_done=int(resp["step"][-1]) if resp is not None else 0,
                               evaluations_per_step=float(np.mean(resp["iterations"][1:])) if resp is not None
                               and len(resp["step"]) > 1 else float("nan"),
                               max_evaluations=float(np.max(resp["iterations"])) if resp is not None else 0.0,
                               cuts=float(np.sum(resp["cuts"])) if resp is not None else 0.0,
                               wall_seconds=timing.get("wall_seconds", float("nan")), **extra)
                    print("  " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                           for k, v in row.items()), flush=True)
                    runs.append(row)
                    history = {}  # load step -> residuals of its iterations (a failed step has no row)
                    for k, _, res in residual_histories(log):
                        history.setdefault(k, []).append(f"{res:.2e}")
                    done_steps = {}
                    if resp is not None:
                        done_steps = {int(k): (float(f"{s:.6g}"), float(n), float(c)) for k, s, n, c in
                                      zip(resp["step"], resp[t["column"]], resp["iterations"], resp["cuts"])}
                    for k in sorted(set(done_steps) | set(history)):
                        s, n, c = done_steps.get(k, ("", "", ""))
                        iters.append(dict(test=test, method=label, step=step, load_step=k, strain=s, evaluations=n,
                                          cuts=c, residuals=";".join(history.get(k, []))))
    if args.only:  # keep the other test's rows from the last full run
        try:
            runs = [r for r in read_rows("stability.csv") if r["test"] != args.only] + runs
            iters = [r for r in read_rows("stability_iterations.csv") if r["test"] != args.only] + iters
        except FileNotFoundError:
            pass
    write_rows("stability.csv", runs)
    write_rows("stability_iterations.csv", iters)
    plot(runs, iters)


def plot(runs, iters):
    """Outcome maps (method x step size) and evaluations per load step against strain."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    tests = list(dict.fromkeys(r["test"] for r in runs))
    fig, axes = plt.subplots(2, len(tests), figsize=(6.5 * len(tests), 8), squeeze=False)
    colours = {"finished": "tab:green", "no convergence": "tab:red"}
    for col, test in enumerate(tests):
        mine = [r for r in runs if r["test"] == test]
        methods = list(dict.fromkeys(r["method"] for r in mine))
        steps = sorted({r["step"] for r in mine})
        ax = axes[0][col]
        for r in mine:
            x, y = steps.index(r["step"]), methods.index(r["method"])
            ax.scatter(x, y, s=900, marker="s", color=colours.get(r["outcome"], "tab:grey"))
            reached = f"cycle {r['cycles_done']:.1f}" if test == "cyclic" else f"{100 * r['strain_reached']:.1f}%"
            text = f"{reached}\n{r['evaluations_per_step']:.1f}/step"
            if test == "cyclic" and r.get("liquefied_cycle") == r.get("liquefied_cycle"):
                text += f"\nliq. {r['liquefied_cycle']:.1f}"
            ax.text(x, y, text, ha="center", va="center", fontsize=6)
        ax.set_xticks(range(len(steps)), [f"{s:g}" for s in steps])
        ax.set_yticks(range(len(methods)), methods, fontsize=7)
        ax.set_xlim(-0.6, len(steps) - 0.4)
        ax.set_ylim(-0.6, len(methods) - 0.4)
        ax.set_xlabel("load step (strain)")
        ax.set_title(f"{test}: green finished, red stopped ({'cycle' if test == 'cyclic' else 'strain'} reached, "
                     "evaluations per step)", fontsize=8)
        ax = axes[1][col]
        for method in methods:
            for step in steps:
                pts = [r for r in iters if r["test"] == test and r["method"] == method and r["step"] == step
                       and r.get("evaluations") not in (None, "") and r["load_step"] > 0]
                if pts and step == steps[len(steps) // 2]:
                    ax.plot([100 * abs(p["strain"]) if test == "biaxial" else p["load_step"] for p in pts],
                            [p["evaluations"] for p in pts], ".-", ms=3, lw=0.8, label=f"{method}")
        ax.set_xlabel("axial strain (%)" if test == "biaxial" else "load step")
        ax.set_ylabel(f"RVE evaluations per load step (step {steps[len(steps) // 2]:g})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    from yade_rve.file_io import save_figure
    from runner import RESULTS
    save_figure(fig, os.path.join(RESULTS, "stability.png"), dpi=85)
    print("wrote", os.path.join(RESULTS, "stability.png"))


if __name__ == "__main__":
    sys.exit(main())
