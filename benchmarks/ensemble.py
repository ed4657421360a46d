"""Beyond the peak, statistically: an ensemble of packings, single element against pure DEM, to 10 %.

Past about 3 % axial strain one 400-disc RVE is not reproducible (two pure-DEM runs of the same RVE that
differ only in their servo scatter by several % q/p), so the single element is compared with pure DEM as
ensembles: for each of N packings (seeds) of 400 discs, ``demos/single_element.py`` (1 Q1 element, its
defaults: DEM rate 1e-5, rtol 1e-3) to 10 % axial strain in 100 steps of 0.1 %, and the pure-DEM biaxial
test of the same RVE at the same DEM rate (the demo's reference).  At every 0.5 % of axial strain: each
ensemble's mean and standard error of q/p and of the volumetric strain; the check is that the multiscale
mean lies within the pure-DEM mean +- 2 standard errors (of the pure-DEM ensemble) everywhere.

``--dim 3``: the same for the 3D single element (one brick of eight 1000-sphere RVEs, against the pure-DEM
triaxial test) to 5 % in 50 steps; it also records each run's RVE evaluations and DEM work per load step
(timing.json) and, past the peak, the relative differences of the ensembles' mean and standard deviation of q/p.

``--bonded S``: the 2D single element with RVEs bonded at S Pa (cohesive-rolling, normal and shear cohesion; issue
44) to 4 %, past their breakage: a run that stops there (exit 3) keeps its curves to where it stopped (the levels
count the runs that reached them, ``qp_runs``: both ensembles over those) and its RVE's pure-DEM test runs on its own
(``python -m yade_rve reference``, the demo's test).

Usage: scripts/py benchmarks/ensemble.py [--dim 3] [--bonded S] [--seeds 5] [--options "..."] [--name N]
       [--plot-only]
Writes benchmarks/results/ensemble.csv (one row per strain level), ensemble_runs.csv (per seed and level),
ensemble_seeds.csv (per seed: its q/p RMS deviation at the levels) and
ensemble.png (``--dim 3``: ensemble_3d.*; ``--bonded``: ensemble_bonded.*).  Not a timed test.
"""
import argparse
import json
import os
import tempfile

import numpy as np

import bonded_runs
from runner import PY, RESULTS, ROOT, read_rows, write_rows

STRAIN = {2: 0.10, 3: 0.05}  # the last axial strain (compression) of each dimension's runs
PARTICLES = {2: 400, 3: 1000}
LEVELS = np.round(np.arange(0.005, 0.1001, 0.005), 4)
BONDED_STRAIN = 0.04  # --bonded runs: to 4 %, past the breakage (about 2.5 to 3 %)


def levels(dim, strain=None):
    return LEVELS[LEVELS <= (strain or STRAIN[dim]) + 1e-9]


def at_levels(data, column, dim=2, strain=None):
    """``column`` of a response (multiscale or reference) interpolated at the axial strains levels(dim, strain)
    (NaN beyond its last strain)."""
    ea = -np.asarray(data["axial_strain"])
    order = np.argsort(ea)
    at = levels(dim, strain)
    return np.where(at <= ea.max() + 1e-9, np.interp(at, ea[order], np.asarray(column)[order]), np.nan)


