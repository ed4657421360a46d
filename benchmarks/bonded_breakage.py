"""Bonded RVEs through their breakage (issue 44): the single element against pure DEM, and why it parts there.

One Q1 element of 400-disc RVEs bonded at 2e7 Pa (normal and shear cohesion, cohesive-rolling contacts), biaxial
compression under 100 kPa to 4 % at the DEM rate 1e-5, against the pure-DEM biaxial test of the same RVE
(``demos/single_element.py --material``, its defaults: rtol 1e-3, continued evaluations), for these variants:
the default (load steps of 1e-3), ``--continuation off`` (each iteration restarts the RVEs from their converged
states) and load steps of 5e-4.  For each: exit status (and the error's line where it stopped), steps cut, RVE
evaluations and DEM work per load step, the q/p RMS deviation from pure DEM to the pure-DEM peak and to the peak
+ 1 % (issue 44's floor: 3 %), and the axial strains of the two q/p peaks.

Why: the default run's converged strain path (each load step's increment, lateral and axial, applied linearly
within the step as a restart would) replayed on the same RVE in pure DEM (yade_rve.rve.RVE.apply, committed step
by step).  Where the replay's lateral stress leaves the confining pressure, one RVE's stress is no longer a
function of the step's end strain alone: the multiscale state there came by the continued evaluations' path (to the
branch point, then the tail), and two paths to the same strain differ.

Writes benchmarks/results/bonded_breakage.csv (per variant) and bonded_breakage_replay.csv (per load step).
Usage: scripts/py benchmarks/bonded_breakage.py   (about 4 min)
"""
import json
import os
import subprocess
import tempfile

import numpy as np

from runner import PY, ROOT, write_rows

MATERIAL = {"contact_law": "cohesive-rolling", "normal_cohesion": 2e7, "shear_cohesion": 2e7}
VARIANTS = {"default": [], "continuation off": ["--continuation", "off"],
            "load step 5e-4": ["--strain-per-step", "5e-4", "--steps", "80"]}
STRAIN = 0.04


def qp_rms(ms, ref, limit):
    """The q/p RMS deviation of the multiscale rows from pure DEM up to axial strain ``limit``, relative to the
    pure-DEM RMS (coupling.comparisons.biaxial.deviations)."""
    from coupling.comparisons.biaxial import deviations
    keep = -ms["axial_strain"] <= limit + 1e-12
    return deviations({k: v[keep] for k, v in ms.items()}, ref)[0]


def run_variant(name, opts, material, work):
    from yade_rve.file_io import read_csv
    out = os.path.join(work, name.replace(" ", "_"))
    cmd = [PY, os.path.join(ROOT, "demos", "single_element.py"), "--out", out, "--material", material,
           "--steps", str(int(round(STRAIN / 1e-3))), "--no-micro", "--no-render", "--checkpoint-every", "0", *opts]
    print("running", name, flush=True)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ms = read_csv(os.path.join(out, "response.csv"))
    why = next((line.strip() for line in p.stdout.splitlines() if line.startswith("error:")), "")
    row = dict(variant=name, exit=p.returncode, why=why, last_strain=float(-ms["axial_strain"][-1]))
    ref_path = os.path.join(out, "reference.csv")
    timing_path = os.path.join(out, "timing.json")
    if os.path.exists(timing_path):
        t = json.load(open(timing_path))
        row.update(cut_steps=t["cut_steps"], evaluations_per_step=t["iterations"] / t["steps"],
                   dem_work_per_step=t["dem_work_mean"])
    else:  # stopped: the rows it accepted
        steps = len(ms["step"]) - 1
        row.update(cut_steps=int(np.sum(ms["cuts"] > 0)), evaluations_per_step=float(ms["iterations"][1:].sum()) / steps,
                   dem_work_per_step=float(ms["dem_work"][1:].mean()))
    if os.path.exists(ref_path):
        ref = read_csv(ref_path)
        qp = ref["q"] / ref["p"]
        peak = float(-ref["axial_strain"][np.argmax(qp)])
        ms_qp = ms["q"] / ms["p"]
        row.update(dem_peak_strain=peak, multiscale_peak_strain=float(-ms["axial_strain"][np.argmax(ms_qp)]),
                   qp_rms_to_peak=qp_rms(ms, ref, peak), qp_rms_to_peak_plus_1=qp_rms(ms, ref, peak + 0.01))
    print("  " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()), flush=True)
    return row, out


def replay(out):
    """The converged strain path of the run in ``out`` on its RVE in pure DEM, step by step: rows of axial strain,
    the replay's and the multiscale's q/p and lateral stress (Pa)."""
    from yade_rve.file_io import read_csv
    from yade_rve.rve import RVE
    config = json.load(open(os.path.join(out, "config.json")))
    ms = read_csv(os.path.join(out, "response.csv"))
    rve = RVE(config["rve"], strain_per_step=config["options"]["dem_strain_rate"], own_scene=True)
    ex, ey, rows = ms["lateral_strain"], ms["axial_strain"], []
    for k in range(1, len(ex)):
        dH = np.diag([(1 + ex[k]) / (1 + ex[k - 1]) - 1, (1 + ey[k]) / (1 + ey[k - 1]) - 1])
        s, _, _ = rve.apply(dH)
        rve.commit()
        rows.append(dict(axial_strain=float(-ey[k]), replay_qp=abs(s[0] - s[1]) / (-(s[0] + s[1]) / 2),
                         replay_sxx=float(s[0]), multiscale_qp=float(ms["q"][k] / ms["p"][k]),
                         multiscale_sxx=float(ms["sxx"][k])))
    return rows


def main():
    rows = []
    with tempfile.TemporaryDirectory() as work:
        material = os.path.join(work, "bonded.json")
        with open(material, "w") as f:
            json.dump(MATERIAL, f)
        outs = {}
        for name, opts in VARIANTS.items():
            row, outs[name] = run_variant(name, opts, material, work)
            rows.append(row)
        write_rows("bonded_breakage.csv", rows)
        path = replay(outs["default"])
    p0 = 1e5
    off = next((r for r in path if abs(r["replay_sxx"] + p0) > 0.05 * p0), None)
    print("replay of the default run's converged path in pure DEM: its lateral stress leaves the confining pressure "
          "by more than 5 % " + (f"at {100 * off['axial_strain']:.1f} % ({off['replay_sxx'] / 1e3:.0f} kPa; the "
                                 f"multiscale's {off['multiscale_sxx'] / 1e3:.0f} kPa)" if off else "nowhere"))
    write_rows("bonded_breakage_replay.csv", path)


if __name__ == "__main__":
    main()
