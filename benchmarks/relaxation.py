"""Why continued evaluations re-run a tail of the step instead of deforming the trial on (issue 20).

One RVE (the paper's 400-disc packing), loaded by 5 and by 15 biaxial steps (0.1 % axial compression,
0.03 % lateral extension per step, committed), then at the next step:

* **pause**: the q/p of an evaluation after N more DEM steps at zero strain rate, against the evaluation
  itself (N = 1 to 20): a stopped RVE relaxes;
* **continued evaluations** of the step's increment dH from a first trial along a kinked increment (a x dH,
  or its lateral part x b), against the restart along dH: the removed continuation (the trial deformed on
  by the correction, which pauses it: a lag step and a correction's few slow steps) and the tail re-run
  (``RVE.apply(continued=True)``) with ``tail`` 0.1, 0.25 (the default) and 0.5.

At the demos' DEM rate (3e-5 strain per DEM step) and the original authors' (1e-5).  One process, about a
minute.  Writes benchmarks/results/relaxation.csv and relaxation.png.

Usage: scripts/py benchmarks/relaxation.py
"""

import numpy as np

from runner import write_figure, write_rows

STEP = np.array([[3e-4, 0.0], [0.0, -1e-3]])
KINKS = {"a 0.90": (0.90, 1.0), "a 0.97": (0.97, 1.0), "a 1.03": (1.03, 1.0), "a 1.10": (1.10, 1.0),
         "lateral 0.90": (1.0, 0.90), "lateral 1.10": (1.0, 1.10)}


def qp(s):
    return 2 * np.hypot((s[0] - s[1]) / 2, s[2]) / (-(s[0] + s[1]) / 2)


def measure(rve_file, rate, loaded):
    from yade_rve import deformation, homogenise
    from yade_rve.exchange import dem_steps_for
    from yade_rve.rve import RVE
    rows = []
    rve = RVE(rve_file, strain_per_step=rate, own_scene=True)
    for _ in range(loaded):
        rve.apply(STEP)
        rve.commit()
    base = dict(rate=rate, loaded_steps=loaded)
    restart = qp(rve.apply(STEP)[0])
    done = 0
    for n in (1, 2, 3, 5, 10, 20):  # the same trial, stepped on at zero rate
        deformation._steps(n - done)
        done = n
        rows.append(dict(base, kind="pause", case=f"{n} steps", qp_change=qp(homogenise.stress_and_tangent(2)[0])
                         / restart - 1))
    rve.revert()
    for name, (a, b) in KINKS.items():
        first = a * STEP
        first[0, 0] *= b
        rve.apply(first)  # the removed continuation: the paused trial deformed on by the correction
        eye = np.eye(2)
        X = (eye + STEP) @ np.linalg.inv(eye + first) - eye
        rve._stop_spin()
        deformation._deform(X, dem_steps_for(X, rate), rve._body_states())
        rows.append(dict(base, kind="paused continuation (removed)", case=name,
                         qp_change=qp(homogenise.stress_and_tangent(2)[0]) / restart - 1))
        rve.revert()
        for tail in (0.1, 0.25, 0.5):
            rve.tail = tail
            rve.apply(first)
            s = rve.apply(STEP, continued=True)[0]
            rve.revert()
            rows.append(dict(base, kind=f"tail {tail:g}", case=name, qp_change=qp(s) / restart - 1))
    return rows


def main():
    from coupling.rve_files import prepared_rve
    rve_file = prepared_rve(400, 1e5, 1)
    rows = []
    for rate in (3e-5, 1e-5):
        for loaded in (5, 15):
            rows += measure(rve_file, rate, loaded)
            print(rate, loaded, "done", flush=True)
    write_rows("relaxation.csv", rows)
    chart(rows)


def chart(rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for rate, ls in ((3e-5, "-"), (1e-5, "--")):
        for loaded, c in ((5, "C0"), (15, "C1")):
            sel = [r for r in rows if r["kind"] == "pause" and r["rate"] == rate and r["loaded_steps"] == loaded]
            ax1.plot([int(r["case"].split()[0]) for r in sel], [100 * r["qp_change"] for r in sel], ls, color=c,
                     marker="o", label=f"rate {rate:g}, after {loaded} steps")
    ax1.set_xlabel("DEM steps at zero strain rate after the evaluation")
    ax1.set_ylabel("q/p change (%)")
    ax1.set_title("a stopped RVE relaxes", fontsize=9)
    ax1.legend(fontsize=7)
    kinds = ["paused continuation (removed)", "tail 0.1", "tail 0.25", "tail 0.5"]
    cases = list(KINKS)
    width = 0.8 / len(kinds)
    for i, kind in enumerate(kinds):
        vals = [np.sqrt(np.mean([r["qp_change"] ** 2 for r in rows if r["kind"] == kind and r["case"] == c]))
                for c in cases]
        ax2.bar(np.arange(len(cases)) + (i - len(kinds) / 2 + 0.5) * width, 100 * np.array(vals), width,
                label=kind)
    ax2.set_xticks(range(len(cases)))
    ax2.set_xticklabels(cases, fontsize=7)
    ax2.set_xlabel("first trial of the step (its increment x a, or its lateral part x b)")
    ax2.set_ylabel("|q/p - restart's| (%, RMS over rates and states)")
    ax2.set_title("continued evaluations of the step's increment", fontsize=9)
    ax2.legend(fontsize=7)
    fig.suptitle("one 400-disc RVE under biaxial loading", fontsize=9)
    write_figure(fig, "relaxation.png")


if __name__ == "__main__":
    main()
