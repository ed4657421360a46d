"""What per-Gauss-point reuse would do to the curve: simulated exactly on the acceptance case, five packings.

The lever (issue 20): in a step's continued evaluations, an RVE whose increment dH moved by less than ``tol``
(max |dH - dH of its last run|, relative to the step's RMS increment) since its last run is not run again; its
answer is that run's stress corrected by ``factor`` x its tangent times the strain moved,
s_run + factor D_run (dstrain - dstrain_run) (reuse_probe.py: the answers follow about half the Eq. 5
tangent's prediction), and its tangent is that run's.  At commit a kept RVE runs its tail on to the accepted
increment, so the converged state is the DEM's.

Simulated without touching the farms: every RVE still runs at every evaluation, but the Newton loop sees the
kept RVEs' predicted answers instead of their DEM ones, and each step commits the DEM answers of the accepted
iterate, which are what the kept RVEs' tails at commit would give (a continued evaluation from the branch
point to the accepted increment).  So the Newton path, the committed states and the curve are those of the
real lever; the DEM work it would save is counted on that path (tails not run, plus one at commit for each
RVE kept at the accepted iterate), not measured, and neither is its wall time.  ``tol`` 0 keeps nothing: the
default (its q/p printed against the default run kept with the tight runs).

Acceptance case (biaxial 4 x 8, 128 RVEs of 400 discs, 40 steps of 0.1 %, the defaults, 2 cores, no reference
/ micro output / checkpoints), seeds 1 to 5, each against its tight run kept in
results/continuation_ensemble_curves.csv.  Writes results/reuse_simulation.csv (per seed and variant) and
reuse_simulation_summary.csv (over the seeds, and paired with the default).

Usage: scripts/py benchmarks/reuse_simulation.py [--seeds 1 2 3 4 5]   (about 90 s per seed and variant)
       scripts/py benchmarks/reuse_simulation.py --one SEED TOL FACTOR OUT   (one run, in this process)
"""
import argparse
import json
import os
import subprocess

import numpy as np

from acceptance import CASE
from continuation_ensemble import as_response, mean_se, qp, signed
from reuse_probe import voigt_strain
from runner import PY, qp_error, read_rows, run_demo_here, write_rows

VARIANTS = {"default": (0.0, 0.0), "reuse 0.1, half tangent": (0.1, 0.5), "reuse 0.1, plain": (0.1, 0.0)}


