"""The Newton loop with Aitken relaxation and step cutting: procedure II's iteration, for any problem.

:class:`NewtonLoop` drives a *system* (the multiscale mechanics problem of :mod:`coupling.solver`, and
any later problem: 3D, u-p) through one load step.  The system provides:

* ``start(fraction)``: prescribe ``fraction`` of the step's increments, zero increment, converged material;
* ``predict(fraction) -> bool``: start from a predicted increment (True if its material was evaluated);
* ``residual() -> float``: assemble the residual of the current increment, its norm relative to the
  force scale;
* ``solve_correction() -> Vec``: the Newton correction for the current residual (raw, before relaxation);
* ``apply_correction(omega, fraction) -> float``: add omega x the correction; the correction's size
  relative to the load step's increment;
* ``evaluate() -> str | None``: the material at the new increment (a note for the progress line), or
  None when the iterate diverged (``diverged`` then says why): the iteration failed, not the material;
* ``converged(fraction)``, ``accept()``, ``revert()``; ``step_count``, the load steps done.
"""
import time
from dataclasses import dataclass

import numpy as np


class NonConvergence(RuntimeError):
    """A load step failed to converge even after the allowed step cuts."""


@dataclass
class NewtonOptions:
    """Tolerances: residual relative to the internal/reaction force scale, and the last displacement
    correction relative to the load step's displacement increment (a sub-step's increment / its fraction)."""
    rtol: float = 1e-3
    utol: float = 3e-2
    max_iter: int = 15
    max_cuts: int = 4
    acceleration: str = "aitken"  # "aitken" (Irons-Tuck relaxation of the corrections) or "none"
    predictor: bool = True  # start each step from the previous step's increment (one extra RVE evaluation)
    tangent_floor: float = 1e-3  # Jacobian regularisation, x the initial mean modulus (see set_material)


@dataclass
class StepReport:
    iterations: int
    residual: float
    correction: float
    fraction: float
    seconds: float
    cuts: int
    dem_work: float = float("nan")  # the step's DEM work in evaluations of every RVE (set by the system)


def aitken(omega, prev, raw):
    """Irons-Tuck (Aitken) factor for the raw correction ``raw`` (a PETSc Vec copy), from the previous one.

    The elastic (Eq. 5) tangent over-estimates the stiffness of a yielding RVE, so plain iterations converge
    linearly; the factor extrapolates that linear convergence.  Clipped to [0.2, 5] against noisy RVEs.
    Returns (omega, raw) for the next call."""
    if prev is None:
        return 1.0, raw
    diff = raw - prev
    dd = diff.dot(diff)
    omega = 1.0 if dd == 0 else float(np.clip(-omega * prev.dot(diff) / dd, 0.2, 5.0))
    return omega, raw


class NewtonLoop:
    """Newton iterations and step cutting for ``system`` (see the module doc) with NewtonOptions ``options``."""

    def __init__(self, system, options, log):
        self.system, self.options, self.log = system, options, log

    def solve(self, fraction):
        """Try one (sub)step of ``fraction`` of a full step; return (converged, iterations, last (res, corr))."""
        opt, sys_ = self.options, self.system
        sys_.start(fraction)
        prev, omega, last = None, 1.0, (np.inf, np.inf)
        evals = 1 if opt.predictor and sys_.predict(fraction) else 0
        res = sys_.residual()
        if evals:
            self.log(f"    predictor: residual {res:.2e}", flush=True)
        it = evals
        for it in range(evals + 1, opt.max_iter + 1):
            raw = sys_.solve_correction()
            if opt.acceleration == "aitken":
                omega, prev = aitken(omega, prev, raw)
            corr = sys_.apply_correction(omega, fraction)
            note = sys_.evaluate()
            if note is None:
                last = (np.inf, np.inf)
                self.log(f"    iteration {it}: {sys_.diverged}: the iteration failed", flush=True)
                break
            res = sys_.residual()
            last = (res, corr)
            self.log(f"    iteration {it}: residual {res:.2e}  correction {corr:.2e}  {note}", flush=True)
            if not (np.isfinite(res) and np.isfinite(corr)):
                break
            # the correction test is void at round-off residual (e.g. a linear material's first iteration)
            if res < opt.rtol and (corr < opt.utol or res < 1e-10):
                sys_.converged(fraction)
                return True, it, last
        return False, it, last

    def step(self, fraction=1.0, check=None):
        """Advance one load step of ``fraction`` x the prescribed increments (cut if needed).

        ``check(system, reached)``, if given, sees each converged (sub)step before it is accepted, with
        ``reached`` the fraction of the load step it ends at; it returns None to accept, or a smaller
        fraction at which the load step should end instead (e.g. a turning point), which is then
        solved again from the last accepted state.  Returns a StepReport; raises NonConvergence after
        ``max_cuts`` halvings (an unconverged step is never accepted)."""
        sys_, t0 = self.system, time.perf_counter()
        done, cuts, iters, last, redo = 0.0, 0, 0, None, 0
        target = frac = float(fraction)
        while done < target - 1e-12 * max(target, 1.0):
            frac = min(frac, target - done)
            ok, it, end = self.solve(frac)
            iters += it
            if not ok:
                sys_.revert()
                cuts += 1
                if cuts > self.options.max_cuts:
                    raise NonConvergence(
                        f"load step {sys_.step_count + 1} did not converge: {cuts - 1} cuts down to "
                        f"{frac:.4g} of a step, last residual {end[0]:.3e} (tolerance {self.options.rtol:g}), "
                        f"correction {end[1]:.3e} (tolerance {self.options.utol:g})")
                frac /= 2
                self.log(f"  step {sys_.step_count + 1}: no convergence in {it} iterations; cutting to {frac:.4g}")
                continue
            if check is not None and redo < 8:
                new = check(sys_, done + frac)
                if new is not None and new < done + frac - 1e-9:
                    sys_.revert()
                    redo += 1
                    target, frac = max(new, done + 1e-3 * fraction), max(new - done, 1e-3 * fraction)
                    self.log(f"  step {sys_.step_count + 1}: ending this step at {target:.4g} of it instead")
                    continue
            sys_.accept()
            done += frac
            last = end
        sys_.step_count += 1
        return StepReport(iters, last[0], last[1], target, time.perf_counter() - t0, cuts)
