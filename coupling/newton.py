"""The Newton loop with Aitken relaxation and step cutting: procedure II's iteration, for any problem.

:class:`NewtonLoop` drives a *system* (the multiscale mechanics problem of :mod:`coupling.solver`, and
any later problem: 3D, u-p) through one load step.  The system provides:

* ``start(fraction)``: prescribe ``fraction`` of the step's increments, zero increment, converged material;
* ``predict(fraction) -> bool``: start from a predicted increment (True if its material was evaluated);
* ``residual() -> float``: assemble the residual of the current increment, its norm relative to the
  force scale;
* ``solve_correction() -> Vec``: the Newton correction for the current residual (raw, before relaxation), or
  a tuple of Vecs, one per field of a coupled problem (relaxed together by one Aitken factor, :func:`aitken`);
* ``correction_size(omega, fraction) -> float``: the size omega x the current correction would have once
  added, relative to the load step's increment (nothing changed);
* ``apply_correction(omega, fraction) -> float``: add omega x the correction; its ``correction_size``;
* ``evaluate(continued=False) -> str | None``: the material at the new increment (a note for the progress
  line), or None when the iterate diverged (``diverged`` then says why): the iteration failed, not the
  material; ``continued``: the RVEs go on from their last trials instead of the converged states;
* ``converged(fraction)``, ``accept()``, ``revert()``; ``step_count``, the load steps done;
* optionally ``steady(fraction) -> bool`` (this (sub)step's prescribed increments continue the last converged
  one's: parallel, in its sense) and an attribute ``relaxation_prev`` (the first Aitken factor of the last
  converged (sub)step, kept by the loop): with ``carry_relaxation`` the first correction of a steady step is
  relaxed by it (:meth:`NewtonLoop.first_relaxation`);
* optionally ``before_cut()``: called once when a load step is about to be cut for the first time, the system
  back at the last converged load step (the run checkpoints it there, so that a failure after an accepted
  sub-step can still be resumed).
"""
import time
from dataclasses import dataclass

import numpy as np


class NonConvergence(RuntimeError):
    """A load step failed to converge even after the allowed step cuts; ``done`` is the fraction of it that
    was accepted before (sub-steps), 0 when the system is still at the last converged load step."""

    def __init__(self, message, done=0.0):
        super().__init__(message)
        self.done = done


@dataclass
class NewtonOptions:
    """Tolerances: residual relative to the internal/reaction force scale, and the pending displacement
    correction (the one that would follow the iterate) relative to the load step's displacement increment
    (a sub-step's increment / its fraction)."""
    rtol: float = 1e-3
    utol: float = 3e-2
    max_iter: int = 15
    max_cuts: int = 4
    acceleration: str = "aitken"  # "aitken" (Irons-Tuck relaxation of the corrections) or "none"
    predictor: bool = True  # start each step from the previous step's increment (one extra RVE evaluation)
    tangent_floor: float = 1e-3  # Jacobian regularisation, x the initial mean modulus (see set_material)
    continuation: str = "on"  # "on" or "N": the iterations after a step's first (N) evaluations re-run the tail
    # of that evaluation towards the corrected increment instead of restarting the RVEs from their converged
    # states; "off": restart (see continue_after; measured in benchmarks/acceptance.py)
    floor_factor: float = 3.0  # accept a stalled residual up to this x rtol (its noise floor); 0: never
    # a continued evaluation restarts the RVEs instead when the increment has moved by more than this (relative to
    # it) from the one its branch point lies on: the continued path would be mostly the first iterate's
    branch_distance: float = 0.25
    # the predictor's share of the change between the last two converged increments added to the last one (0: the
    # last one alone); only where the last two steps were driven alike (coupling.solver.predictor_weights)
    extrapolation: float = 0.0
    # the first correction of a steadily driven step is relaxed by the first Aitken factor of the step before,
    # clipped to [1, carry_relaxation] (0: off, every step's first correction unrelaxed; see first_relaxation)
    carry_relaxation: float = 0.0
    # each Gauss point's tangent scaled by the secant of its RVE's last two answers in the (sub)step, relative to
    # the tangent that predicted it, clipped to [secant_floor, 1] (0: off, the RVEs' tangents as they are;
    # coupling.voigt.secant_scale): a tangent that knows where an RVE softens (bonds breaking)
    secant_floor: float = 0.0


def continue_after(continuation):
    """The evaluations of a (sub)step from the converged states after which its iterations are continued
    evaluations (yade_rve.rve.RVE.apply: the last quarter of the last evaluation's DEM path run again towards
    the corrected increment), for the option ``continuation``: "off" (never: None), "on" (after the first, 1)
    or a count "N"."""
    if continuation in (None, "off"):
        return None
    if continuation == "on":
        return 1
    try:
        n = int(continuation)
    except (TypeError, ValueError):
        n = 0
    if n < 1 or str(n) != str(continuation).strip():
        raise ValueError(f"continuation must be 'off', 'on' or a count of evaluations >= 1, got {continuation!r}")
    return n


