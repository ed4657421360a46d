"""The bonded biaxial specimen over several packings (issue 44): does it pass the breakage, form its band, and
where does one packing's curve lie against the others past the peak?

For each packing (seed) of 400 discs bonded at 2e7 Pa (cohesive-rolling, normal and shear cohesion), the documented
command ``demos/biaxial.py --material bonded.json --mesh 4 8 --particles 400 --steps 40 --seed S`` (its defaults:
load steps of 1.25e-3 to 5 %, DEM rate 3e-5, rtol 1e-2, continued evaluations; micro output and pictures off) and
the demo's pure-DEM biaxial test of the same RVE.  Per run: exit status, steps cut, DEM work per load step, the
q/p peak, and the band: the ratio of the largest to the median cell deviatoric strain of the last step (fields.xdmf;
about 1 for a uniform specimen).  At every 0.5 % of axial strain: each packing's specimen q/p and its RVE's
pure-DEM q/p; the specimens' mean and standard deviation; and whether each packing's specimen lies within the
range the other packings' specimens span (widened by their standard deviation), past the peak.

Writes benchmarks/results/bonded_biaxial_ensemble.csv (per strain level: the ensemble), _runs.csv (per seed),
_levels.csv (per seed and strain level) and bonded_biaxial_ensemble.png; with ``--options "..."`` (a variant of
the command) ``--name N`` gives the files N*.
Usage: scripts/py benchmarks/bonded_biaxial_ensemble.py [--seeds 3] [--reuse SEED=DIR ...] [--keep] [--work DIR]
       [--options "OPTS"] [--name N]
       [--plot-only]  (about 8 min a packing; --keep: packings already in the committed CSVs are not run again)
"""
import argparse
import os
import tempfile

import numpy as np

import bonded_runs
from ensemble import at_levels, levels
from runner import read_rows, write_figure, write_rows

STRENGTH = 2e7
COMMAND = ["--mesh", "4", "8", "--particles", "400", "--steps", "40"]
STRAIN = 0.05
LEVELS = levels(2, STRAIN)


def band_ratio(out):
    """Largest over median cell deviatoric strain in the last step of ``out``/fields.xdmf."""
    import meshio
    with meshio.xdmf.TimeSeriesReader(os.path.join(out, "fields.xdmf")) as reader:
        reader.read_points_cells()
        _, _, cells = reader.read_data(reader.num_steps - 1)
    d = np.abs(np.concatenate(cells["deviatoric_strain"]).ravel())
    return float(d.max() / np.median(d))


def run_seed(seed, work, done=None, extra=()):
    """One packing: (its run's row, its rows of q/p at the strain levels); ``done``: the output folder of the
    same command run before (its log's error line, if any, says how it ended)."""
    from yade_rve.file_io import read_csv
    out = done or os.path.join(work, f"seed{seed}")
    print(f"packing {seed}" + (f" (run before: {done})" if done else ""), flush=True)
    row = dict(seed=seed)
    if done:
        log = open(os.path.join(done, "logs", "run.log")).read()
        ended = 0 if os.path.exists(os.path.join(done, "timing.json")) else 3
        row.update(bonded_runs.summary(done, ended, log.replace("error:", "\nerror:")))
    else:
        row.update(bonded_runs.run("biaxial.py", out, [*COMMAND, *extra, "--seed", str(seed),
                                                       *bonded_runs.material_options(STRENGTH, work)]))
    if os.path.exists(os.path.join(out, "fields.xdmf")) and row.get("last_strain"):
        row["band_ratio"] = band_ratio(out)
    print("  " + bonded_runs.line(row), flush=True)
    levels = []
    if os.path.exists(os.path.join(out, "reference.csv")):
        ms, ref = read_csv(os.path.join(out, "response.csv")), read_csv(os.path.join(out, "reference.csv"))
        levels = [dict(seed=seed, axial_strain=float(e), specimen_qp=float(a), dem_qp=float(b))
                  for e, a, b in zip(LEVELS, *(at_levels(d, d["q"] / d["p"], 2, STRAIN) for d in (ms, ref)))]
    return row, levels


