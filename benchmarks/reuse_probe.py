"""Would per-Gauss-point reuse save DEM work?  A probe of issue 20's lever, on the acceptance case.

The lever: in a step's continued evaluations, an RVE whose increment dH moved by less than a tolerance since
its last run keeps that run's answer (and, if the iterate is accepted, runs its tail once at commit).  Before
building it, this measures how far each RVE's increment moves between a step's evaluations in a real run:
biaxial 4 x 8, 128 RVEs of 400 discs, 40 steps of 0.1 % (the acceptance benchmark's case), the defaults
(continued evaluations), no reference / micro output / checkpoints.  The solver's evaluations are recorded
in-process (the demo runs unchanged); the reuse decision is then replayed on the recorded increments.

For each tolerance tol (relative to the step's RMS increment, sqrt(mean |dH|^2) of its first evaluation; a
move is max |dH - dH_last run| over the components): the tails the continued evaluations would run with
reuse (those not kept, plus one at commit for a kept RVE whose last run was not the accepted iterate's),
against those they ran.  It replays the recorded Newton path, which reuse would itself change a little: an
estimate of the saving, not a measurement of the method.

Usage: scripts/py benchmarks/reuse_probe.py   (about 2 min; writes results/reuse_probe.csv and
       results/reuse_probe_moves.csv: quantiles of the moves per evaluation of a step)
"""
import os
import runpy
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from acceptance import CASE  # noqa: E402
from runner import ROOT, write_rows  # noqa: E402

TOLERANCES = (1e-3, 3e-3, 1e-2, 3e-2, 1e-1, 3e-1)


def recorded_steps(out):
    """Run the demo in this process, recording each accepted step's evaluations: a list (per step) of the
    (n_gp, dim*dim) increments its evaluations ran, the first one not continued."""
    import coupling.solver as solver
    steps, current = [], []
    evaluate, accept = solver.MultiscaleSolver.evaluate, solver.MultiscaleSolver.accept

    def recording_evaluate(self, continued=False):
        note = evaluate(self, continued)
        if note is not None:
            if "(continued)" not in note:
                current.clear()  # a restart or a new attempt: the path begins again
            current.append(self.q.gradient(self.du).reshape(self.q.n, -1).copy())
        return note

    def recording_accept(self):
        steps.append(list(current))
        current.clear()
        accept(self)

    solver.MultiscaleSolver.evaluate, solver.MultiscaleSolver.accept = recording_evaluate, recording_accept
    sys.argv = [os.path.join(ROOT, "demos", "biaxial.py"), "--out", out, "--no-reference", "--no-micro",
                "--checkpoint-every", "0", *map(str, CASE)]
    try:
        runpy.run_path(sys.argv[0], run_name="__main__")
    except SystemExit as e:
        if e.code not in (None, 0):
            raise
    finally:
        solver.MultiscaleSolver.evaluate, solver.MultiscaleSolver.accept = evaluate, accept
    return steps


def replayed_tails(steps, tol):
    """(tails with reuse at ``tol``, tails as run) over the continued evaluations of ``steps``."""
    reused, ran = 0, 0
    for calls in steps:
        if len(calls) < 2:
            continue
        scale = np.sqrt(np.mean(np.sum(calls[0] ** 2, axis=1)))
        last, last_run = calls[0].copy(), np.zeros(len(calls[0]), dtype=int)
        for i, dH in enumerate(calls[1:], 1):
            moved = np.max(np.abs(dH - last), axis=1) > tol * scale
            reused += int(moved.sum())
            last[moved], last_run[moved] = dH[moved], i
        reused += int((last_run != len(calls) - 1).sum())  # kept RVEs finish their tails at commit
        ran += (len(calls) - 1) * len(calls[0])
    return reused, ran


def move_quantiles(steps):
    """Rows: for the k-th evaluation of a step (k >= 2), quantiles of each RVE's move from the previous one,
    relative to the step's RMS increment."""
    moves = {}
    for calls in steps:
        scale = np.sqrt(np.mean(np.sum(calls[0] ** 2, axis=1)))
        for k in range(1, len(calls)):
            moves.setdefault(min(k + 1, 5), []).append(np.max(np.abs(calls[k] - calls[k - 1]), axis=1) / scale)
    rows = []
    for k in sorted(moves):
        m = np.concatenate(moves[k])
        rows.append(dict(evaluation=f"{k}" if k < 5 else "5+", samples=len(m),
                         **{f"q{int(100 * q)}": float(np.quantile(m, q)) for q in (0.1, 0.25, 0.5, 0.75, 0.9)}))
    return rows


def main():
    with tempfile.TemporaryDirectory() as tmp:
        steps = recorded_steps(os.path.join(tmp, "run"))
    rows = []
    for tol in TOLERANCES:
        reused, ran = replayed_tails(steps, tol)
        rows.append(dict(tolerance=tol, tails_with_reuse=reused, tails_run=ran, saved=1 - reused / ran))
        print(f"tol {tol:g}: {reused} of {ran} tails ({100 * (1 - reused / ran):.1f} % saved)")
    write_rows("reuse_probe.csv", rows)
    quantiles = move_quantiles(steps)
    for r in quantiles:
        print(f"evaluation {r['evaluation']}: median move {r['q50']:.3g} of the step's RMS increment "
              f"(10 % of the RVEs under {r['q10']:.3g})")
    write_rows("reuse_probe_moves.csv", quantiles)


if __name__ == "__main__":
    main()
