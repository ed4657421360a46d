"""Speed against accuracy: one knob at a time, error against wall time, the Pareto front.

Single-element biaxial test (demos/single_element.py: one Q1 element, 4 RVEs, 100 kPa) to 3 % axial
strain; error = relative RMS deviation of q/p (and largest volumetric-strain difference) from the
pure-DEM biaxial test of the same RVE at the finest DEM rate (3e-6 strain per DEM step).  Knobs, each
varied alone from the defaults (400 discs, DEM strain 1e-5 per step, no relaxation, Newton rtol 1e-3,
load step 1e-3, Eq. 5 tangent, persistent backend):

* DEM strain per DEM step 1e-4, 3e-5, 1e-5, 3e-6; relaxation to unbalanced force 1e-2, 1e-3;
* Newton tolerance 1e-1 ... 1e-4; load step 2e-3 ... 2.5e-4;
* tangent: Eq. 5 against the perturbation (finite-difference) tangent;
* RVE size 100, 200, 400, 800 discs: error = mean over 3 seeds of the RVE's pure-DEM q/p against the
  mean curve of the 800-disc seeds (representativeness); time = the multiscale run with that size;
* backend: yade-batch against persistent.

Plus the quick biaxial demo's mesh (2 x 4, 100-disc RVEs) to 5 %: load step and Newton tolerance (at the
default step) against
its finest run (load step 6.25e-4, rtol 1e-2: tighter tolerances stall on the 100-disc RVEs' noise
after the peak).  Rows are written as they come; ``--skip-batch``, ``--skip-biaxial``, ``--skip-single`` keep those
rows of the last CSV.

Usage: scripts/py benchmarks/speed_accuracy.py [--skip-batch] [--skip-biaxial] [--skip-single] [--plot-only]
Writes benchmarks/results/speed_accuracy.csv and speed_accuracy.png.
"""
import argparse
import os
import sys
import tempfile

import numpy as np

from runner import pareto, read_rows, run_demo, write_rows, yade_reference

STRAIN = 0.03          # single-element runs go to 3 % axial strain (through the peak)
BIAXIAL_STRAIN = 0.05  # quick biaxial mesh runs to 5 %
DEFAULT = {"dem_rate": 1e-5, "relax": "none", "rtol": 1e-3, "step": 1e-3, "tangent": "eq5",
           "particles": 400, "backend": "persistent"}
KNOBS = {  # knob -> values (the default included)
    "dem_rate": [1e-4, 3e-5, 1e-5, 3e-6],
    "relax": ["none", 1e-2, 1e-3],
    "rtol": [1e-1, 1e-2, 1e-3, 1e-4],
    "step": [2e-3, 1e-3, 5e-4, 2.5e-4],
    "tangent": ["eq5", "perturbation"],
    "particles": [100, 200, 400, 800],
    "backend": ["persistent", "batch"],
}
BIAXIAL_DEFAULT = {"step": 1.25e-3, "rtol": 1e-2}  # demos/biaxial.py's quick default
BIAXIAL_KNOBS = {"step": [5e-3, 2.5e-3, 1.25e-3], "rtol": [1e-1, 3e-2, 1e-2]}
BIAXIAL_FINEST = {"step": 6.25e-4, "rtol": 1e-2}  # 100-disc RVEs stall near 5e-3 after the peak


def single_element_options(s):
    steps = int(round(STRAIN / s["step"]))
    opts = ["--mesh", 1, 1, "--particles", s["particles"], "--steps", steps, "--strain-per-step", s["step"],
            "--dem-strain-rate", s["dem_rate"], "--rtol", s["rtol"], "--tangent", s["tangent"],
            "--backend", s["backend"], "--workers", 2]
    return opts + (["--relax", s["relax"]] if s["relax"] != "none" else [])


def measure(name, knob, value, demo, opts, ref, work, is_default):
    from coupling.comparisons.biaxial import deviations
    code, ms, t, _ = run_demo(demo, os.path.join(work, name), opts)
    rms, dev = deviations(ms, ref)
    solve = t["wall_seconds"] - t["setup_seconds"]
    row = dict(study=demo, knob=knob, value=value, default=int(is_default), qp_rms=rms, ev_max=dev,
               wall_seconds=solve, steps=t["steps"], seconds_per_step=solve / t["steps"],
               evaluations=t["iterations"], evaluations_per_step=t["iterations"] / t["steps"],
               seconds_per_evaluation=solve / t["iterations"], gauss_points=t["gauss_points"])
    print("  " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()),
          flush=True)
    return row


