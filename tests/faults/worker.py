"""The persistent YADE worker with faults injected into its evaluations (see tests.faults)."""
import os
import sys

TESTS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

import faults
from yade_rve import worker

real = worker.evaluate_one


def evaluate_one(rve, gp, dH, out, continued=False):
    print(f"evaluating {gp[0]} {gp[1]}", file=sys.stderr, flush=True)  # before the fault: names the culprit
    fault = faults.injected(gp)
    if fault == "garble":
        out.write(b"\x01" * 64)
        out.flush()
    faults.fire(fault)
    result = real(rve, gp, dH, out, continued=continued)
    if fault == "nan":
        result = (result[0] * float("nan"),) + result[1:]
    return result


if __name__ == "__main__":
    worker.evaluate_one = evaluate_one
    trials = sys.argv[sys.argv.index("--trials") + 1] if "--trials" in sys.argv else "fork"
    sys.exit(worker.serve(trials))
