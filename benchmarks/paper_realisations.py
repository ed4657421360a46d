"""How far apart two realisations of the paper scale lie to 2 % strain (issue 20, floor 2's yardstick).

Floor 2 asks the paper-scale run (``demos/biaxial.py --paper``) to stay within 0.5 % q/p RMS of the earlier
run (benchmarks/results/paper_scale.csv, commit 9d881ea, restarted evaluations) up to 2 % axial strain.  That
run is one realisation of a Newton loop converged to rtol 1e-2 on noisy RVEs, so this script measures the
yardstick itself:

* a tightly converged run to 2 % (restarts, rtol 3e-3, utol 1e-2; ``TIGHT``), and the same at the DEM rates
  2.9e-5 and 3.1e-5: how far apart converged realisations lie, and (their mean, ``CONVERGED``) how far the
  earlier run and every other run lie from the curve the loop converges to;
* the paper scale with the DEM rate nudged from 3e-5 to 2.9e-5 and 3.1e-5 strain per DEM step (one DEM step
  more or less per evaluation: the same method, as accurate on the single element, another path through the
  RVEs' noise), for the default (continued evaluations) and for restarts (``--continuation off``, the earlier
  run's method).
* the default with a longer tail (``--tail 0.5``, ``--tail 1.0``), to 2 %: how the continued path's bend
  towards the corrected increment moves the peak step (2.0 %), where the runs differ most;
* the default with ``--branch-distance 0.1`` and ``0.15`` at the three DEM rates, to 2 %: continued
  evaluations that restart the RVEs once the increment has moved 10 % (15 %) from its branch (the default: 25 %);
* the default with ``--utol 1e-2`` at the three DEM rates, to 2 %: converged further.

``--report`` also measures each run's distance from the converged curve with the lateral stress taken as the
prescribed pressure instead of the right side's resultant force (paper_realisations_lateral.csv): is the bias
before the peak the iterate's unbalanced force in the measured lateral stress?

Each run's q/p RMS to 2 % against every other run goes to paper_realisations.csv, the committed runs at 3e-5
(paper_scale_default.csv, paper_scale_restarts.csv, paper_scale_default_2_ranks.csv) included.

The runs leave out the pure-DEM reference, the micro output and checkpoints (``runner.run_demo``): this is an
accuracy study; whole-command times are benchmarks/paper_scale.py's.  Each run's curve is appended to
paper_realisations_curves.csv as soon as it ends, and runs already there are not run again (delete a run's rows
to redo it); the table (paper_realisations.csv) and chart (paper_realisations.png) are rebuilt from it.

Usage: scripts/py benchmarks/paper_realisations.py [RUN ...]   (a few minutes a run to 2 %; 15 to 22 min the
       default runs, which ran all 100 steps)
       scripts/py benchmarks/paper_realisations.py --report      (table and chart from the kept curves)
"""
import os
import sys
import tempfile

import numpy as np

from acceptance import VARIANTS as ACCEPTANCE
from paper_scale import VARIANTS as PAPER_SCALE, columns, result_stem
from runner import RESULTS, qp_error, read_rows, run_demo, write_figure, write_rows

TIGHT = "tight, to 2 %"
CONVERGED = "converged curve (mean of the tight runs)"


def without(opts, name):
    """The command-line options ``opts`` without option ``name`` and its value."""
    i = opts.index(name)
    return opts[:i] + opts[i + 2:]


