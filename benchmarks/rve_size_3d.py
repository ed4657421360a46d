"""How many spheres make a 3D RVE: the seed-to-seed scatter of the pure-DEM triaxial curve against size.

For each size N (spheres) and each of S seeds: ``yade_rve prepare --dim 3`` (dense, 100 kPa) and the pure-DEM
triaxial test of that RVE (``yade_rve reference --test triaxial``: ezz controlled, sxx = syy = -100 kPa,
free shears) to 5 % axial strain at the DEM rate 1e-5.  At every 0.5 % of axial strain: the seeds' mean and
standard deviation of q/p (q = sqrt(3 J2), p = -tr/3) and of the volumetric strain.  The scatter of one RVE
(seed to seed) is what the size buys; the cost per DEM step grows with N.

Usage: scripts/py benchmarks/rve_size_3d.py [--sizes 250 500 1000] [--seeds 3] [--work DIR] [--plot-only]
Writes benchmarks/results/rve_size_3d.csv (per size and level), rve_size_3d_runs.csv (per run) and
rve_size_3d.png.  Not a timed test.
"""
import argparse
import os
import tempfile
import time

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from runner import RESULTS, read_rows, write_rows

LEVELS = np.round(np.arange(0.005, 0.0501, 0.005), 4)
RATE = 1e-5


def one_run(n, seed, work):
    """{level: (q/p, ev)} and timings of one packing (prepare + triaxial reference)."""
    from coupling.rve_files import yade_rve
    from yade_rve.file_io import read_csv
    import json
    rve = os.path.join(work, f"n{n}_s{seed}.xml.bz2")
    out = os.path.join(work, f"ref_n{n}_s{seed}")
    done = os.path.join(work, f"n{n}_s{seed}_seconds.json")
    if os.path.exists(done):  # a run of an earlier call with the same --work
        t0, t1, t2 = json.load(open(done))
    else:
        t0 = time.perf_counter()
        yade_rve("prepare", "--dim", 3, "--particles", n, "--seed", seed, "--out", rve)
        t1 = time.perf_counter()
        yade_rve("reference", "--rve", rve, "--test", "triaxial", "--axial-strain", LEVELS[-1] + 1e-4,
                 "--strain-per-step", RATE, "--out", out)
        t2 = time.perf_counter()
        json.dump([t0, t1, t2], open(done, "w"))
    ref = read_csv(os.path.join(out, "response.csv"))
    ea = -np.asarray(ref["axial_strain"])
    qp = np.interp(LEVELS, ea, ref["q"] / ref["p"])
    ev = np.interp(LEVELS, ea, ref["volumetric_strain"])
    summary = json.load(open(rve[: -len(".xml.bz2")] + ".json"))
    return dict(particles=n, seed=seed, prepare_seconds=t1 - t0, reference_seconds=t2 - t1,
                dem_steps=float(ref["dem_steps"][-1]), void_ratio=summary["void_ratio"],
                **{f"qp_{l:g}": v for l, v in zip(LEVELS, qp)}, **{f"ev_{l:g}": v for l, v in zip(LEVELS, ev)})


def statistics(runs):
    rows = []
    for n in sorted({int(r["particles"]) for r in runs}):
        mine = [r for r in runs if int(r["particles"]) == n]
        for l in LEVELS:
            qp = np.array([r[f"qp_{l:g}"] for r in mine])
            ev = np.array([r[f"ev_{l:g}"] for r in mine])
            rows.append(dict(particles=n, seeds=len(mine), axial_strain=l, qp_mean=qp.mean(), qp_std=qp.std(ddof=1),
                             ev_mean=ev.mean(), ev_std=ev.std(ddof=1),
                             seconds_per_million_steps_per_particle=np.mean(
                                 [r["reference_seconds"] / r["dem_steps"] / n * 1e6 for r in mine])))
    return rows


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from yade_rve.file_io import save_figure
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    for n in sorted({r["particles"] for r in rows}):
        mine = [r for r in rows if r["particles"] == n]
        e = 100 * np.array([r["axial_strain"] for r in mine])
        m, s = np.array([r["qp_mean"] for r in mine]), np.array([r["qp_std"] for r in mine])
        ax[0].plot(e, m, "o-", ms=3, label=f"{int(n)} spheres")
        ax[0].fill_between(e, m - s, m + s, alpha=0.2)
        ax[1].plot(e, 100 * s / m, "o-", ms=3, label=f"{int(n)} spheres")
        ax[2].plot(e, 100 * np.array([r["ev_std"] for r in mine]), "o-", ms=3, label=f"{int(n)} spheres")
    ax[0].set_ylabel("q / p (mean +- 1 sd over seeds)")
    ax[1].set_ylabel("seed-to-seed sd of q/p (% of mean)")
    ax[2].set_ylabel("seed-to-seed sd of volumetric strain (%)")
    for a in ax:
        a.set_xlabel("axial strain (%)")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("3D RVE size: pure-DEM triaxial tests of several packings (100 kPa, DEM rate 1e-5)")
    save_figure(fig, path)
    print("wrote", path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument("--work", default=None, help="work folder; runs already in it are reused (default: a new one)")
    args = ap.parse_args()
    if not args.plot_only:
        work = args.work or tempfile.mkdtemp(prefix="rve_size_3d_")
        os.makedirs(work, exist_ok=True)
        jobs = [(n, s) for n in args.sizes for s in range(1, args.seeds + 1)]
        with ThreadPoolExecutor(args.jobs) as pool:
            runs = list(pool.map(lambda job: one_run(*job, work), jobs))
        for r in runs:
            print(f"{r['particles']:5d} spheres seed {r['seed']}: prepare {r['prepare_seconds']:.0f} s, "
                  f"reference {r['reference_seconds']:.0f} s, e0 {r['void_ratio']:.3f}, q/p at 1 % {r['qp_0.01']:.3f}")
        write_rows("rve_size_3d_runs.csv", runs)
        write_rows("rve_size_3d.csv", statistics(runs))
    rows = read_rows("rve_size_3d.csv")
    for r in rows:
        if abs(r["axial_strain"] - 0.01) < 1e-9 or abs(r["axial_strain"] - 0.05) < 1e-9:
            print(f"{int(r['particles'])} spheres at {100 * r['axial_strain']:.1f} %: q/p {r['qp_mean']:.3f} "
                  f"+- {r['qp_std']:.3f} (sd), ev sd {100 * r['ev_std']:.3f} %")
    plot(rows, os.path.join(RESULTS, "rve_size_3d.png"))


if __name__ == "__main__":
    main()