def summarise(runs, rows):
    """Per strain level: the specimens' mean and standard deviation, the pure-DEM mean, and per seed whether its
    specimen lies within the others' range widened by their standard deviation, and within their mean +- 2 SD."""
    seeds = sorted({int(r["seed"]) for r in rows})
    peak = max(float(r.get("multiscale_peak_strain") or 0) for r in runs)
    out = []
    for e in LEVELS:
        at = {int(r["seed"]): r for r in rows if abs(float(r["axial_strain"]) - e) < 1e-9}
        if len(at) < len(seeds):
            continue
        sp = np.array([float(at[s]["specimen_qp"]) for s in seeds])
        level = dict(axial_strain=float(e), past_peak=bool(e > peak), specimen_mean=float(sp.mean()),
                     specimen_sd=float(sp.std(ddof=1)) if len(sp) > 1 else float("nan"), dem_mean=float(np.mean([float(at[s]["dem_qp"]) for s in seeds])))
        for i, s in enumerate(seeds if len(seeds) > 1 else ()):  # (one packing: no others to lie within)
            others = np.delete(sp, i)
            w = others.std(ddof=1) if len(others) > 1 else 0.0
            level[f"seed{s}_within_others"] = bool(others.min() - w <= sp[i] <= others.max() + w)
            level[f"seed{s}_within_2sd"] = bool(abs(sp[i] - others.mean()) <= 2 * w)
        out.append(level)
    return out


def plot(runs, rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for s in sorted({int(r["seed"]) for r in rows}):
        mine = [r for r in rows if int(r["seed"]) == s]
        e = 100 * np.array([float(r["axial_strain"]) for r in mine])
        line, = ax.plot(e, [float(r["specimen_qp"]) for r in mine], "-o", ms=3, label=f"packing {s}: 4 x 8 specimen")
        ax.plot(e, [float(r["dem_qp"]) for r in mine], "--", color=line.get_color(), lw=1,
                label=f"packing {s}: its RVE, pure DEM")
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("q/p")
    ax.set_title("bonded biaxial specimen (2e7 Pa, 400-disc RVEs) over packings")
    ax.legend(fontsize=7)
    write_figure(fig, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument("--reuse", nargs="*", default=[], metavar="SEED=DIR",
                    help="take packing SEED from the folder DIR of the same command run before")
    ap.add_argument("--keep", action="store_true",
                    help="keep the packings the committed CSVs hold and run only the others")
    ap.add_argument("--work", help="folder for the runs (kept); default a temporary one")
    ap.add_argument("--options", default="", help="more options of the command (a variant), in one string")
    ap.add_argument("--name", default="bonded_biaxial_ensemble", help="the results' file names")
    args = ap.parse_args()
    name = args.name
    reuse = {int(k): v for k, v in (r.split("=", 1) for r in args.reuse)}
    if args.plot_only:
        runs, rows = read_rows(f"{name}_runs.csv"), read_rows(f"{name}_levels.csv")
    else:
        runs, rows = [], []
        if args.keep:
            runs, rows = read_rows(f"{name}_runs.csv"), read_rows(f"{name}_levels.csv")
        kept = {int(r["seed"]) for r in runs}
        with tempfile.TemporaryDirectory() as scratch:
            work = args.work or scratch
            for seed in (s for s in range(1, args.seeds + 1) if s not in kept):
                run, levels = run_seed(seed, work, reuse.get(seed), args.options.split())
                runs.append(run)
                rows += levels
                write_rows(f"{name}_runs.csv", runs)
                write_rows(f"{name}_levels.csv", rows)
    summary = summarise(runs, rows)
    write_rows(f"{name}.csv", summary)
    for level in summary:
        if level["past_peak"]:
            print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in level.items()))
    plot(runs, rows, f"{name}.png")


if __name__ == "__main__":
    main()
