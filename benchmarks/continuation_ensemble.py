"""Continued evaluations against restarts over several packings: a bias, or one realisation's scatter? (issue 20)

The acceptance case of benchmarks/acceptance.py (biaxial 4 x 8, 128 RVEs of 400 discs, 40 steps of 0.1 %,
2 cores, no reference / micro output / checkpoints) for each packing seed: the tightly converged restart
run (rtol 3e-3, utol 1e-2, no floor), the defaults (continued evaluations) and ``--continuation off``
(restarts).  Per seed and variant: q/p RMS error against that seed's tight run to 2 % and to 4 % strain,
the *signed* mean relative q/p difference from the tight run before the peak (steps up to the tight run's
peak, the part where a bias would show: one realisation past the peak is chaotic) and over 1 to 2 %
(around the peak), DEM work and wall time.  The summary gives, over the seeds, each variant's mean and
standard error, and the paired difference default - restarts: a bias of continued evaluations is a
paired difference beyond 2 standard errors.

A tight run can stop where its tolerance lies below the RVEs' stress noise (step cuts exhausted): that seed
is then compared over the steps the tight run converged (column ``compared_to``, its last strain).

Usage: scripts/py benchmarks/continuation_ensemble.py [--seeds 1 2 3 4 5]     (about 7 minutes per seed)
       scripts/py benchmarks/continuation_ensemble.py --only "rtol 5e-3" [--seeds ...]   (against the kept tight runs)
       scripts/py benchmarks/continuation_ensemble.py --report      (summary and chart of the kept results)
Writes benchmarks/results/continuation_ensemble.csv (per seed and variant), continuation_ensemble_summary.csv,
continuation_ensemble_curves.csv (q/p per step) and continuation_ensemble.png.  Not a timed test.
"""
import argparse
import os
import tempfile

import numpy as np

from acceptance import CASE, VARIANTS as ACCEPTANCE
from runner import qp_error, read_rows, run_demo, write_figure, write_rows

VARIANTS = {n: ACCEPTANCE[n] for n in ("tight", "default", "restarts")}
# candidates run only when named with --only (against the tight runs kept in the curves file)
CANDIDATES = {**{n: ACCEPTANCE[n] for n in ("rtol 5e-3", "tail 0.1", "tail 0.5", "branch 0.1", "utol 1e-2",
                                                "extrapolation 0.5", "carry relaxation 2")},
              "rtol 5e-3, tail 0.1": ACCEPTANCE["rtol 5e-3"] + ACCEPTANCE["tail 0.1"]}


def qp(r):
    """(axial strain, compression positive; q/p) of a response's steps after the first row."""
    e = -np.asarray(r["axial_strain"], dtype=float)
    return e[1:], (np.asarray(r["q"], dtype=float) / np.asarray(r["p"], dtype=float))[1:]


def signed(resp, ref, lo, hi):
    """Mean relative q/p difference of ``resp`` from ``ref`` over the steps with lo < strain <= hi."""
    e, a = qp(ref)
    _, b = qp(resp)
    n = min(len(a), len(b))
    m = (e[:n] > lo) & (e[:n] <= hi + 1e-9)
    return float(np.mean(b[:n][m] / a[:n][m] - 1.0))


def mean_se(x):
    x = np.asarray(x, dtype=float)
    """Mean of ``x`` and its standard error (NaN for one value)."""
    return float(x.mean()), (float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan"))


def as_response(curve):
    """A response (axial_strain, q, p columns, first row the start) from a kept q/p curve."""
    x = np.array([c["axial_strain"] for c in curve])
    return {"axial_strain": np.r_[0.0, -x], "q": np.r_[0.0, [c["qp"] for c in curve]], "p": np.ones(len(x) + 1)}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4, 5])
    ap.add_argument("--only", nargs="+", default=None, metavar="VARIANT",
                    help=f"re-run these variants only, against the kept tight runs ({', '.join(CANDIDATES)} "
                         "are run only so)")
    ap.add_argument("--report", action="store_true", help="only the summary and chart of the kept results")
    args = ap.parse_args()
    if args.report:
        rows, curves = read_rows("continuation_ensemble.csv"), read_rows("continuation_ensemble_curves.csv")
        write_rows("continuation_ensemble_summary.csv", summary(rows))
        return chart(rows, curves, sorted({r["seed"] for r in rows}))
    known = {**VARIANTS, **CANDIDATES}
    run = list(VARIANTS) if args.only is None else args.only
    for n in run:
        if n not in known or n == "tight" and args.only is not None:
            raise SystemExit(f"unknown variant {n!r}; choose from {', '.join(v for v in known if v != 'tight')}")
    keep = lambda r: args.only is not None and (r["variant"] not in run or r["seed"] not in args.seeds)  # noqa: E731
    rows = [r for r in (read_rows("continuation_ensemble.csv") if args.only else []) if keep(r)]
    curves = [r for r in (read_rows("continuation_ensemble_curves.csv") if args.only else []) if keep(r)]
    with tempfile.TemporaryDirectory() as work:
        for seed in args.seeds:
            resp = {}
            if args.only is not None:
                resp["tight"] = as_response([c for c in curves if c["seed"] == seed and c["variant"] == "tight"])
            for name in run:
                # the tight run may stop where its tolerance is below the RVEs' noise (step cuts exhausted):
                # the seed is then compared over the steps it converged
                code, r, timing, _ = run_demo("biaxial", os.path.join(work, f"{seed}_{name}".replace(" ", "_")),
                                              CASE + ["--seed", seed] + known[name], check=False)
                if code != 0 and (name != "tight" or r is None or len(r["q"]) < 12):
                    raise SystemExit(f"seed {seed} {name} failed ({code})")
                resp[name] = r
                rows.append(dict(seed=seed, variant=name, options=" ".join(map(str, known[name])),
                                 steps=len(r["q"]) - 1,
                                 dem_work_mean=timing.get("dem_work_mean", float("nan")),
                                 dem_work_max=timing.get("dem_work_max", float("nan")),
                                 evaluations=timing.get("iterations", float("nan")),
                                 wall_seconds=timing.get("wall_seconds", float("nan"))))
            e, a = qp(resp["tight"])
            peak = float(e[int(np.argmax(a))])
            for row in rows[-len(run):]:
                r = resp[row["variant"]]
                row.update(peak_strain=peak, compared_to=float(e[-1]),
                           qp_rms_to_2pc=qp_error(r, resp["tight"], 0.02),
                           qp_rms_to_4pc=qp_error(r, resp["tight"], 0.04),
                           signed_to_peak=signed(r, resp["tight"], 0.0, peak),
                           signed_1_to_2pc=signed(r, resp["tight"], 0.01, 0.02))
                print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
                x, b = qp(r)
                curves += [dict(seed=seed, variant=row["variant"], axial_strain=x, qp=y) for x, y in zip(x, b)]
            write_rows("continuation_ensemble.csv", rows)  # after every seed: a later failure loses nothing
            write_rows("continuation_ensemble_curves.csv", curves)
    write_rows("continuation_ensemble_summary.csv", summary(rows))
    chart(rows, curves, sorted({r["seed"] for r in rows}))