def at_floor(residuals, correction, options):
    """True when the iterate with residuals ``residuals`` (of the evaluated iterates, last = current) has
    reached the residual's floor: the RVEs' stress noise, against which further iterations only grind.

    Reached when the displacement has converged (the pending ``correction`` below utol), the last iteration
    stalled (it reduced the residual by less than 20 %, and did not raise it: a rise is a failing iteration,
    never a floor) and the residual is below ``floor_factor`` x rtol (above that a stalled residual is a
    failure, not noise)."""
    if options.floor_factor <= 0 or len(residuals) < 2 or correction >= options.utol:
        return False
    res, before = residuals[-1], residuals[-2]
    return res < options.floor_factor * options.rtol and 0.8 * before < res <= before


AITKEN_CLIP = (0.2, 5.0)  # the range of the Aitken factor (coupling.newton.aitken)


def judged_relaxation(omega):
    """The factor by which the pending raw correction is judged against utol (per field where ``omega`` is a
    tuple): the next Aitken factor where it exceeds 1, else 1.

    The raw correction is the tangent's own estimate of the error left.  A factor above 1 (a yielding RVE's
    Eq. 5 tangent, too stiff) says the raw correction under-estimates it by that much.  A factor below 1 comes
    from corrections that opposed each other (an oscillation, or the RVEs' noise, which lowers the factor step
    by step towards its clip): there the relaxed step damps the oscillation, it does not shrink the error, so
    the raw correction is judged (judged by the relaxed share, a raw correction of 5 x utol passed at the
    clip, and one of nearly 5 x just above it)."""
    if isinstance(omega, tuple):
        return tuple(judged_relaxation(o) for o in omega)
    return max(float(omega), 1.0)


@dataclass
class StepReport:
    """A load step's account: RVE evaluations, the largest residual of its accepted (sub)steps, the last one's
    pending correction, the fraction of a step it was, seconds, cuts."""
    iterations: int
    residual: float
    correction: float
    fraction: float
    seconds: float
    cuts: int
    dem_work: float = float("nan")  # the step's DEM work in evaluations of every RVE (set by the system)
    floor: float = float("nan")  # the residual floor a (sub)step stopped at (at_floor), NaN if none did


def _aitken_factor(omega, prev, raw):
    """Irons-Tuck factor of one field's raw correction ``raw`` after ``prev`` (PETSc Vecs), from ``omega``."""
    diff = raw - prev
    dd = diff.dot(diff)
    return 1.0 if dd == 0 else float(np.clip(-omega * prev.dot(diff) / dd, *AITKEN_CLIP))


def aitken(omega, prev, raw):
    """Irons-Tuck (Aitken) factor for the raw correction ``raw`` (a PETSc Vec copy, or a tuple of them, one per
    field of a coupled problem), from the previous one.

    The elastic (Eq. 5) tangent over-estimates the stiffness of a yielding RVE, so plain iterations converge
    linearly; the factor extrapolates that linear convergence.  Clipped to [0.2, 5] against noisy RVEs.  A
    coupled problem's fields (u-p: displacement and pore pressure) get one factor, from the dot products over
    all of them, so that the relaxed correction keeps the coupled Newton direction (relaxing each field by its
    own factor breaks the undrained constraint between them: the undrained quick default then needed five
    times the evaluations, benchmarks/README.md).  Returns (omega, raw) for the next call (omega a tuple of
    equal factors where raw is a tuple); the first call (``prev`` None) keeps ``omega``, the (sub)step's first
    relaxation (1 unless carried: NewtonLoop.first_relaxation)."""
    if isinstance(raw, tuple):
        first = _first(omega)
        if prev is None:
            return (first,) * len(raw), raw
        diffs = [r - p for p, r in zip(prev, raw)]
        num = sum(p.dot(d) for p, d in zip(prev, diffs))
        den = sum(d.dot(d) for d in diffs)
        return (1.0 if den == 0 else float(np.clip(-first * num / den, *AITKEN_CLIP)),) * len(raw), raw
    if prev is None:
        return omega, raw
    return _aitken_factor(omega, prev, raw), raw


def _first(omega):
    """The mechanics' factor of ``omega`` (a tuple's first field)."""
    return float(omega[0]) if isinstance(omega, tuple) else float(omega)


