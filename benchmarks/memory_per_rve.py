"""The marginal peak memory per RVE of a whole run: the slope of its peak memory between two mesh sizes.

For each case, the whole command a user runs (``scripts/py demos/<demo>.py`` with its defaults: the fork
trials, the checkpoint of the last step, the micro output and its pictures), for one load step and without
the pure-DEM reference (one RVE, run after the multiscale run), on two meshes.  How it samples: every 0.1 s, the
proportional set size (Pss of /proc/PID/smaps_rollup: shared pages divided among the processes sharing them,
so the copy-on-write forks count only what they copied) of every process in the command's process tree
(the rank, its YADE workers, their fork trials, their renderers), summed; the peak of that sum over the run.
The slope between the two meshes, (peak_b - peak_a) / (RVEs_b - RVEs_a), is the memory each further RVE
costs, trials included; the intercept is what the run needs besides its RVEs (Python, dolfinx, YADE's
imports in each worker).  Where a peak does not come from the RVEs (the outputs after the last step), that
slope hides them: the same slope of the workers' own peak (the processes holding the RVEs) is written beside it.  A first run of the smaller mesh prepares the RVE (cached) and compiles the forms,
outside the measurement.

Writes benchmarks/results/memory_per_rve.csv (one row per run) and memory_per_rve_summary.csv (per case and
trials: slope and intercept); the rows of other cases and trials already there are kept.

Usage: scripts/py benchmarks/memory_per_rve.py [CASE ...] [--trials fork|restore|compact ...]   (cases:
       triaxial_1000, biaxial_400; the default trials fork; about 10 min for both on 2 cores, 6 GB at most)
"""
import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time

from coupling.farms.trial_memory import rollup_mb
from coupling.farms.workers import process_tree
from runner import PY, RESULTS, ROOT, read_rows, write_rows

# case: (demo, options, the two meshes (their RVE counts))
CASES = {
    "triaxial_1000": ("triaxial", ["--particles", "1000", "--steps", "1"],
                      ((["--mesh", "2", "2", "2"], 64), (["--mesh", "4", "4", "4"], 512))),
    "biaxial_400": ("biaxial", ["--particles", "400", "--steps", "1"],
                    ((["--mesh", "2", "4"], 32), (["--mesh", "8", "16"], 512))),
}
SAMPLE_SECONDS = 0.1


def is_worker(pid):
    """True for a YADE worker process (``python -m yade_rve worker``: the holders of the RVEs and their forks)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return b"yade_rve\0worker" in f.read()
    except OSError:
        return False


def peak_of(cmd, workers=False):
    """(peak MB of the summed Pss of ``cmd``'s process tree, the most processes seen at once, wall seconds); with
    ``workers`` also the peak of the workers' part of that sum (the processes that hold the RVEs: is_worker)."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    peak, most, in_workers, t0 = [0.0], [0], [0.0], time.perf_counter()
    log = []
    reader = threading.Thread(target=lambda: log.extend(p.stdout), daemon=True)
    reader.start()
    while p.poll() is None:
        pids = process_tree(p.pid)
        pss = {q: rollup_mb(q, "Pss") for q in pids}
        peak[0] = max(peak[0], sum(pss.values()))
        if workers:
            in_workers[0] = max(in_workers[0], sum(v for q, v in pss.items() if is_worker(q)))
        most[0] = max(most[0], len(pids))
        time.sleep(SAMPLE_SECONDS)
    reader.join()
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{''.join(log)[-3000:]}")
    found = (peak[0], most[0], time.perf_counter() - t0)
    return found + (in_workers[0],) if workers else found


def main(cases, trials):
    rows, summary = [], []
    for case in cases:
        demo, opts, meshes = CASES[case]
        for how in trials:
            measured = []
            for i, (mesh, rves) in enumerate(meshes):
                with tempfile.TemporaryDirectory() as tmp:
                    cmd = [PY, os.path.join(ROOT, "demos", f"{demo}.py"), "--out", os.path.join(tmp, "o"),
                           "--overwrite", *opts, *mesh, "--no-reference", "--trials", how]
                    if i == 0:  # the RVE prepared (cached) and the forms compiled before anything is measured
                        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
                    peak, most, seconds, held = peak_of(cmd, workers=True)
                measured.append((rves, peak, held))
                rows.append(dict(case=case, trials=how, rves=rves, peak_pss_mb=peak, processes=most,
                                 seconds=seconds, peak_mb_per_rve=peak / rves, workers_peak_pss_mb=held))
                print(f"{case}, {how} trials: {rves} RVEs, peak {peak:.0f} MB over {most} processes "
                      f"({peak / rves:.2f} MB per RVE), {seconds:.0f} s", flush=True)
            (na, pa, wa), (nb, pb, wb) = measured
            slope, in_workers = (pb - pa) / (nb - na), (wb - wa) / (nb - na)
            summary.append(dict(case=case, trials=how, slope_mb_per_rve=slope, intercept_mb=pa - slope * na,
                                workers_slope_mb_per_rve=in_workers))
            print(f"{case}, {how} trials: {slope:.2f} MB per further RVE ({in_workers:.2f} in the workers' peak), "
                  f"{pa - slope * na:.0f} MB besides the RVEs", flush=True)
    done = {(r["case"], r["trials"]) for r in summary}
    for name, new in (("memory_per_rve.csv", rows), ("memory_per_rve_summary.csv", summary)):
        old = read_rows(name) if os.path.exists(os.path.join(RESULTS, name)) else []
        kept = [r for r in old if (r["case"], r.get("trials") or "fork") not in done]
        columns = list(new[0]) if new else list(old[0])
        write_rows(name, [{c: dict(r, trials=r.get("trials") or "fork").get(c) for c in columns} for r in kept + new])


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("cases", nargs="*", metavar="CASE", help=f"of {', '.join(CASES)} (default: all)")
    ap.add_argument("--trials", nargs="+", default=["fork"], choices=["fork", "restore", "compact"])
    args = ap.parse_args()
    if set(args.cases) - set(CASES):
        ap.error(f"unknown case(s) {', '.join(sorted(set(args.cases) - set(CASES)))}; known: {', '.join(CASES)}")
    main(args.cases or list(CASES), args.trials)
