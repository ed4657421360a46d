"""How much memory a fork trial copies: coupling.farms.trial_memory's COPY_SHARE, measured.

A worker with continued evaluations (the default) holds, while an evaluation runs, the converged RVEs (the
holder), a fork that ran every RVE to its step's branch point and a fork of that which runs the rest (the
trial).  Each fork's DEM steps copy the pages they write.  This builds that chain on a worker's share of the
paper scale (16, 128 and 512 RVEs of the paper's 400 discs; 256 at the paper scale on 2 cores; a biaxial
step of 0.1 % at the demos' DEM rate, 3e-5) and
reads each process's memory (/proc/PID/smaps_rollup): the holder's private memory before it forks, the
shares of it that the branch point and the trial copy (their private dirty pages), and the chain's total
(the three processes' proportional set sizes) against the holder.  The share grows with the RVEs, as the
part of the process that is not RVEs (Python, YADE) weighs less.  One process and its forks, about a
minute, about 2 GB.  ``--dim 3``: the same for the 3D paper RVE (1000 spheres; 16, 64 and 128 of them, a
triaxial step of 0.1 %), appended as rows of dim 3.  Writes benchmarks/results/trial_memory.csv (the rows of the
other dimension kept).

Usage: scripts/py benchmarks/trial_memory.py [--dim 3] [RVES ...]
"""
import argparse
import os

import numpy as np

from runner import write_rows

# a load step's increment (lateral extension, axial compression): biaxial (2D), triaxial (3D)
STEPS = {2: np.array([[3e-4, 0.0], [0.0, -1e-3]]), 3: np.diag([1.5e-4, 1.5e-4, -1e-3])}
PARTICLES = {2: 400, 3: 1000}  # the paper RVEs: discs (demos/biaxial.py --paper), spheres (demos/triaxial.py)
COUNTS = {2: (16, 128, 512), 3: (16, 64, 128)}


def chain(rves, step):
    """(private MB of the holder before it forks, the copies (private dirty MB) of the branch-point fork and
    of the trial fork, the three processes' proportional set size (MB) summed), measured while all three
    live, as in a worker's evaluation."""
    from coupling.farms.trial_memory import rollup_mb
    holder = os.getpid()
    before = rollup_mb(holder, "Private_Clean", "Private_Dirty")
    r, w = os.pipe()
    branch = os.fork()
    if branch == 0:  # the branch point: every RVE three quarters along the step
        os.close(r)
        for rve in rves:
            rve.begin(step)
        trial = os.fork()
        if trial == 0:  # the trial: the rest of the step
            for rve in rves:
                rve.apply(step)
            me, parent = os.getpid(), os.getppid()
            sizes = [rollup_mb(parent, "Private_Dirty"), rollup_mb(me, "Private_Dirty"),
                     sum(rollup_mb(p, "Pss") for p in (holder, parent, me))]
            os.write(w, " ".join(map(str, sizes)).encode())
            os._exit(0)
        os.waitpid(trial, 0)
        os._exit(0)
    os.close(w)
    with os.fdopen(r) as f:
        sizes = [float(x) for x in f.read().split()]
    os.waitpid(branch, 0)
    return [before] + sizes


def main():
    from coupling.rve_files import prepared_rve
    from yade_rve.rve import RVE
    from yade_rve.scene_strings import scene_string
    from runner import RESULTS, read_rows
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2, help="2: 400-disc RVEs; 3: 1000-sphere RVEs")
    ap.add_argument("rves", type=int, nargs="*", help="RVE counts (default: %s in 2D, %s in 3D)"
                    % (COUNTS[2], COUNTS[3]))
    args = ap.parse_args()
    dim = args.dim
    step = STEPS[dim]
    state = scene_string(prepared_rve(PARTICLES[dim], 1e5, 1, dim=dim))
    rows, rves = [], []
    for n in args.rves or COUNTS[dim]:
        rves += [RVE(state, strain_per_step=3e-5, own_scene=True, snapshots=False) for _ in range(n - len(rves))]
        for rve in rves:  # stepped once and committed, as a worker's RVEs are after the first load step
            rve.apply(step)
            rve.commit()
        holder, branch, trial, pss = chain(rves, step)
        rows.append(dict(dim=dim, particles=PARTICLES[dim], rves=n, holder_mb=holder, branch_copy_mb=branch,
                         trial_copy_mb=trial, chain_pss_mb=pss, branch_share=branch / holder,
                         trial_share=trial / holder, chain_over_holder=pss / holder))
        print(f"{dim}D, {n} RVEs of {PARTICLES[dim]}: holder {holder:.0f} MB private; copies: branch point "
              f"{branch:.0f} MB ({branch / holder:.2f} of it), trial {trial:.0f} MB ({trial / holder:.2f}); the three "
              f"processes {pss:.0f} MB ({pss / holder:.2f} x the holder)", flush=True)
    # the other dimension's rows are kept (rows written before the dim column are 2D)
    path = os.path.join(RESULTS, "trial_memory.csv")
    kept = [dict(r, rves=int(r["rves"]), dim=int(r.get("dim") or 2), particles=int(r.get("particles") or 400))
            for r in (read_rows("trial_memory.csv") if os.path.exists(path) else [])]
    write_rows("trial_memory.csv", [r for r in kept if r["dim"] != dim] + rows)


if __name__ == "__main__":
    main()
