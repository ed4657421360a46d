"""Shared helpers of the benchmark scripts: run a demo in a subprocess, read its outputs, write results.

Not a timed test: each benchmark prints its figures and saves them under benchmarks/results/.
"""
import csv
import json
import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benchmarks", "results")
PY = os.path.join(ROOT, "scripts", "py")


def run_demo(demo, out, opts, check=True):
    """Run ``demos/<demo>.py --out OUT OPTS`` (no reference, no micro output, no checkpoints).

    Returns (exit code, response columns or None, timing dict or {}, log text)."""
    from yade_rve.file_io import read_csv
    cmd = [PY, os.path.join(ROOT, "demos", demo + ".py"), "--out", out, "--overwrite", "--no-reference",
           "--no-micro", "--checkpoint-every", "0", *map(str, opts)]
    print("running", demo, " ".join(map(str, opts)), flush=True)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if check and p.returncode != 0:
        raise SystemExit(f"{demo} {' '.join(map(str, opts))} failed ({p.returncode}):\n{p.stdout[-3000:]}")
    resp = os.path.join(out, "response.csv")
    timing = os.path.join(out, "timing.json")
    return (p.returncode, read_csv(resp) if os.path.exists(resp) else None,
            json.load(open(timing)) if os.path.exists(timing) else {}, p.stdout)


def timed_command(cmd, name):
    """Run the command ``cmd`` (its output captured); return (its output, its wall seconds), or exit naming
    ``name`` with the output's end if it failed."""
    import time
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seconds = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{name} failed ({p.returncode}):\n{p.stdout[-3000:]}")
    return p.stdout, seconds


def yade_reference(rve, out, *opts):
    """Pure-DEM reference on ``rve`` (``python -m yade_rve reference``); return its columns."""
    from coupling.rve_files import yade_rve
    from yade_rve.file_io import read_csv
    yade_rve("reference", "--rve", rve, "--out", out, *opts)
    return read_csv(os.path.join(out, "response.csv"))


def write_rows(name, rows):
    """Write ``rows`` (list of dicts) to benchmarks/results/<name> atomically; return the path."""
    from yade_rve.file_io import write_csv
    path = os.path.join(RESULTS, name)
    write_csv(path, rows)
    print("wrote", path)
    return path


def write_figure(fig, name, dpi=100):
    """Lay out and save the matplotlib figure ``fig`` as benchmarks/results/<name>; return the path."""
    fig.tight_layout()
    path = os.path.join(RESULTS, name)
    fig.savefig(path, dpi=dpi)
    print("wrote", path)
    return path


def qp_error(resp, ref, limit):
    """RMS of the q/p difference between the responses ``resp`` and ``ref`` (columns axial_strain, q, p) over
    the steps with axial strain (compression) up to ``limit``, relative to ref's RMS q/p there."""
    import numpy as np
    n = min(len(resp["q"]), len(ref["q"]))
    e = -np.asarray(ref["axial_strain"][:n], dtype=float)
    m = (e > 0) & (e <= limit + 1e-9)
    a, b = (np.asarray(r["q"][:n], dtype=float) / np.asarray(r["p"][:n], dtype=float) for r in (ref, resp))
    return float(np.sqrt(np.mean((b[m] - a[m]) ** 2)) / np.sqrt(np.mean(a[m] ** 2)))


def read_rows(name):
    """Rows of benchmarks/results/<name> (numbers as floats where they parse)."""
    def conv(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return v
    with open(os.path.join(RESULTS, name)) as f:
        return [{k: conv(v) for k, v in r.items()} for r in csv.DictReader(f)]


def pareto(points):
    """Indices of the (time, error) points that no other point beats in both (ties do not dominate)."""
    keep = []
    for i, (t, e) in enumerate(points):
        if not any((t2 <= t and e2 <= e) and (t2 < t or e2 < e) for j, (t2, e2) in enumerate(points) if j != i):
            keep.append(i)
    return keep