def run_seed(seed, work, dim=2, bonded=0.0, extra=()):
    """(multiscale, pure DEM) curves {qp, ev} at the strain levels, the wall seconds, timing.json and the exit
    status for one packing seed.  ``bonded`` (Pa): bonds of that strength, to BONDED_STRAIN; a run that stops at
    the breakage (exit 3) keeps its curves to there, and its RVE's pure-DEM test is run apart.  ``extra``: more
    options of the demo."""
    import subprocess
    from yade_rve.file_io import read_csv
    out = os.path.join(work, f"seed{seed}")
    strain = BONDED_STRAIN if bonded else STRAIN[dim]
    cmd = [PY, os.path.join(ROOT, "demos", "single_element.py"), "--out", out, "--overwrite", "--seed", str(seed),
           "--dim", str(dim), "--steps", str(int(round(strain / 1e-3))), "--strain-per-step", "1e-3", "--no-micro",
           "--checkpoint-every", "0", *bonded_runs.material_options(bonded, work), *extra]
    print("running", " ".join(cmd[2:]), flush=True)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if p.returncode != 0 and not (bonded and p.returncode == 3):
        raise SystemExit(f"seed {seed} failed ({p.returncode}):\n{p.stdout[-3000:]}")
    reference = os.path.join(out, "reference.csv")
    if p.returncode == 3:  # stopped at the breakage: the pure-DEM test of its RVE on its own
        print("  " + next(line for line in p.stdout.splitlines() if line.startswith("error:")), flush=True)
        config = json.load(open(os.path.join(out, "config.json")))
        o = config["options"]  # (the demo's own test: its pressure and DEM rate)
        subprocess.run([PY, "-m", "yade_rve", "reference", "--rve", config["rve"], "--test", "biaxial", "--pressure",
                        repr(o["pressure"]), "--axial-strain", str(strain), "--strain-per-step",
                        repr(o["dem_strain_rate"]), "--out",
                        os.path.join(out, "alone")], check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
        reference = os.path.join(out, "alone", "response.csv")
    curves = {}
    for name, path in (("response", os.path.join(out, "response.csv")), ("reference", reference)):
        d = read_csv(path)
        curves[name] = dict(qp=at_levels(d, d["q"] / d["p"], dim, strain),
                            ev=at_levels(d, d["volumetric_strain"], dim, strain))
    wall = float(read_csv(os.path.join(out, "response.csv"))["wall_seconds"].sum())
    timing = dict(iterations=np.nan, steps=1, dem_work_mean=np.nan, cut_steps=np.nan)
    if os.path.exists(os.path.join(out, "timing.json")):
        with open(os.path.join(out, "timing.json")) as f:
            timing = json.load(f)
    return curves["response"], curves["reference"], wall, timing, p.returncode


def summarise(runs, dim=2, strain=None):
    """One row per strain level: ensemble means, standard errors and standard deviations, the check, and the
    multiscale ensemble's mean and standard deviation of q/p relative to the pure-DEM ones (% of its mean).
    Runs that stopped before a level (bonded) leave it, in both ensembles: ``qp_runs`` counts those that reached
    it."""
    rows = []
    for i, level in enumerate(levels(dim, strain)):
        row = dict(axial_strain=float(level))
        for q in ("qp", "ev"):
            ms = np.array([r[f"ms_{q}"][i] for r in runs])
            reached = np.isfinite(ms)  # the same packings in both ensembles
            ms, dem = ms[reached], np.array([r[f"dem_{q}"][i] for r in runs])[reached]
            n = len(ms)
            se_dem = dem.std(ddof=1) / np.sqrt(n) if n > 1 else np.nan
            sd_ms = ms.std(ddof=1) if n > 1 else np.nan
            row.update({f"{q}_multiscale_mean": ms.mean() if n else np.nan,
                        f"{q}_multiscale_se": sd_ms / np.sqrt(n) if n else np.nan,
                        f"{q}_dem_mean": dem.mean() if n else np.nan, f"{q}_dem_se": se_dem,
                        f"{q}_multiscale_sd": sd_ms, f"{q}_dem_sd": dem.std(ddof=1) if n > 1 else np.nan,
                        f"{q}_inside_2se": int(n > 1 and abs(ms.mean() - dem.mean()) <= 2 * se_dem),
                        f"{q}_runs": n})
        row["qp_mean_difference_pct"] = 100 * (row["qp_multiscale_mean"] / row["qp_dem_mean"] - 1)
        row["qp_sd_difference_pct"] = 100 * (row["qp_multiscale_sd"] - row["qp_dem_sd"]) / row["qp_dem_mean"]
        rows.append(row)
    return rows


def seed_deviations(rows):
    """Per packing (rows of the runs CSV): its exit status and the q/p RMS deviation of the single element from its
    pure-DEM test at the 0.5 % levels, to its pure-DEM peak level + 1 % and over all its levels (relative to the
    pure-DEM RMS over the same levels; coarser than the demo's own, which takes every row)."""
    out = []
    for seed in sorted({int(r["seed"]) for r in rows}):
        mine = [r for r in rows if int(r["seed"]) == seed and np.isfinite(float(r["qp_multiscale"]))]
        e = np.array([float(r["axial_strain"]) for r in mine])
        ms, dem = (np.array([float(r[k]) for r in mine]) for k in ("qp_multiscale", "qp_dem"))
        peak = e[np.argmax(dem)]

        def rms(keep):
            return float(np.sqrt(np.mean((ms[keep] - dem[keep]) ** 2) / np.mean(dem[keep] ** 2)))
        out.append(dict(seed=seed, exit=int(float(mine[0].get("exit", 0) or 0)), dem_peak_level=float(peak),
                        qp_rms_to_peak_plus_1=rms(e <= peak + 0.01 + 1e-9), qp_rms_all_levels=rms(e > 0)))
    return out


def plot(rows, path, dim=2, bonded=0.0):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from yade_rve.file_io import save_figure
    x = 100 * np.array([r["axial_strain"] for r in rows])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for a, q, scale, label in ((ax[0], "qp", 1, "q/p"), (ax[1], "ev", 100, "volumetric strain (%)")):
        for who, style, colour, name in (("dem", "k-", "0.6", "pure DEM"),
                                         ("multiscale", "o-", "C1", "single element")):
            m = scale * np.array([r[f"{q}_{who}_mean"] for r in rows])
            se = scale * np.array([r[f"{q}_{who}_se"] for r in rows])
            a.plot(x, m, style, color=colour if who == "multiscale" else "k", ms=3, label=f"{name}: mean")
            a.fill_between(x, m - 2 * se, m + 2 * se, color=colour, alpha=0.3, label=f"{name}: mean +- 2 SE")
        a.set_xlabel("axial strain (%), compression positive")
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    n = int(rows[0].get("seeds", 0)) or ""
    kind = "discs" if dim == 2 else "spheres"
    bonds = f" bonded at {bonded:g} Pa" if bonded else ""
    fig.suptitle(f"{n} packings of {PARTICLES[dim]} {kind}{bonds}: single element vs pure DEM (ensembles)")
    save_figure(fig, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dim", type=int, choices=[2, 3], default=2)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--bonded", type=float, default=0.0,
                    help="2D: RVEs bonded at this strength (Pa, cohesive-rolling), to 4 %%")
    ap.add_argument("--options", default="", help="more options of the demo, one string (e.g. \"--rtol 1e-2\")")
    ap.add_argument("--name", default=None, help="results' name (default: ensemble, ensemble_3d, ensemble_bonded)")
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args()
    if args.bonded and args.dim != 2:
        ap.error("--bonded: 2D only")
    name = "ensemble" if args.dim == 2 else "ensemble_3d"
    name, strain = (name + "_bonded", BONDED_STRAIN) if args.bonded else (name, None)
    name = args.name or name
    if not args.plot_only:
        runs, per_seed = [], []
        with tempfile.TemporaryDirectory() as work:
            for seed in range(1, args.seeds + 1):
                ms, dem, wall, timing, status = run_seed(seed, work, args.dim, args.bonded, args.options.split())
                runs.append(dict(ms_qp=ms["qp"], ms_ev=ms["ev"], dem_qp=dem["qp"], dem_ev=dem["ev"]))
                work_per_step = dict(evaluations_per_step=timing["iterations"] / timing["steps"],
                                     dem_work_per_step=timing["dem_work_mean"], cut_steps=timing["cut_steps"])
                print(f"seed {seed}: {work_per_step['evaluations_per_step']:.2f} RVE evaluations and DEM work "
                      f"{work_per_step['dem_work_per_step']:.2f} per load step", flush=True)
                for i, level in enumerate(levels(args.dim, strain)):
                    per_seed.append(dict(seed=seed, exit=status, axial_strain=float(level), qp_multiscale=ms["qp"][i],
                                         qp_dem=dem["qp"][i], ev_multiscale=ms["ev"][i], ev_dem=dem["ev"][i],
                                         multiscale_wall_seconds=wall, **work_per_step))
        rows = summarise(runs, args.dim, strain)
        for r in rows:
            r["seeds"], r["options"] = args.seeds, args.options
        write_rows(f"{name}.csv", rows)
        write_rows(f"{name}_runs.csv", per_seed)
    seeds = seed_deviations(read_rows(f"{name}_runs.csv"))
    write_rows(f"{name}_seeds.csv", seeds)
    for r in seeds:
        print(f"seed {r['seed']}: exit {r['exit']}, q/p RMS at the levels to the peak + 1 % "
              f"{100 * r['qp_rms_to_peak_plus_1']:.2f} %, all {100 * r['qp_rms_all_levels']:.2f} %")
    rows = read_rows(f"{name}.csv")
    for r in rows:
        print(f"{100 * r['axial_strain']:4.1f} %: q/p {r['qp_multiscale_mean']:.4f} vs {r['qp_dem_mean']:.4f} "
              f"+- {2 * r['qp_dem_se']:.4f} ({'in' if r['qp_inside_2se'] else 'OUT'}); ev "
              f"{100 * r['ev_multiscale_mean']:.3f} vs {100 * r['ev_dem_mean']:.3f} +- {200 * r['ev_dem_se']:.3f} % "
              f"({'in' if r['ev_inside_2se'] else 'OUT'})")
    print(f"inside 2 SE: q/p at {sum(int(r['qp_inside_2se']) for r in rows)}/{len(rows)} levels, "
          f"volumetric at {sum(int(r['ev_inside_2se']) for r in rows)}/{len(rows)}")
    if "qp_mean_difference_pct" in rows[0]:
        print("q/p, multiscale against pure DEM: mean " + ", ".join(
            f"{100 * r['axial_strain']:.1f} %: {r['qp_mean_difference_pct']:+.1f}" for r in rows) + " (%); standard "
            "deviation " + ", ".join(f"{r['qp_sd_difference_pct']:+.1f}" for r in rows) + " (% of the mean)")
    plot(rows, os.path.join(RESULTS, f"{name}.png"), args.dim, args.bonded)


if __name__ == "__main__":
    main()
