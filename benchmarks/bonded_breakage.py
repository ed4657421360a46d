"""Bonded RVEs through their breakage (issue 44): the single element against pure DEM, and why it parts there.

One Q1 element of 400-disc RVEs bonded at 2e7 Pa (normal and shear cohesion, cohesive-rolling contacts), biaxial
compression under 100 kPa to 4 % at the DEM rate 1e-5, against the pure-DEM biaxial test of the same RVE
(``demos/single_element.py --material``), for these variants (VARIANTS), at rtol 1e-3 (the unbonded default) and
1e-2 (the bonded default): continued evaluations (the default, load steps of 1e-3), ``--continuation off`` (each
iteration restarts the RVEs from their converged states), load steps of 5e-4, ``--tangent perturbation`` (the
finite-difference tangent of the trial state, which sees an RVE soften; restarts) and ``--relax 1e-2`` (each
evaluation ends with the cell held until its unbalanced force ratio is below 1e-2: a breakage's cascade runs out
within the evaluation; restarts).  For each (bonded_runs.summary): exit status (and the error's line where it
stopped), steps cut, RVE evaluations and DEM work per load step, the q/p RMS deviation from pure DEM to the
pure-DEM peak and to the peak + 1 % (issue 44's floor: 3 %), and the axial strains of the two q/p peaks.

Why: the rtol 1e-3 run's converged strain path (each load step's increment, lateral and axial, applied linearly
within the step as a restart would) replayed on the same RVE in pure DEM (yade_rve.rve.RVE.apply, committed step
by step), and again with each lateral increment perturbed by 1 % (within the solver's displacement tolerance):
where the replay's lateral stress leaves the confining pressure, one RVE's stress is no longer a function of the
step's end strain alone; where the perturbed replay leaves the replay as far, no path within the tolerance
determines it better.  Per step: the bonds broken in it and the Eq. 5 tangent of its start against its answer.

Writes benchmarks/results/bonded_breakage.csv (per variant) and bonded_breakage_replay.csv (per load step).
Usage: scripts/py benchmarks/bonded_breakage.py [--variants NAME ...]   (about 25 min for all)
"""
import os
import tempfile

import numpy as np

import bonded_runs
from runner import RESULTS, read_rows, write_rows

H5 = ["--strain-per-step", "5e-4", "--steps", "80"]
VARIANTS = {  # (rtol 1e-3: the unbonded default; 1e-2: the bonded one, coupling.options.BONDED_RTOL)
    "rtol 1e-3, continued": ["--rtol", "1e-3"],
    "rtol 1e-3, continuation off": ["--rtol", "1e-3", "--continuation", "off"],
    "rtol 1e-3, load step 5e-4": ["--rtol", "1e-3", *H5],
    "rtol 1e-3, perturbation tangent": ["--rtol", "1e-3", "--tangent", "perturbation"],
    "rtol 1e-3, relaxed 1e-2": ["--rtol", "1e-3", "--relax", "1e-2"],
    "default (rtol 1e-2, continued)": [], "rtol 1e-2, continuation off": ["--continuation", "off"],
    "rtol 1e-2, load step 5e-4": H5, "rtol 1e-2, load step 5e-4, continuation off": [*H5, "--continuation", "off"]}
REPLAYED = "rtol 1e-3, continued"
STRAIN, STRENGTH = 0.04, 2e7
PERTURBATION = 1e-2  # of each step's lateral increment: within the solver's displacement tolerance (utol 3e-2)


def run_variant(name, opts, work):
    """One variant's summary (bonded_runs.summary) and output folder."""
    out = os.path.join(work, name.replace(" ", "_"))
    print("running", name, flush=True)
    row = dict(variant=name)
    row.update(bonded_runs.run("single_element.py", out, [*bonded_runs.material_options(STRENGTH, work), "--steps",
                                                         str(int(round(STRAIN / 1e-3))), *opts]))
    print("  " + bonded_runs.line(row), flush=True)
    return row, out


