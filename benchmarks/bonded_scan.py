"""Is there an equilibrium at the bonded single element's breakage step? (issue 44)

The single element of identical RVEs between smooth platens is one RVE under mixed control: the load step fixes
the axial increment and the Newton iteration seeks the lateral one at which the lateral stress is the confining
pressure (-100 kPa).  Restarted evaluations apply the increment linearly from the converged state, so the
iteration seeks a root of one function, the lateral stress after the step against the lateral increment.  This
benchmark draws that function where the iteration fails.

``demos/single_element.py`` with 400-disc RVEs bonded at 2e7 Pa, ``--continuation off`` (every evaluation a
restart), ``--rtol 1e-3`` (the unbonded default), load steps of 1e-3, stops at its breakage step (exit 3) after checkpointing its last converged step (and
every fifth); its converged path is replayed on the same RVE in pure DEM (the same linear increments), once
continued in memory and once restored from scene strings after every step (the same states to round-off): how far
the two replays' lateral stresses part, and the run's. From the run's converged states of step K (its checkpoints:
its last converged step, and 5 steps earlier) the next step's axial increment (1e-3, and the sixteenth of it, the
smallest cut) is applied with lateral increments over a range (-0.2 to 1.6 x the axial one; the run's were 0.12 to
0.55 x), each from the converged state: the lateral stress and the bonds broken in the step, per lateral increment.

Writes benchmarks/results/bonded_scan.csv, bonded_scan_twin.csv (the run and the two replays per step) and
bonded_scan.png.
Usage: scripts/py benchmarks/bonded_scan.py   (about 4 min)
"""
import json
import os
import tempfile

import numpy as np

import bonded_runs
from runner import write_figure, write_rows

STRENGTH, STEP, P0 = 2e7, 1e-3, -1e5
LATERAL = np.linspace(-2e-4, 1.6e-3, 37)  # lateral increments tried per 1e-3 axial (widening positive)


def replayed(out, upto, twin=False):
    """The RVE of the run in ``out`` after its converged steps 1..``upto`` replayed (linearly, as restarts apply
    them), and per step its lateral stress (Pa) and intact bonds.  ``twin``: each converged state restored from
    its scene string before the next step (as restore trials do; a restored copy is the state to round-off,
    about 1e-14), instead of continued in memory."""
    from yade_rve.homogenise import intact_bonds
    from yade_rve.rve import RVE
    ms, state, rate, steps = bonded_runs.converged_path(out)
    rve, path = RVE(state, strain_per_step=rate, own_scene=True), []
    for k, (dx, dy) in enumerate(steps[:upto], start=1):
        s, _, _ = rve.apply(np.diag([dx, dy]))
        path.append((float(-ms["axial_strain"][k]), float(s[0]), intact_bonds()))
        rve.commit()
        if twin:
            rve.revert()  # (the next apply restores the converged state from its string)
    return rve, path


def scan(rve, axial, at, before):
    """Rows of lateral increment, lateral and axial stress (Pa) and bonds broken (of ``before`` intact) for the
    step of axial increment ``axial`` from the converged state of ``rve`` (at axial strain ``at``)."""
    from yade_rve.homogenise import intact_bonds
    rows = []
    for dx in LATERAL * axial / STEP:
        s, _, _ = rve.apply(np.diag([dx, -axial]))
        rows.append(dict(from_axial_strain=at, axial_increment=axial, lateral_increment=float(dx),
                         sxx=float(s[0]), syy=float(s[1]), bonds_broken=before - intact_bonds()))
    rve.revert()
    return rows


def ms_sxx(out, k):
    """The run's lateral stress (Pa) at step ``k``."""
    from yade_rve.file_io import read_csv
    return float(read_csv(os.path.join(out, "response.csv"))["sxx"][k])