RUNS = {  # name: (method, DEM rate, options)
    "default, rate 2.9e-5": ("default", 2.9e-5, []),
    "default, rate 3.1e-5": ("default", 3.1e-5, []),
    # the yardstick's yardstick: restarts converged tightly, to 2 %.  With no floor (acceptance.py's "tight")
    # step 20 did not converge in four cuts (residual 3 to 5e-3 over 15 iterations: the RVEs' noise at the
    # peak), so a stalled residual is accepted (the default floor, 3 x rtol): converged as far as the RVEs allow
    TIGHT: ("tight", 3e-5, [*without(ACCEPTANCE["tight"], "--floor-factor"), "--steps", 20]),
    # the tight run at the nudged DEM rates: how far two converged realisations lie apart (the yardstick's noise)
    **{f"tight, rate {label}": ("tight", r, [*without(ACCEPTANCE["tight"], "--floor-factor"), "--steps", 20])
       for label, r in (("2.9e-5", 2.9e-5), ("3.1e-5", 3.1e-5))},
    # (to 2 % only: what is compared; the two default runs above ran all 100 steps)
    "restarts, rate 2.9e-5": ("restarts", 2.9e-5, [*PAPER_SCALE["restarts"], "--steps", 20]),
    "restarts, rate 3.1e-5": ("restarts", 3.1e-5, [*PAPER_SCALE["restarts"], "--steps", 20]),
    # the default with a longer tail (1.0: every continued evaluation re-runs the whole path from the converged
    # state but its lag step, the restarts' DEM work): what the continued path's bend does at the peak, to 2 %
    "default, tail 0.5": ("tail", 3e-5, ["--tail", 0.5, "--steps", 20]),
    "default, tail 1.0": ("tail", 3e-5, ["--tail", 1.0, "--steps", 20]),
    # a continued evaluation restarting the RVEs once its increment has moved 10 % from its branch (the default:
    # 25 %): straighter paths for more restarts, at three DEM rates, to 2 %
    **{f"branch {d}, rate {label}": ("branch", r, ["--branch-distance", d, "--steps", 20])
       for d in (0.1, 0.15) for label, r in (("2.9e-5", 2.9e-5), ("3e-5", 3e-5), ("3.1e-5", 3.1e-5))},
    # the default converged further: the pending correction below 1 % of the increment (the default: 3 %)
    **{f"utol 1e-2, rate {label}": ("utol", r, ["--utol", 1e-2, "--steps", 20])
       for label, r in (("2.9e-5", 2.9e-5), ("3e-5", 3e-5), ("3.1e-5", 3.1e-5))},
    # continued evaluations at the tight run's tolerances: do they converge to the same curve as restarts do?
    "continued tight, rate 3e-5": ("continued tight", 3e-5, [*without(without(ACCEPTANCE["tight"], "--floor-factor"),
                                                                      "--continuation"), "--steps", 20]),
    # the default converged further in its residual: rtol 5e-3 (the paper's 1e-2), a stalled residual accepted
    # up to 3 x that (the default floor)
    **{f"rtol 5e-3, rate {label}": ("rtol", r, ["--rtol", 5e-3, "--steps", 20])
       for label, r in (("2.9e-5", 2.9e-5), ("3e-5", 3e-5), ("3.1e-5", 3.1e-5))},
    # the predictor extrapolated by half the change between the last two steps' increments (the default: the
    # last step's increment alone)
    **{f"extrapolation 0.5, rate {label}": ("extrapolation", r, ["--extrapolation", 0.5, "--steps", 20])
       for label, r in (("2.9e-5", 2.9e-5), ("3e-5", 3e-5), ("3.1e-5", 3.1e-5))},
}
# the committed paper-scale runs at the default rate 3e-5 (benchmarks/paper_scale.py's variants): their method
COMMITTED = {"default": "default", "restarts": "restarts", "default 2 ranks": "default",
             "default rerun": "default"}  # (a5cac1f's run, another realisation; f127a92's equals the latest)
EARLIER = "earlier run (9d881ea)"
CURVES = "paper_realisations_curves.csv"
LIMIT = 0.02  # floor 2 compares to 2 % axial strain
FLOOR = 0.005


def kept_rows():
    """The rows of paper_realisations_curves.csv ([] before the first run ends)."""
    return read_rows(CURVES) if os.path.exists(os.path.join(RESULTS, CURVES)) else []


def kept_curves(rows):
    """{run: columns} of the curve rows ``rows`` (kept_rows)."""
    out = {}
    for r in rows:
        out.setdefault(r["run"], []).append(r)
    return {n: columns(rs) for n, rs in out.items()}


def run(name):
    """Run the paper scale for RUNS[name]; return its curve rows (and DEM work, wall time on each row)."""
    method, rate, opts = RUNS[name]
    with tempfile.TemporaryDirectory() as work:
        _, resp, timing, _ = run_demo("biaxial", os.path.join(work, result_stem(name)),
                                      ["--paper", "--dem-strain-rate", rate, *opts])
    n = len(resp["q"])
    print(f"{name}: {n - 1} steps in {timing['wall_seconds']:.0f} s, DEM work {timing['dem_work_mean']:.2f}",
          flush=True)
    keep = ("axial_strain", "volumetric_strain", "p", "q", "iterations", "residual", "dem_work")
    return [dict(run=name, method=method, dem_rate=rate, dem_work_mean=timing["dem_work_mean"],
                 run_seconds=timing["wall_seconds"], **{k: float(resp[k][i]) for k in keep}) for i in range(n)]