def replay(out):
    """The converged strain path of the run in ``out`` on its RVE in pure DEM, step by step, as given and with each
    step's lateral increment perturbed by PERTURBATION: rows of axial strain, the replays' and the multiscale's q/p
    and lateral stress (Pa), the replay's intact bonds after the step and broken in it, and the Eq. 5 tangent of
    the step's start against the step's answer: tangent_error |D de - ds| / |ds| and tangent_over_secant
    (ds . D de) / |ds|^2 (1: the tangent foresaw the step; above 1: it was stiffer than the RVE's secant)."""
    from yade_rve.homogenise import intact_bonds
    from yade_rve.rve import RVE
    ms, state, rate, steps = bonded_runs.converged_path(out)
    rve, perturbed = (RVE(state, strain_per_step=rate, own_scene=True) for _ in range(2))
    s_prev, D_prev = rve.converged_response()
    bonds_prev = intact_bonds()
    rows = []
    for k, (dx, dy) in enumerate(steps, start=1):
        s, D, _ = rve.apply(np.diag([dx, dy]))
        bonds = intact_bonds()
        rve.commit()
        sp, _, _ = perturbed.apply(np.diag([dx * (1 + PERTURBATION), dy]))
        perturbed.commit()
        ds, predicted = s - s_prev, D_prev @ np.array([dx, dy, 0.0])
        qp = lambda a: abs(a[0] - a[1]) / (-(a[0] + a[1]) / 2)  # noqa: E731
        rows.append(dict(axial_strain=float(-ms["axial_strain"][k]), replay_qp=qp(s), replay_sxx=float(s[0]),
                         perturbed_qp=qp(sp), perturbed_sxx=float(sp[0]),
                         multiscale_qp=float(ms["q"][k] / ms["p"][k]), multiscale_sxx=float(ms["sxx"][k]),
                         intact_bonds=bonds, bonds_broken=bonds_prev - bonds,
                         tangent_error=float(np.linalg.norm(predicted - ds) / np.linalg.norm(ds)),
                         tangent_over_secant=float(ds @ predicted / (ds @ ds))))
        s_prev, D_prev, bonds_prev = s, D, bonds
    return rows


def main():
    import argparse
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                    help="run these (the others' rows in bonded_breakage.csv are kept)")
    args = ap.parse_args()
    old = os.path.join(RESULTS, "bonded_breakage.csv")
    rows = [r for r in (read_rows("bonded_breakage.csv") if os.path.exists(old) else [])
            if r["variant"] in VARIANTS and r["variant"] not in args.variants]
    with tempfile.TemporaryDirectory() as work:
        outs = {}
        for name in args.variants:
            row, outs[name] = run_variant(name, VARIANTS[name], work)
            rows.append(row)
            rows.sort(key=lambda r: list(VARIANTS).index(r["variant"]))
            write_rows("bonded_breakage.csv", rows)
        if REPLAYED not in outs:
            return
        path = replay(outs[REPLAYED])
    write_rows("bonded_breakage_replay.csv", path)
    p0 = 1e5
    for name in ("replay", "perturbed"):
        off = next((r for r in path if abs(r[name + "_sxx"] + p0) > 0.05 * p0), None)
        print(f"the {name} path in pure DEM: its lateral stress leaves the confining pressure by more than 5 % "
              + (f"at {100 * off['axial_strain']:.1f} % ({off[name + '_sxx'] / 1e3:.0f} kPa; the multiscale's "
                 f"{off['multiscale_sxx'] / 1e3:.0f} kPa)" if off else "nowhere"))
    worst = max(path, key=lambda r: r["bonds_broken"])
    print(f"most bonds broken in one step: {worst['bonds_broken']} of {worst['bonds_broken'] + worst['intact_bonds']}"
          f" at {100 * worst['axial_strain']:.1f} %, tangent error there {worst['tangent_error']:.2f}, tangent / "
          f"secant {worst['tangent_over_secant']:.2f} (before the breakage at most "
          f"{max(r['tangent_error'] for r in path[:5]):.2f} in the first five steps)")


if __name__ == "__main__":
    main()