def summary(rows):
    """Per variant (but tight) and quantity: mean and standard error over the seeds, and the mean and standard
    error of the paired difference from restarts on the same seeds."""
    by = {(r["seed"], r["variant"]): r for r in rows}
    out = []
    for v in dict.fromkeys(r["variant"] for r in rows):
        if v == "tight":
            continue
        seeds = sorted(s for s, w in by if w == v)
        for key in ("qp_rms_to_2pc", "qp_rms_to_4pc", "signed_to_peak", "signed_1_to_2pc", "dem_work_mean",
                    "wall_seconds"):
            m, se = mean_se([by[s, v][key] for s in seeds])
            pm, pse = mean_se([by[s, v][key] - by[s, "restarts"][key] for s in seeds if (s, "restarts") in by])
            out.append(dict(variant=v, quantity=key, mean=m, se=se, minus_restarts_mean=pm,
                            minus_restarts_se=pse, seeds=len(seeds)))
            print(f"{v:>20} {key:>16}: {m:.5f} +- {se:.5f}, minus restarts {pm:+.5f} +- {pse:.5f} ({len(seeds)} seeds)",
                  flush=True)
    return out


def chart(rows, curves, seeds):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.4))
    variants = [v for v in dict.fromkeys(r["variant"] for r in rows) if v != "tight"]
    colours = dict(zip(variants, ["k", "tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                                  "tab:pink", "tab:olive", "tab:cyan"]))
    for s in seeds:
        ref = {round(c["axial_strain"], 6): c["qp"] for c in curves if c["seed"] == s and c["variant"] == "tight"}
        for v in ("default", "restarts"):
            c = [c for c in curves if c["seed"] == s and c["variant"] == v and round(c["axial_strain"], 6) in ref]
            x = np.array([k["axial_strain"] for k in c])
            y = np.array([k["qp"] / ref[round(k["axial_strain"], 6)] - 1 for k in c])
            ax1.plot(100 * x, 100 * y, color=colours[v], lw=1, alpha=0.7, label=v if s == seeds[0] else None)
    ax1.axhline(0, color="0.5", lw=0.5)
    ax1.set_xlabel("axial strain (%)")
    ax1.set_ylabel("q/p relative to the seed's tight run (%)")
    ax1.set_ylim(-6, 6)
    ax1.legend(fontsize=8)
    ax1.set_title("each packing seed, against its tightly converged run", fontsize=9)
    width = 0.7 / max(len(variants), 1)
    for i, key in enumerate(("qp_rms_to_2pc", "signed_to_peak", "signed_1_to_2pc")):
        for j, v in enumerate(variants):
            vals = [100 * r[key] for r in rows if r["variant"] == v]
            x = i - 0.35 + width * (j + 0.5)
            ax2.plot(np.full(len(vals), x), vals, ".", color=colours[v], alpha=0.6)
            m, se = mean_se(vals)
            ax2.errorbar(x, m, yerr=2 * se, fmt="o",
                         color=colours[v], capsize=3, ms=4, label=v if i == 0 else None)
    ax2.axhline(0, color="0.5", lw=0.5)
    ax2.set_xticks([0, 1, 2])
    ax2.set_xticklabels(["RMS error to 2 %", "signed, to the peak", "signed, 1 to 2 %"], fontsize=8)
    ax2.set_ylabel("q/p against the tight run (%)")
    ax2.legend(fontsize=7)
    ax2.set_title(f"{len(seeds)} packings: each seed (dots), mean +- 2 standard errors", fontsize=9)
    fig.suptitle("Biaxial 4 x 8, 128 RVEs of 400 discs: continued evaluations (default) against restarts",
                 fontsize=9)
    write_figure(fig, "continuation_ensemble.png", dpi=110)


if __name__ == "__main__":
    main()