def run_one(seed, tol, factor, out):
    """Run the acceptance case on packing ``seed`` with the simulated reuse; write the tail counts to
    ``out``/reuse.json."""
    import coupling.solver as solver
    evaluate, accept = solver.MultiscaleSolver.evaluate, solver.MultiscaleSolver.accept
    counts = dict(tails_run=0, tails_with_reuse=0, kept=0)
    st = {}

    def reusing_evaluate(self, continued=False):
        note = evaluate(self, continued)
        if note is None:
            return note
        n = self.q.n
        shapes = [np.shape(a) for a in self._trial]
        dH = self.q.gradient(self.du).reshape(n, -1).copy()
        stress, tangent = (np.array(a, dtype=float).reshape(n, -1).copy() for a in self._trial)
        st["dem"] = (stress.reshape(shapes[0]).copy(), tangent.reshape(shapes[1]).copy())
        if "(continued)" not in note:  # the step's first evaluation or a restart: every RVE ran
            st.update(dH=dH, stress=stress, tangent=tangent, ran=np.ones(n, dtype=bool),
                      scale=np.sqrt(np.mean(np.sum(dH ** 2, axis=1))))
            return note
        keep = np.max(np.abs(dH - st["dH"]), axis=1) < tol * st["scale"]
        counts["tails_run"] += n
        counts["tails_with_reuse"] += int((~keep).sum())
        counts["kept"] += int(keep.sum())
        size = stress.shape[1]
        moved = voigt_strain(dH) - voigt_strain(st["dH"])
        predicted = st["stress"] + factor * np.einsum("nij,nj->ni", st["tangent"].reshape(n, size, size), moved)
        used_s = np.where(keep[:, None], predicted, stress)
        used_t = np.where(keep[:, None], st["tangent"], tangent)
        for key, value in (("dH", dH), ("stress", stress), ("tangent", tangent)):
            st[key][~keep] = value[~keep]
        st["ran"] = ~keep
        used = (used_s.reshape(shapes[0]), used_t.reshape(shapes[1]))
        self.set_material(*used, self.q.gradient(self.du))
        self._trial = used
        return note + f" ({int(keep.sum())} kept)"

    def reusing_accept(self):
        counts["tails_with_reuse"] += int((~st["ran"]).sum())  # the RVEs kept at the accepted iterate: a tail
        self._last = st["dem"]  # what those tails give: the DEM answers at the accepted increment
        accept(self)

    solver.MultiscaleSolver.evaluate, solver.MultiscaleSolver.accept = reusing_evaluate, reusing_accept
    run_demo_here("biaxial", "--out", out, "--no-reference", "--no-micro", "--no-render", "--checkpoint-every", "0",
                  "--overwrite", "--seed", seed, *CASE)
    with open(os.path.join(out, "reuse.json"), "w") as f:
        json.dump(counts, f)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4, 5])
    ap.add_argument("--one", nargs=4)
    args = ap.parse_args()
    if args.one:
        seed, tol, factor, out = args.one
        return run_one(int(seed), float(tol), float(factor), out)
    import tempfile
    curves = read_rows("continuation_ensemble_curves.csv")
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for seed in args.seeds:
            tight = as_response([c for c in curves if c["seed"] == seed and c["variant"] == "tight"])
            e, a = qp(tight)
            peak = float(e[int(np.argmax(a))])
            for name, (tol, factor) in VARIANTS.items():
                out = os.path.join(work, f"{seed}_{name}".replace(" ", "_").replace(",", ""))
                p = subprocess.run([PY, os.path.abspath(__file__), "--one", str(seed), str(tol), str(factor), out],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                if p.returncode != 0:
                    raise SystemExit(f"seed {seed} {name} failed ({p.returncode}):\n{p.stdout[-3000:]}")
                resp = {k: np.array([r[k] for r in read_rows(os.path.join(out, "response.csv"))], dtype=float)
                        for k in ("axial_strain", "q", "p", "dem_work")}
                timing = json.load(open(os.path.join(out, "timing.json")))
                counts = json.load(open(os.path.join(out, "reuse.json")))
                saved = 1 - counts["tails_with_reuse"] / max(counts["tails_run"], 1)
                work_run = timing["dem_work_mean"]
                rows.append(dict(seed=seed, variant=name, tol=tol, factor=factor, evaluations=timing["iterations"],
                                 dem_work_run=work_run, tails_saved=saved,
                                 dem_work_with_reuse=1 + (work_run - 1) * (1 - saved),
                                 qp_rms_to_2pc=qp_error(resp, tight, 0.02), qp_rms_to_4pc=qp_error(resp, tight, 0.04),
                                 signed_to_peak=signed(resp, tight, 0.0, peak), wall_seconds=timing["wall_seconds"]))
                print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in rows[-1].items()}, flush=True)
                if tol == 0.0:  # keeps nothing: the default's curve kept with the tight runs, to the last digit
                    kept = as_response([c for c in curves if c["seed"] == seed and c["variant"] == "default"])
                    print(f"seed {seed}: q/p {np.max(np.abs(qp(resp)[1] - qp(kept)[1])):.3g} from the kept default run",
                          flush=True)
            write_rows("reuse_simulation.csv", rows)
    write_rows("reuse_simulation_summary.csv", summary(rows))


def summary(rows):
    """Per variant: mean and standard error over the seeds, and paired with the default."""
    out = []
    by = {(r["seed"], r["variant"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    for v in VARIANTS:
        row = dict(variant=v, seeds=len(seeds))
        for k in ("qp_rms_to_2pc", "qp_rms_to_4pc", "signed_to_peak", "tails_saved", "dem_work_with_reuse",
                  "evaluations"):
            x = np.array([by[(s, v)][k] for s in seeds])
            (m, se), (pm, pse) = mean_se(x), mean_se(x - np.array([by[(s, "default")][k] for s in seeds]))
            row.update({k: m, f"{k}_se": se, f"{k}_paired": pm, f"{k}_paired_se": pse})
        out.append(row)
        print({k: (round(val, 5) if isinstance(val, float) else val) for k, val in row.items()}, flush=True)
    return out


if __name__ == "__main__":
    main()