def crossings(rows):
    """The lateral increments between which the lateral stress crosses the confining pressure P0 (a root)."""
    s = np.array([r["sxx"] for r in rows]) - P0
    dx = [r["lateral_increment"] for r in rows]
    return [(dx[i], dx[i + 1]) for i in range(len(s) - 1) if s[i] * s[i + 1] <= 0]


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for key in sorted({(r["from_axial_strain"], r["axial_increment"]) for r in rows}):
        mine = [r for r in rows if (r["from_axial_strain"], r["axial_increment"]) == key]
        ax.plot([1e3 * r["lateral_increment"] for r in mine], [r["sxx"] / 1e3 for r in mine], "-o", ms=3,
                label=f"step from {100 * key[0]:.1f} %, axial increment {key[1]:g}")
    ax.axhline(P0 / 1e3, color="k", lw=0.8, ls=":", label="confining pressure")
    ax.set_xlabel("lateral strain increment (1e-3, widening positive)")
    ax.set_ylabel("lateral stress after the step (kPa)")
    ax.set_title("bonded RVE (2e7 Pa, 400 discs): lateral stress against the lateral increment", fontsize=9)
    ax.legend(fontsize=7)
    write_figure(fig, path)


def main():
    rows = []
    with tempfile.TemporaryDirectory() as work:
        out = os.path.join(work, "off")
        run = bonded_runs.run("single_element.py", out, [*bonded_runs.material_options(STRENGTH, work), "--steps",
                                                          "40", "--continuation", "off", "--rtol", "1e-3",
                                                          "--checkpoint-every", "5",
                                                          "--keep-checkpoints", "10"])
        print(bonded_runs.line(run), flush=True)
        from yade_rve.file_io import read_csv
        from yade_rve.homogenise import intact_bonds
        from yade_rve.rve import RVE
        rate = json.load(open(os.path.join(out, "config.json")))["options"]["dem_strain_rate"]
        last = len(read_csv(os.path.join(out, "response.csv"))["step"]) - 1
        _, path = replayed(out, last)
        _, twin = replayed(out, last, twin=True)
        write_rows("bonded_scan_twin.csv", [dict(axial_strain=a[0], run_sxx=ms_sxx(out, k + 1), sxx=a[1],
                                                 restored_sxx=b[1], intact_bonds=a[2], restored_intact_bonds=b[2])
                                            for k, (a, b) in enumerate(zip(path, twin))])
        apart = next((a for a, b in zip(path, twin) if abs(a[1] - b[1]) > 0.01 * abs(P0)), None)
        print("the path continued in memory and restored from strings each step (round-off apart): lateral stresses "
              + (f"more than 1 kPa apart from {100 * apart[0]:.1f} %" if apart else "within 1 kPa throughout")
              + f", {max(abs(a[1] - b[1]) for a, b in zip(path, twin)) / 1e3:.1f} kPa at most; the run's last "
              f"step {ms_sxx(out, last) / 1e3:.1f} kPa, the replay's {path[-1][1] / 1e3:.1f}", flush=True)
        for k in (last - 5, last):  # the run's own converged states, from its checkpoints
            rve = RVE(os.path.join(out, "checkpoints", f"step_{k:05d}", "states", "rve_0_0.xml.bz2"),
                      strain_per_step=rate, own_scene=True)
            at, before = path[k - 1][0], intact_bonds()
            print(f"step {k} ({100 * at:.1f} %): the checkpointed RVE's lateral stress "
                  f"{rve.converged_response()[0][0] / 1e3:.2f} kPa, the run's {ms_sxx(out, k) / 1e3:.2f}", flush=True)
            for axial in (STEP, STEP / 16):
                mine = scan(rve, axial, at, before)
                rows += mine
                roots = crossings(mine)
                print(f"  step from {100 * at:.1f} %, axial increment {axial:g}: lateral stress "
                      f"{min(r['sxx'] for r in mine) / 1e3:.0f} to {max(r['sxx'] for r in mine) / 1e3:.0f} kPa, "
                      f"bonds broken {min(r['bonds_broken'] for r in mine)} to {max(r['bonds_broken'] for r in mine)}"
                      f" of {before}; " + (f"crosses {P0 / 1e3:.0f} kPa between lateral increments "
                                           + ", ".join(f"{a:.2e} and {b:.2e}" for a, b in roots)
                                           if roots else "never crosses it"), flush=True)
    write_rows("bonded_scan.csv", rows)
    plot(rows, "bonded_scan.png")


if __name__ == "__main__":
    main()
