"""The original authors' FEMxDEM (Escript + YADE) and this project side by side, on the same RVE, on P32.

P32: a 50 x 100 mm biaxial specimen of 2 x 4 elements (32 Gauss points) under 100 kPa, 10 steps of 0.1 %
axial strain, 2 processes, both on the authors' own 400-disc packing (their ``prepareRVE.py``).  The
original: Debian's ``examples/FEMxDEM/biaxialSmooth.py`` set to that size (eight-node elements with 2 x 2
Gauss points, its tolerance 1e-2 on ||du||/||u||, its own per-step outputs), run from a scratch copy with
``python3-escript``.  The project: ``demos/biaxial.py --rve <that packing> --mesh 2 4 --steps 10
--strain-per-step 1e-3 --particles 400 --rtol 1e-3 --no-reference --no-micro`` with every other default
(outputs and checkpoint policy as a user gets them), one whole command each, timed from the outside.

Usage: scripts/py benchmarks/vs_original.py       Writes benchmarks/results/vs_original.csv and .png.
Without python3-escript it says so and exits 0 (nothing is written).
"""
import glob
import os

import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from runner import PY, RESULTS, ROOT, write_rows

EXAMPLES = "/usr/share/doc/yade/examples/FEMxDEM"
MODULES = "/usr/lib/x86_64-linux-gnu/yade-double/py/yade/FEMxDEM"
ESCRIPT = "/usr/lib/python3-escript"
YADE = "/usr/bin/yade-double"
STEPS = 10


def original_checkout(work):
    """A runnable scratch copy of the original example and modules (Python 2 leftovers patched)."""
    src = os.path.join(work, "original")
    shutil.copytree(MODULES, os.path.join(src, "FEMxDEM"))
    for f in glob.glob(os.path.join(src, "FEMxDEM", "*.py")):
        text = open(f).read().replace("file(", "open(")
        open(f, "w").write(text)
    os.symlink(YADE, os.path.join(src, "FEMxDEM", "yadeimport.py"))
    shutil.copy(os.path.join(EXAMPLES, "prepareRVE.py"), src)
    script = open(os.path.join(EXAMPLES, "biaxialSmooth.py")).read().replace("file(", "open(")
    for pattern, value in ((r"^nx = 8$", "nx = 2"), (r"^ny = 16$", "ny = 4"), (r"^nump = 16$", "nump = 2"),
                           (r"^while t < 100:", f"while t < {STEPS}:")):
        script, n = re.subn(pattern, value, script, flags=re.M)
        assert n == 1, pattern
    open(os.path.join(src, "biaxialSmooth.py"), "w").write(script)
    return src


def run_original(src):
    """(wall seconds, DEM evaluations, rows of axial strain and q/p) of the original code."""
    env = dict(os.environ, PYTHONPATH=f"{ESCRIPT}:{os.path.join(src, 'FEMxDEM')}",
               LD_LIBRARY_PATH=os.path.join(ESCRIPT, "lib"), OMP_NUM_THREADS="1")
    subprocess.run([YADE, "-n", "-x", "prepareRVE.py"], cwd=src, env=env, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, timeout=1800)
    t0 = time.perf_counter()
    p = subprocess.run([YADE, "-n", "-x", "biaxialSmooth.py"], cwd=src, env=env, stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True, timeout=3600)
    wall = time.perf_counter() - t0
    if not os.path.exists(os.path.join(src, "result", "biaxial_surf.dat")):
        raise SystemExit(f"the original code failed:\n{p.stdout[-3000:]}")
    iterations = p.stdout.count("Not converged after")  # one line per iteration, each one DEM evaluation
    evaluations = iterations + STEPS                     # ... plus each step's first
    data = np.array([[float(x) for x in l.split()] for l in open(os.path.join(src, "result", "biaxial_surf.dat"))
                     if l.strip() and not l.startswith("#")])
    syy, sxx = data[:, 1] / data[:, 2], -1e5  # top force / top length; the side pressure (tension positive)
    return wall, evaluations, data[:, 0], np.abs(sxx - syy) / (-(sxx + syy) / 2)