def all_runs():
    """{name: (method, DEM rate, columns)} of the earlier run, the committed runs, the kept runs and, with two
    or more tight runs, their mean curve (CONVERGED: q and p averaged step by step, to 2 %)."""
    runs = {EARLIER: ("earlier", 3e-5, columns(read_rows("paper_scale.csv")))}
    for n, method in COMMITTED.items():
        runs[f"{n}, rate 3e-5"] = (method, 3e-5, columns(read_rows(f"paper_scale_{result_stem(n)}.csv")))
    for n, c in kept_curves(kept_rows()).items():
        runs[n] = (RUNS[n][0], RUNS[n][1], c)
    tight = [c for method, _, c in runs.values() if method == "tight"]
    if len(tight) > 1:
        k = min(len(c["q"]) for c in tight)
        runs[CONVERGED] = ("converged", 3e-5, {key: np.mean([c[key][:k] for c in tight], axis=0)
                                               for key in tight[0]})
    return runs


def group(name, method):
    """The setting a run measures: its method, or for a candidate its name without the DEM rate."""
    return name.split(", rate")[0] if method in ("branch", "utol", "rtol", "extrapolation") else method


def report():
    runs = all_runs()
    names = list(runs)
    table = []
    for a in names:
        row = dict(run=a, method=runs[a][0], dem_rate=runs[a][1])
        for b in names:
            if b != a:
                row[f"to {b}"] = qp_error(runs[a][2], runs[b][2], LIMIT)
        table.append(row)
    write_rows("paper_realisations.csv", table)
    base = CONVERGED if CONVERGED in runs else TIGHT if TIGHT in runs else None
    groups = dict.fromkeys(group(r["run"], r["method"]) for r in table if r["method"] not in ("earlier", "converged"))
    for g in groups:
        rows = [r for r in table if group(r["run"], r["method"]) == g]
        d = [r[f"to {EARLIER}"] for r in rows]
        print(f"{g}: q/p RMS to 2 % from the earlier run over {len(d)} runs: mean {100 * np.mean(d):.2f} %, "
              f"range {100 * min(d):.2f} to {100 * max(d):.2f} %, {sum(x > FLOOR for x in d)} above 0.5 %")
        if base:
            d = [r[f"to {base}"] for r in rows]
            print(f"{g}: from the {base}: mean {100 * np.mean(d):.2f} %, range {100 * min(d):.2f} to "
                  f"{100 * max(d):.2f} %")
    if base:
        earlier = next(r for r in table if r["run"] == EARLIER)
        print(f"{EARLIER}: {100 * earlier[f'to {base}']:.2f} % from the {base}")
        lateral_measure(runs, base, groups)
    chart(runs, table, base)


PRESSURE = 1e5  # Pa, the paper scale's confining pressure (demos/biaxial.py's default)


def with_prescribed_lateral(c):
    """The columns ``c`` with q and p recomputed from the prescribed lateral stress (-PRESSURE, the side
    pressure acts on the current configuration) instead of the right side's resultant force, which carries
    the iterate's unbalanced force; the axial stress stays the top platen's resultant (sxx = q/2 - p,
    syy = -p - q/2: tension positive, syy the more compressive)."""
    syy = -c["p"] - c["q"] / 2
    d = dict(c)
    d["p"], d["q"] = (PRESSURE - syy) / 2, np.abs(-PRESSURE - syy)
    return d


