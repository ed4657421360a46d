"""Every demo's quick default as a user runs it: the whole command, its default outputs, time and DEM work.

The README's table of demos and its scene sections quote these figures; this script measures them again on
the present code (``scripts/py demos/<demo>.py --out DIR``, nothing else: pure-DEM reference, micro output,
checkpoints and pictures included, one demo after another on this machine).  For each demo it records the
whole command's wall time (and how many RVEs it had to prepare first: a cold cache's one-time cost, which the
README's times leave out), timing.json's figures (load steps, RVE evaluations, DEM work per step, checkpoint
time) and the demo's own result lines (what it prints after its run: the comparison with pure DEM, the
bearing pressure, the earth pressures...), to benchmarks/results/quick_defaults.csv; each demo's
response.csv is kept as benchmarks/results/quick_<demo>_response.csv (quick_<demo>_<run>_response.csv for a
demo of several runs).

Usage: scripts/py benchmarks/quick_defaults.py [DEMO ...]   (about 15 min for all; default: all demos but
       single_element, whose check is benchmarks/accuracy.py's)
       scripts/py benchmarks/quick_defaults.py --report     (quick_defaults.png from the CSV)
"""
import glob
import json
import os

import re
import shutil
import sys
import tempfile

from runner import PY, RESULTS, ROOT, read_rows, timed_command, write_rows

DEMOS = ("biaxial", "cyclic_simple_shear", "cavity_inflation", "footing", "retaining_wall", "triaxial",
         "undrained_biaxial")
# the whole-command times the README first quoted (s, the commit that measured them; single runs, not re-run)
FIRST_QUOTED = {"biaxial": (27, "f127a92"), "footing": (232, "c777aec"), "retaining_wall": (92, "417ca67"),
                "triaxial": (97, "bb8f015"), "undrained_biaxial": (314, "35e0a46")}


RUN_HEADER = re.compile(r"^.+: .+ elements, .+ RVEs, backend ")  # "biaxial compression: 2 x 4 elements, ..."


def result_lines(log):
    """The lines a demo prints about its results (the comparison with pure DEM, the bearing pressure, the earth
    pressures...): the unindented lines after its first load step's line, without the step lines, the runs'
    summaries' first lines (their details are indented), the header of a second run (the retaining wall's
    passive one) and the libraries' warnings."""
    out, started = [], False
    for line in log.splitlines():
        if re.match(r"step \d+(/\d+)?: ", line):
            started = True
            continue
        if (not started or not line.strip() or line.startswith((" ", "INFO:", "WARNING:"))
                or re.search(r": \d+ load steps in [\d.]+ s", line)):
            continue
        if not RUN_HEADER.match(line):
            out.append(line.strip())
    return out


def timings(out):
    """The summed timing.json figures of a demo's run(s) in ``out`` (the retaining wall runs two)."""
    keys = ("steps", "iterations", "checkpoint_seconds")
    total, work, steps = dict.fromkeys(keys, 0.0), [], 0
    for path in sorted(glob.glob(os.path.join(out, "**", "timing.json"), recursive=True)):
        t = json.load(open(path))
        for k in keys:
            total[k] += float(t.get(k, 0.0))
        if "dem_work_mean" in t:
            work.append((t["dem_work_mean"] * t["steps"], t.get("dem_work_max", float("nan"))))
            steps += t["steps"]
    total["dem_work_mean"] = sum(w for w, _ in work) / steps if steps else float("nan")
    total["dem_work_max"] = max((m for _, m in work), default=float("nan"))
    return total


def cached_rves():
    """The prepared RVEs in the cache (coupling.rve_files.cache_dir): a run that prepares one pays for it once."""
    from coupling.rve_files import cache_dir
    return set(glob.glob(os.path.join(cache_dir(), "rve_*.xml.bz2")))


def run(demo, work):
    """Run demo ``demo``'s quick default in ``work``; return its row."""
    out = os.path.join(work, demo)
    cmd = [PY, os.path.join(ROOT, "demos", demo + ".py"), "--out", out]
    print("running", " ".join(cmd[1:]), flush=True)
    before = cached_rves()
    log, seconds = timed_command(cmd, demo)
    prepared = len(cached_rves() - before)
    lines = result_lines(log)
    for line in lines:
        print("   ", line)
    t = timings(out)
    print(f"{demo}: {seconds:.0f} s ({prepared} RVEs prepared), {t['steps']:.0f} steps, {t['iterations']:.0f} RVE "
          f"evaluations, DEM work {t['dem_work_mean']:.2f} (max {t['dem_work_max']:.2f})", flush=True)
    for path in sorted(glob.glob(os.path.join(out, "**", "response.csv"), recursive=True)):
        run_dir = os.path.relpath(os.path.dirname(path), out)  # "." or a run's folder (the wall's active, ...)
        if "work" in run_dir.split(os.sep):  # a run's scratch (its pure-DEM reference's own files)
            continue
        stem = demo if run_dir == "." else f"{demo}_{run_dir.replace(os.sep, '_')}"
        shutil.copyfile(path, os.path.join(RESULTS, f"quick_{stem}_response.csv"))
    return dict(demo=demo, command_seconds=seconds, rves_prepared=prepared, **t, result=" | ".join(lines))


def chart(rows):
    """quick_defaults.png: each demo's whole-command time (with the README's first-quoted one) and DEM work."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from runner import write_figure
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    names = [r["demo"] for r in rows]
    x = range(len(rows))
    ax1.bar(x, [r["command_seconds"] for r in rows], color="tab:blue",
            label="this run (benchmarks/quick_defaults.py)")
    first = [(i, FIRST_QUOTED[n][0]) for i, n in enumerate(names) if n in FIRST_QUOTED]
    ax1.plot([i for i, _ in first], [t for _, t in first], "kD", label="first quoted in the README")
    ax1.set_ylabel("whole command (s, 2 cores)")
    ax1.legend(fontsize=8)
    w = 0.4
    ax2.bar([i - w / 2 for i in x], [r["dem_work_mean"] for r in rows], w, color="tab:green", label="mean")
    ax2.bar([i + w / 2 for i in x], [r["dem_work_max"] for r in rows], w, color="tab:olive", label="largest step")
    ax2.set_ylabel("DEM work per load step (evaluations)")
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.set_xticks(list(x))
        ax.set_xticklabels([n.replace("_", " ") for n in names], rotation=30, ha="right", fontsize=8)
    fig.suptitle("every demo's quick default as a user runs it (default outputs included)", fontsize=9)
    write_figure(fig, "quick_defaults.png")


def main():
    if sys.argv[1:] == ["--report"]:
        return chart(read_rows("quick_defaults.csv"))
    names = sys.argv[1:] or list(DEMOS)
    for n in names:
        if not os.path.exists(os.path.join(ROOT, "demos", n + ".py")):
            raise SystemExit(f"unknown demo {n!r}; choose from {', '.join(DEMOS)}")
    path = os.path.join(RESULTS, "quick_defaults.csv")
    kept = {r["demo"]: r for r in read_rows("quick_defaults.csv")} if os.path.exists(path) else {}
    with tempfile.TemporaryDirectory() as work:
        for n in names:
            kept[n] = run(n, work)
            write_rows("quick_defaults.csv", [kept[d] for d in DEMOS if d in kept]
                       + [r for d, r in kept.items() if d not in DEMOS])
    chart(read_rows("quick_defaults.csv"))


if __name__ == "__main__":
    main()
