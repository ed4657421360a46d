"""The correction tolerance: cost and outcome of --utol on the stability study's biaxial case.

The Newton loop stops when the residual is below --rtol of the force scale *and* the last correction below
--utol of the load step's increment.  This runs the stability study's biaxial case (1 x 2 Q1, 100-disc
dense RVEs, rtol 1e-2, steps of 0.25 % to 10 % axial strain, Eq. 5 + Aitken + cuts) for several utol,
and records evaluations per step, cuts and the q/p reached.

Usage: scripts/py benchmarks/correction.py     Writes benchmarks/results/correction.csv.
"""
import os
import tempfile

import numpy as np

from runner import run_demo, write_rows

UTOLS = [1e-2, 3e-2, 1e-1, 1e9]  # 1e9: the residual alone


def main():
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for utol in UTOLS:
            code, r, timing, _ = run_demo("biaxial", os.path.join(work, f"u{utol:g}"),
                                          ["--mesh", 1, 2, "--particles", 100, "--rtol", 1e-2, "--utol", utol,
                                           "--strain-per-step", 2.5e-3, "--steps", 40], check=False)
            steps = len(r["step"]) - 1 if r is not None else 0
            rows.append(dict(utol=utol, exit_code=code, steps_done=steps,
                             evaluations_per_step=float(r["iterations"][1:].sum() / max(steps, 1)) if steps else np.nan,
                             cuts=float(r["cuts"].sum()) if steps else np.nan,
                             qp_at_end=float((r["q"] / r["p"])[-1]) if steps else np.nan,
                             wall_seconds=timing.get("wall_seconds", np.nan)))
            print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in rows[-1].items()),
                  flush=True)
    write_rows("correction.csv", rows)


if __name__ == "__main__":
    main()