def project_rve(src, work):
    """The original's packing (0.yade.gz) as a project RVE: .xml.bz2 and its summary .json."""
    rve = os.path.join(work, "original_rve.xml.bz2")
    code = ("import json\n"
            "from yade_rve.yade_env import O\nfrom yade_rve import homogenise\n"
            "O.load(%r); O.save(%r)\njson.dump(homogenise.summary(), open(%r, 'w'))\n"
            % (os.path.join(src, "0.yade.gz"), rve, rve[:-8] + ".json"))
    subprocess.run([PY, "-c", code], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return rve


def run_project(rve, out):
    """(wall seconds of the whole command, RVE evaluations, axial strain, q/p, timing) of demos/biaxial.py."""
    from yade_rve.file_io import read_csv
    import json
    cmd = [PY, os.path.join(ROOT, "demos", "biaxial.py"), "--out", out, "--overwrite", "--rve", rve, "--mesh", "2", "4",
           "--steps", str(STEPS), "--strain-per-step", "1e-3", "--particles", "400", "--rtol", "1e-3",
           "--no-reference", "--no-micro"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    r = read_csv(os.path.join(out, "response.csv"))
    timing = json.load(open(os.path.join(out, "timing.json")))
    return wall, int(timing["iterations"]), r["axial_strain"], r["q"] / r["p"], timing


def main():
    if not os.path.isdir(ESCRIPT):
        print("python3-escript is not installed (apt-get install python3-escript): the original code cannot run; "
              "nothing measured")
        return 0
    with tempfile.TemporaryDirectory() as work:
        src = original_checkout(work)
        print("running the original FEMxDEM (Escript + YADE) on P32 ...", flush=True)
        w_orig, n_orig, ea_orig, qp_orig = run_original(src)
        rve = project_rve(src, work)
        print("running demos/biaxial.py on the same RVE ...", flush=True)
        w_proj, n_proj, ea_proj, qp_proj, timing = run_project(rve, os.path.join(work, "project"))
    qp_ref = np.interp(-ea_proj, -ea_orig, qp_orig)
    rms = float(np.sqrt(np.mean((qp_proj[1:] - qp_ref[1:]) ** 2)) / np.sqrt(np.mean(qp_ref[1:] ** 2)))
    worst = float(np.max(np.abs(qp_proj[1:] - qp_ref[1:]) / np.abs(qp_ref[1:])))
    rows = [dict(code="original FEMxDEM (Escript + YADE)", wall_seconds=w_orig, rve_evaluations=n_orig),
            dict(code="femxdem (demos/biaxial.py, defaults)", wall_seconds=w_proj, rve_evaluations=n_proj,
                 checkpoint_seconds=timing["checkpoint_seconds"], setup_seconds=timing["setup_seconds"],
                 dem_work_mean=timing.get("dem_work_mean", float("nan")))]
    for r in rows:
        r.update(speedup=w_orig / r["wall_seconds"], qp_rms_vs_original=rms, qp_max_vs_original=worst)
    write_rows("vs_original.csv", rows)
    curve = [dict(axial_strain=float(e), qp_project=float(q), qp_original=float(o))
             for e, q, o in zip(ea_proj, qp_proj, qp_ref)]
    write_rows("vs_original_curve.csv", curve)
    print(f"original {w_orig:.1f} s ({n_orig} RVE evaluations), project {w_proj:.1f} s ({n_proj}): "
          f"{w_orig / w_proj:.1f} x faster; q/p {100 * rms:.2f} % RMS apart (max {100 * worst:.2f} %)")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from yade_rve.file_io import save_figure
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ax[0].plot(-100 * ea_orig, qp_orig, "s-", label="original FEMxDEM")
    ax[0].plot(-100 * ea_proj, qp_proj, "o--", label="femxdem")
    ax[0].set_xlabel("axial strain (%)")
    ax[0].set_ylabel("q/p")
    ax[0].legend()
    ax[0].grid(alpha=0.3)
    ax[1].barh(["original FEMxDEM", "femxdem"], [w_orig, w_proj], color=["C0", "C1"])
    for i, w in enumerate((w_orig, w_proj)):
        ax[1].text(w, i, f" {w:.1f} s", va="center")
    ax[1].set_xlabel("wall seconds of the whole command (P32, 10 steps, 2 processes)")
    fig.suptitle(f"same RVE, P32: {w_orig / w_proj:.1f} x faster, q/p within {100 * rms:.2f} % RMS")
    save_figure(fig, os.path.join(RESULTS, "vs_original.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
