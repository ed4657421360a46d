"""Would per-Gauss-point reuse save DEM work?  A probe of issue 20's lever, on the acceptance case.

The lever: in a step's continued evaluations, an RVE whose increment dH moved by less than a tolerance since
its last run keeps that run's answer (and, if the iterate is accepted, runs its tail once at commit).  Before
building it, this measures how far each RVE's increment moves between a step's evaluations in a real run:
biaxial 4 x 8, 128 RVEs of 400 discs, 40 steps of 0.1 % (the acceptance benchmark's case), the defaults
(continued evaluations), no reference / micro output / checkpoints.  The solver's evaluations are recorded
in-process by an observer (coupling.api.Observer; the demo runs unchanged); the reuse decision is then
replayed on the recorded increments.

For each tolerance tol (relative to the step's RMS increment, sqrt(mean |dH|^2) of its first evaluation; a
move is max |dH - dH_last run| over the components): the tails the continued evaluations would run with
reuse (those not kept, plus one at commit for a kept RVE whose last run was not the accepted iterate's),
against those they ran.  It replays the recorded Newton path, which reuse would itself change a little: an
estimate of the saving, not a measurement of the method.

It also records every answer's stress and tangent, and compares each RVE's answer with its answer at the
evaluation before, as it was (plain reuse), corrected by that answer's tangent (a linearised reuse), and
corrected by the fraction of it that fits the answers best (how stiff the Eq. 5 tangent is against them).

Usage: scripts/py benchmarks/reuse_probe.py   (about 2 min; writes results/reuse_probe.csv,
       results/reuse_probe_moves.csv: quantiles of the moves per evaluation of a step, and
       results/reuse_probe_linear.csv: the two reuses' errors by move)
"""
import os
import tempfile

import numpy as np

from acceptance import CASE
from coupling.api import Observer
from runner import ROOT, write_rows

TOLERANCES = (1e-3, 3e-3, 1e-2, 3e-2, 1e-1, 3e-1)


class Recorder(Observer):
    """Each accepted step's evaluations, as a run's observer: ``steps`` (per step, the (n_gp, dim*dim)
    increments its evaluations ran, the first one not continued) and ``answers`` (per step, the evaluations'
    (stress (n_gp, size), tangent (n_gp, size * size)) and the step's converged stress before it; Voigt, Pa)."""

    def __init__(self):
        self.steps, self.answers, self.current, self.replies, self.before = [], [], [], [], None

    def evaluation(self, solver, increments, stress, tangent, info, continued):
        if self.before is None:
            self.before = np.array(solver.stress_conv, dtype=float).reshape(solver.q.n, -1)
        if not continued:
            self.current.clear()  # a restart or a new attempt: the path begins again
            self.replies.clear()
        n = len(increments)
        self.current.append(np.array(increments, dtype=float).reshape(n, -1))
        self.replies.append((np.array(stress, dtype=float).reshape(n, -1), np.array(tangent, dtype=float).reshape(n, -1)))

    def step(self, row, report, solver):
        self.steps.append(list(self.current))
        self.answers.append((list(self.replies), self.before))
        self.current, self.replies, self.before = [], [], None


def recorded_steps(out):
    """Run the demo's biaxial case in this process with a Recorder watching; return the Recorder."""
    import runpy
    from coupling.comparisons.biaxial import run_biaxial_with_reference
    demo = runpy.run_path(os.path.join(ROOT, "demos", "biaxial.py"))
    args = demo["arguments"](["--out", out, "--no-reference", "--no-micro", "--checkpoint-every", "0",
                              *map(str, CASE)])
    recorder = Recorder()
    run_biaxial_with_reference(args, "reuse probe", observers=[recorder])
    return recorder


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


MOVE_BINS = (0.0, 0.01, 0.03, 0.1, 0.3, np.inf)


def voigt_strain(dH):
    """(n, size) engineering strains of (n, dim*dim) row-major increments, in the RVEs' Voigt order."""
    from yade_rve.exchange import VOIGT_PAIRS
    dim = int(round(np.sqrt(dH.shape[1])))
    h = dH.reshape(-1, dim, dim)
    return np.stack([h[:, i, j] if i == j else h[:, i, j] + h[:, j, i] for i, j in VOIGT_PAIRS[dim]], axis=1)


def linear_prediction_rows(steps, answers):
    """Rows per bin of an RVE's move between two successive evaluations of a step (relative to the step's RMS
    increment): how far its second answer is from its first (plain reuse's error), from the first corrected by
    its tangent, D (dstrain_2 - dstrain_1) (a linearised reuse's error), and from the first corrected by
    a D (dstrain_2 - dstrain_1), with a the bin's least-squares factor (how much of the Eq. 5 tangent's
    prediction the answers follow); as the RMS of |dstress| over the bin relative to the RVE's mean pressure,
    and the correlation of each Voigt component's change with its prediction."""
    from coupling.voigt import p_q
    moves, changes, predicted = [], [], []
    for calls, (replies, before) in zip(steps, answers):
        if len(calls) < 2:
            continue
        size = before.shape[1]
        dim = int(round(np.sqrt(calls[0].shape[1])))
        scale = np.sqrt(np.mean(np.sum(calls[0] ** 2, axis=1)))
        pressure = np.abs(p_q(before, dim)[0])[:, None]
        for k in range(1, len(calls)):
            (s0, d0), (s1, _) = replies[k - 1], replies[k]
            moves.append(np.max(np.abs(calls[k] - calls[k - 1]), axis=1) / scale)
            de = voigt_strain(calls[k]) - voigt_strain(calls[k - 1])
            changes.append((s1 - s0) / pressure)
            predicted.append(np.einsum("nij,nj->ni", d0.reshape(-1, size, size), de) / pressure)
    move, change, pred = np.concatenate(moves), np.concatenate(changes), np.concatenate(predicted)
    rms = lambda x: float(np.sqrt(np.mean(np.sum(x ** 2, axis=1))))  # noqa: E731
    rows = []
    for lo, hi in zip(MOVE_BINS[:-1], MOVE_BINS[1:]):
        m = (move >= lo) & (move < hi)
        if not m.any():
            continue
        c, d = change[m], pred[m]
        factor = float(np.sum(c * d) / np.sum(d * d))
        rows.append(dict(move_from=lo, move_to=hi, samples=int(m.sum()), share=float(m.mean()),
                         reuse_error_of_p=rms(c), linearised_error_of_p=rms(c - d), tangent_factor=factor,
                         scaled_error_of_p=rms(c - factor * d),
                         **{f"correlation_{i}": float(np.corrcoef(c[:, i], d[:, i])[0, 1]) for i in range(c.shape[1])}))
    return rows


def main():
    with tempfile.TemporaryDirectory() as tmp:
        recorder = recorded_steps(os.path.join(tmp, "run"))
    steps, answers = recorder.steps, recorder.answers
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
    linear = linear_prediction_rows(steps, answers)
    for r in linear:
        print(f"move {r['move_from']:g} to {r['move_to']:g} ({100 * r['share']:.0f} % of the answers): reuse "
              f"{100 * r['reuse_error_of_p']:.3g} % of p, linearised {100 * r['linearised_error_of_p']:.3g} %, "
              f"with {r['tangent_factor']:.2f} x the tangent {100 * r['scaled_error_of_p']:.3g} %")
    write_rows("reuse_probe_linear.csv", linear)


if __name__ == "__main__":
    main()