class NewtonLoop:
    """Newton iterations and step cutting for ``system`` (see the module doc) with NewtonOptions ``options``."""

    def __init__(self, system, options, log):
        self.system, self.options, self.log = system, options, log

    def first_relaxation(self, fraction):
        """The relaxation of the (sub)step's first correction: 1, or with ``options.carry_relaxation`` c > 0 and
        Aitken relaxation, where the system says that this (sub)step continues the last one's loading
        (``steady``), the first Aitken factor of the last converged (sub)step (``relaxation_prev``) clipped to
        [1, c].  The Eq. 5 tangent of a yielding RVE is too stiff by a factor that changes little from one
        step to the next; Aitken measures it only from a step's second correction on."""
        opt, sys_ = self.options, self.system
        if opt.carry_relaxation <= 0 or opt.acceleration != "aitken":
            return 1.0
        steady = getattr(sys_, "steady", None)
        if steady is None or not steady(fraction):
            return 1.0
        return float(np.clip(getattr(sys_, "relaxation_prev", 1.0), 1.0, max(opt.carry_relaxation, 1.0)))

    def _carry(self, first_update):
        """Keep the (sub)step's first Aitken factor for the next one's first correction (None: it had none;
        the last one kept stays)."""
        if first_update is not None and hasattr(self.system, "relaxation_prev"):
            self.system.relaxation_prev = float(first_update)

    def solve(self, fraction):
        """Try one (sub)step of ``fraction`` of a full step; return (converged, evaluations, last (residual,
        correction), floor).

        An evaluated iterate is accepted when its residual is below rtol and the correction that would follow
        it is below utol (the remaining error estimated before, not after, one more RVE evaluation), or when
        its residual has reached its floor (:func:`at_floor`; ``floor`` is then that residual, else NaN).
        With ``continuation`` "on" (or "N") the iterations after the first (N) evaluations continue the RVEs'
        trials (:func:`continue_after`)."""
        opt, sys_ = self.options, self.system
        after = continue_after(opt.continuation)
        sys_.start(fraction)
        prev, omega, first_update = None, self.first_relaxation(fraction), None
        evals = 1 if opt.predictor and sys_.predict(fraction) else 0
        res = sys_.residual()
        residuals = [res] if evals else []
        if evals:
            self.log(f"    predictor: residual {res:.2e}", flush=True)
        last = (res, np.inf)
        while True:
            raw = sys_.solve_correction()
            if opt.acceleration == "aitken":
                new_omega, new_prev = aitken(omega, prev, raw)
            else:
                new_omega, new_prev = ((1.0,) * len(raw) if isinstance(raw, tuple) else 1.0), raw
            if prev is not None and first_update is None:
                first_update = _first(new_omega)
            if evals:
                pending = sys_.correction_size(judged_relaxation(new_omega), fraction)
                last = (res, pending)
                if res < 1e-10 or (res < opt.rtol and pending < opt.utol):
                    sys_.converged(fraction)
                    self._carry(first_update)
                    return True, evals, last, float("nan")
                if at_floor(residuals, pending, opt):
                    self.log(f"    residual floor {res:.2e} reached (correction {pending:.2e})", flush=True)
                    sys_.converged(fraction)
                    self._carry(first_update)
                    return True, evals, last, res
            if evals >= opt.max_iter:
                return False, evals, last, float("nan")
            omega, prev = new_omega, new_prev
            corr = sys_.apply_correction(omega, fraction)
            continued = after is not None and evals >= after
            evals += 1
            note = sys_.evaluate(continued=continued)
            if note is None:
                self.log(f"    iteration {evals}: {sys_.diverged}: the iteration failed", flush=True)
                return False, evals, (np.inf, np.inf), float("nan")
            res = sys_.residual()
            residuals.append(res)
            last = (res, corr)
            self.log(f"    iteration {evals}: residual {res:.2e}  correction {corr:.2e}  {note}", flush=True)
            if not (np.isfinite(res) and np.isfinite(corr)):
                return False, evals, last, float("nan")

    def step(self, fraction=1.0, check=None):
        """Advance one load step of ``fraction`` x the prescribed increments (cut if needed).

        ``check(system, reached)``, if given, sees each converged (sub)step before it is accepted, with
        ``reached`` the fraction of the load step it ends at; it returns None to accept, or a smaller
        fraction at which the load step should end instead (e.g. a turning point), which is then
        solved again from the last accepted state.  Returns a StepReport; raises NonConvergence after
        ``max_cuts`` halvings (an unconverged step is never accepted)."""
        sys_, t0 = self.system, time.perf_counter()
        done, cuts, iters, last, redo, floors, largest = 0.0, 0, 0, None, 0, [], 0.0
        target = frac = float(fraction)
        while done < target - 1e-12 * max(target, 1.0):
            frac = min(frac, target - done)
            ok, it, end, floor = self.solve(frac)
            iters += it
            if not ok:
                sys_.revert()
                self._carry(1.0)  # the (sub)step failed: its retry starts unrelaxed
                if cuts == 0 and done == 0 and self.options.max_cuts > 0 and hasattr(sys_, "before_cut"):
                    sys_.before_cut()
                cuts += 1
                if cuts > self.options.max_cuts:
                    raise NonConvergence(
                        f"load step {sys_.step_count + 1} did not converge: {cuts - 1} cuts down to "
                        f"{frac:.4g} of a step, last residual {end[0]:.3e} (tolerance {self.options.rtol:g}), "
                        f"correction {end[1]:.3e} (tolerance {self.options.utol:g})", done=done)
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
            floors.append(floor)
            largest = max(largest, end[0])
        sys_.step_count += 1
        floor = float(np.nanmax(floors)) if np.isfinite(floors).any() else float("nan")
        return StepReport(iters, largest, last[1], target, time.perf_counter() - t0, cuts, floor=floor)