def lateral_measure(runs, base, groups):
    """Is the runs' bias before the peak the unbalanced force in the measured lateral stress?  Each run's q/p
    RMS to 2 % from ``base`` with both measures, on both sides (paper_realisations_lateral.csv, printed per
    group of ``groups``)."""
    ref = with_prescribed_lateral(runs[base][2])
    rows = []
    for n, (method, rate, c) in runs.items():
        if n == base:
            continue
        rows.append(dict(run=n, method=method, dem_rate=rate, resultant=qp_error(c, runs[base][2], LIMIT),
                         prescribed=qp_error(with_prescribed_lateral(c), ref, LIMIT)))
    write_rows("paper_realisations_lateral.csv", rows)
    for g in [*groups, "earlier"]:
        rs = [r for r in rows if group(r["run"], r["method"]) == g]
        if rs:
            measured, prescribed = (100 * np.mean([r[k] for r in rs]) for k in ("resultant", "prescribed"))
            print(f"{g}: from the {base} with the measured lateral stress {measured:.2f} %, with the prescribed "
                  f"one {prescribed:.2f} % (mean of {len(rs)})")


def chart(runs, table, base):
    """q/p of every run against ``base`` (the converged curve, or the tight run; the earlier run if None) over
    strain, and each run's RMS to 2 % from the earlier run and from ``base``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(14, 5.2), gridspec_kw=dict(width_ratios=(1, 1.4)))
    name = base or EARLIER
    ref = runs[name][2]
    ref_qp = ref["q"] / ref["p"]
    colour = {"default": "tab:blue", "restarts": "tab:orange", "tight": "k", "earlier": "tab:red",
              "tail": "tab:green", "branch 0.1": "tab:purple", "branch 0.15": "tab:pink", "utol 1e-2": "tab:brown",
              "rtol 5e-3": "tab:olive", "extrapolation 0.5": "tab:gray",
              "converged": "k", "continued tight": "tab:cyan"}

    def colour_of(n, method):
        return colour.get(group(n, method), "tab:gray")
    for n, (method, rate, c) in runs.items():
        if n == name:
            continue
        k = min(len(c["q"]), len(ref_qp))
        e = -ref["axial_strain"][1:k]
        style = ("-." if "ranks" in n else "--" if "tail 1" in n else "-" if rate == 3e-5
                 else ("--" if rate < 3e-5 else ":"))
        ax1.plot(100 * e, 100 * (c["q"][1:k] / c["p"][1:k] / ref_qp[1:k] - 1), style, color=colour_of(n, method),
                 label=n, lw=1.6 if method in ("earlier", "tight") else 0.9)
    ax1.axhline(0, color="k", lw=0.6)
    ax1.set_xlabel("axial strain (%)")
    ax1.set_ylabel(f"q/p against the {name} (%)")
    ax1.legend(fontsize=5.5, ncol=2)
    rows = [r for r in table if r["run"] != name]
    x, w = np.arange(len(rows)), 0.4
    ax2.bar(x - w / 2, [100 * r.get(f"to {EARLIER}", np.nan) for r in rows], w,
            color=[colour_of(r["run"], r["method"]) for r in rows], label="from the earlier run")
    if base:
        ax2.bar(x + w / 2, [100 * r[f"to {base}"] for r in rows], w,
                color=[colour_of(r["run"], r["method"]) for r in rows], hatch="//", alpha=0.5,
                label=f"from the {base}")
    ax2.axhline(100 * FLOOR, color="r", lw=0.8, label="floor 2: 0.5 % from the earlier run")
    ax2.set_xticks(x)
    ax2.set_xticklabels([r["run"] for r in rows], rotation=40, ha="right", fontsize=6.5)
    ax2.set_ylabel("q/p RMS to 2 % (%)")
    ax2.set_ylim(0, 1.4 * max(100 * FLOOR, ax2.get_ylim()[1]))
    ax2.legend(fontsize=7)
    fig.suptitle("paper-scale biaxial (512 RVEs of 400 discs) to 2 %: realisations of the methods, and tightly "
                 "converged runs", fontsize=9)
    write_figure(fig, "paper_realisations.png")


def main():
    args = sys.argv[1:]
    if args != ["--report"]:
        names = args or list(RUNS)
        for n in names:
            if n not in RUNS:
                raise SystemExit(f"unknown run {n!r}; choose from {', '.join(RUNS)}")
        for n in names:
            rows = kept_rows()
            if any(r["run"] == n for r in rows):
                print(f"{n}: kept in {CURVES}, not run again", flush=True)
                continue
            write_rows(CURVES, rows + run(n))
    report()


if __name__ == "__main__":
    main()