def size_errors(work):
    """Per disc count: mean over 3 seeds of the relative q/p RMS against the 800-disc seeds' mean curve."""
    from coupling.rve_files import prepared_rve
    grid = np.linspace(0, STRAIN, 61)[1:]
    curves = {}
    for n in KNOBS["particles"]:
        for seed in (1, 2, 3):
            ref = yade_reference(prepared_rve(n, 1e5, seed), os.path.join(work, f"size_{n}_{seed}"),
                                 "--test", "biaxial", "--axial-strain", STRAIN, "--strain-per-step", 1e-5)
            ea = -ref["axial_strain"]
            curves[n, seed] = np.interp(grid, ea, ref["q"] / ref["p"])
    mean = np.mean([curves[max(KNOBS["particles"]), s] for s in (1, 2, 3)], axis=0)
    errors = {}
    for n in KNOBS["particles"]:
        errs = [np.sqrt(np.mean((curves[n, s] - mean) ** 2)) / np.sqrt(np.mean(mean ** 2)) for s in (1, 2, 3)]
        errors[n] = float(np.mean(errs))
        print(f"  {n} discs: q/p spread against the 800-disc mean {100 * errors[n]:.2f} %", flush=True)
    return errors


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--skip-batch", action="store_true")
    ap.add_argument("--skip-biaxial", action="store_true")
    ap.add_argument("--skip-single", action="store_true", help="skip the single-element study")
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args()
    if args.plot_only:
        return report(read_rows("speed_accuracy.csv"))
    from coupling.rve_files import prepared_rve
    carried = []
    try:  # what this run skips is carried from the last CSV
        carried = [dict(r, carried_from_earlier_run=1) for r in read_rows("speed_accuracy.csv")
                   if (args.skip_batch and r["knob"] == "backend" and r["value"] == "batch")
                   or (args.skip_biaxial and r["study"] == "biaxial")
                   or (args.skip_single and r["study"] == "single_element")]
    except FileNotFoundError:
        pass
    rows = Rows(carried)
    with tempfile.TemporaryDirectory() as work:
        if not args.skip_single:
            rve = prepared_rve(400, 1e5, 1)
            ref = yade_reference(rve, os.path.join(work, "ref"), "--test", "biaxial", "--axial-strain", STRAIN,
                                 "--strain-per-step", 3e-6)
            sizes = size_errors(work)
            done = {}
            for knob, values in KNOBS.items():
                if knob == "backend" and args.skip_batch:
                    values = values[:1]
                for value in values:
                    s = dict(DEFAULT, **{knob: value})
                    key = tuple(sorted(s.items()))
                    if key in done and knob != "particles":
                        row = dict(done[key], knob=knob, value=value)
                    else:
                        r = ref if s["particles"] == 400 else \
                            yade_reference(prepared_rve(s["particles"], 1e5, 1), os.path.join(work, f"ref{value}"),
                                           "--test", "biaxial", "--axial-strain", STRAIN, "--strain-per-step", 3e-6)
                        row = measure(f"{knob}_{value}", knob, value, "single_element", single_element_options(s), r,
                                      work, s == DEFAULT)
                        done[key] = row
                    if knob == "particles":  # this knob's error is the RVE's representativeness
                        row = dict(row, qp_rms_vs_own_dem=row["qp_rms"], qp_rms=sizes[value])
                    rows.append(dict(row, default=int(s == DEFAULT)))
        if not args.skip_biaxial:
            fine = ["--mesh", 2, 4, "--particles", 100, "--workers", 2]
            steps = int(round(BIAXIAL_STRAIN / BIAXIAL_FINEST["step"]))
            _, finest, _, _ = run_demo("biaxial", os.path.join(work, "biaxial_finest"),
                                       fine + ["--steps", steps, "--strain-per-step", BIAXIAL_FINEST["step"],
                                               "--rtol", BIAXIAL_FINEST["rtol"]])
            done = {}
            for knob, values in BIAXIAL_KNOBS.items():
                for value in values:
                    s = dict(BIAXIAL_DEFAULT, **{knob: value})
                    key = tuple(sorted(s.items()))
                    if key not in done:
                        opts = fine + ["--steps", int(round(BIAXIAL_STRAIN / s["step"])), "--strain-per-step",
                                       s["step"], "--rtol", s["rtol"]]
                        done[key] = measure(f"biaxial_{knob}_{value}", knob, value, "biaxial", opts, finest, work,
                                            s == BIAXIAL_DEFAULT)
                    rows.append(dict(done[key], knob=knob, value=value, default=int(s == BIAXIAL_DEFAULT)))
    report(list(rows))


