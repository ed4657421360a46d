"""One demo run with bonded RVEs, summarised against its pure-DEM run (shared by the bonded benchmarks, issue 44).

A run's summary: exit status and, where it stopped, its error line; its residual tolerance; the last axial strain
reached; steps cut; RVE
evaluations per load step (with the attempts of cut steps where the run finished: timing.json) and DEM work per
load step; the axial strains of the pure-DEM and the multiscale q/p peaks, the pure-DEM peak q/p, and the q/p RMS
deviation from pure DEM to the pure-DEM peak and to the peak + 1 % (issue 44's measure).
"""
import json
import os
import subprocess
import threading

import numpy as np

from runner import PY, ROOT


def material(strength):
    """The bonded material of normal and shear cohesion ``strength`` (Pa), or None (0: the default linear law)."""
    if strength == 0:
        return None
    return {"contact_law": "cohesive-rolling", "normal_cohesion": strength, "shear_cohesion": strength}


def material_options(strength, work):
    """``--material FILE`` for ``strength`` (a JSON file written into ``work``), or [] for the unbonded law."""
    if not material(strength):
        return []
    path = os.path.join(work, f"bonded_{strength:g}.json")
    # cells written at once by threads: a name of this thread's own, renamed, never half a file
    with open(path + f".{os.getpid()}.{threading.get_ident()}.tmp", "w") as f:
        json.dump(material(strength), f)
    os.replace(f.name, path)
    return ["--material", path]


def qp_rms(ms, ref, limit):
    """The q/p RMS deviation of the multiscale rows from pure DEM up to axial strain ``limit``, relative to the
    pure-DEM RMS (coupling.comparisons.biaxial.deviations)."""
    from coupling.comparisons.biaxial import deviations
    keep = -ms["axial_strain"] <= limit + 1e-12
    return deviations({k: v[keep] for k, v in ms.items()}, ref)[0]


def run(script, out, opts):
    """Run ``demos/<script>`` into ``out`` with ``opts`` (its outputs' defaults but micro output and pictures off,
    no checkpoints); return its summary (a dict, see the module)."""
    cmd = [PY, os.path.join(ROOT, "demos", script), "--out", out, "--no-micro", "--no-render",
           "--checkpoint-every", "0", *opts]
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return summary(out, p.returncode, p.stdout)


def summary(out, returncode, stdout):
    """The summary of the finished or stopped run in ``out`` (its exit status and terminal output given)."""
    from yade_rve.file_io import read_csv
    row = dict(exit=returncode, why=next((l.strip() for l in stdout.splitlines() if l.startswith("error:")), ""))
    resp = os.path.join(out, "response.csv")
    if not os.path.exists(resp):
        row["why"] = row["why"] or stdout.strip().splitlines()[-1][:200]
        return row
    ms = read_csv(resp)
    row["rtol"] = json.load(open(os.path.join(out, "config.json")))["options"]["rtol"]
    steps = max(len(ms["step"]) - 1, 1)
    row.update(last_strain=float(-ms["axial_strain"][-1]), cut_steps=int(np.sum(ms["cuts"][1:] > 0)),
               evaluations_per_step=float(ms["iterations"][1:].sum()) / steps,
               dem_work_per_step=float(ms["dem_work"][1:].mean()))
    timing = os.path.join(out, "timing.json")
    if os.path.exists(timing):  # finished: the attempts of cut steps counted too
        t = json.load(open(timing))
        row.update(evaluations_per_step=t["iterations"] / t["steps"], dem_work_per_step=t["dem_work_mean"])
    ref_path = os.path.join(out, "reference.csv")
    if os.path.exists(ref_path):
        ref = read_csv(ref_path)
        qp = ref["q"] / ref["p"]
        peak = float(-ref["axial_strain"][np.argmax(qp)])
        row.update(dem_peak_strain=peak, dem_peak_qp=float(qp.max()),
                   multiscale_peak_strain=float(-ms["axial_strain"][np.argmax(ms["q"] / ms["p"])]),
                   qp_rms_to_peak=qp_rms(ms, ref, peak), qp_rms_to_peak_plus_1=qp_rms(ms, ref, peak + 0.01))
    return row


def converged_path(out):
    """The run in ``out``: its response rows, its RVE file, its DEM rate, and per converged step k >= 1 the cell's
    (lateral, axial) stretch increments (1 + e_k) / (1 + e_k-1) - 1 (tension positive), as a restart applies them."""
    from yade_rve.file_io import read_csv
    config = json.load(open(os.path.join(out, "config.json")))
    ms = read_csv(os.path.join(out, "response.csv"))
    ex, ey = ms["lateral_strain"], ms["axial_strain"]
    steps = [((1 + ex[k]) / (1 + ex[k - 1]) - 1, (1 + ey[k]) / (1 + ey[k - 1]) - 1) for k in range(1, len(ex))]
    return ms, config["rve"], config["options"]["dem_strain_rate"], steps


def line(row):
    """``row`` as one printed line."""
    return ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items())