class Rows(list):
    """Result rows, rewritten to benchmarks/results/speed_accuracy.csv after each one."""

    def append(self, row):
        super().append(row)
        write_rows("speed_accuracy.csv", list(self))


def report(rows):
    """Print the Pareto check of each study and draw speed_accuracy.png."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    studies = list(dict.fromkeys(r["study"] for r in rows))
    by_particles = [s for s in studies if any(r["knob"] == "particles" for r in rows if r["study"] == s)]
    panels = [(study, False) for study in studies] + [(s, True) for s in by_particles]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.4 * len(panels), 5.2), squeeze=False)
    titles = {"single_element": f"single element to {100 * STRAIN:g} %: error vs pure DEM at rate 3e-6",
              "biaxial": f"2 x 4 biaxial, 100 discs, to {100 * BIAXIAL_STRAIN:g} %: error vs its finest run"}
    for ax, (study, sizes) in zip(axes[0], panels):
        mine = [r for r in rows if r["study"] == study and (r["knob"] == "particles") == sizes]
        unique = list({(r["wall_seconds"], r["qp_rms"]): r for r in mine}.values())
        front = [unique[i] for i in pareto([(r["wall_seconds"], r["qp_rms"]) for r in unique])]
        markers = iter("osD^vP*Xh<>")
        for knob in dict.fromkeys(r["knob"] for r in mine):
            pts = sorted([r for r in mine if r["knob"] == knob], key=lambda r: r["wall_seconds"])
            ax.plot([r["wall_seconds"] for r in pts], [100 * r["qp_rms"] for r in pts], "-", marker=next(markers),
                    ms=7, lw=1, label=knob)
            for r in pts:
                if r["default"] and not sizes:
                    continue  # every knob's default is the same run: the star
                ax.annotate(f"{r['value']:g}" if isinstance(r["value"], float) else str(r["value"]),
                            (r["wall_seconds"], 100 * r["qp_rms"]), fontsize=8, xytext=(5, 4),
                            textcoords="offset points")
        if not sizes:
            d = [r for r in mine if r["default"]][0]
            ax.plot(d["wall_seconds"], 100 * d["qp_rms"], "*", color="k", ms=18, mfc="none", label="default")
            f = sorted(front, key=lambda r: r["wall_seconds"])
            ax.plot([r["wall_seconds"] for r in f], [100 * r["qp_rms"] for r in f], "k:", lw=1, label="Pareto front")
            ax.set_title(titles[study], fontsize=10)
            ax.set_ylabel("q/p relative RMS error (%)")
        else:
            ax.set_title("RVE size (discs): seed-to-seed scatter of the pure-DEM q/p\n"
                         "against the mean of three 800-disc seeds, to 3 %", fontsize=10)
            ax.set_ylabel("q/p relative RMS scatter (%)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall seconds of the run (after set-up)")
        ax.grid(alpha=0.3, which="both")
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
            axis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.tick_params(which="minor", labelsize=7)
        ax.legend(fontsize=8, loc="best")
        if sizes:
            continue
        on_front = any(r["default"] for r in front)
        print(f"\n{study}: | knob | value | q/p error (%) | volumetric (%) | wall (s) | s per step | evaluations "
              "per step | s per evaluation | on the front |")
        for r in mine:
            mark = "yes" if any(r is f or (f["wall_seconds"], f["qp_rms"]) == (r["wall_seconds"], r["qp_rms"])
                                for f in front) else ""
            value = f"{r['value']:g}" if isinstance(r["value"], float) else r["value"]
            print(f"| {r['knob']} | {value}{' (default)' if r['default'] else ''} | {100 * r['qp_rms']:.2f} | "
                  f"{100 * r['ev_max']:.3f} | {r['wall_seconds']:.1f} | {r['seconds_per_step']:.2f} | "
                  f"{r['evaluations_per_step']:.2f} | {r['seconds_per_evaluation']:.3f} | {mark} |")
        print(f"{study}: default {'is' if on_front else 'is NOT'} on the Pareto front of {len(unique)} settings; "
              f"front: " + "; ".join(f"{r['knob']}={r['value']} ({r['wall_seconds']:.1f} s, "
                                     f"{100 * r['qp_rms']:.2f} %)" for r in f))
    from yade_rve.file_io import save_figure
    from runner import RESULTS
    fig.suptitle("cost and accuracy of each knob", fontsize=11)
    save_figure(fig, os.path.join(RESULTS, "speed_accuracy.png"), dpi=90)
    print("wrote", os.path.join(RESULTS, "speed_accuracy.png"))


if __name__ == "__main__":
    sys.exit(main())
