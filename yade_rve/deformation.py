"""Deforming a periodic cell exactly by a displacement-gradient increment, and the DEM stepping it takes.

``_deform`` chooses the velocity gradient L so that (I + dt L)^ns = I + dH exactly (YADE's cell
integrates trsf <- (I + dt L) trsf), absorbs YADE's one-step lag of ``O.cell.velGrad`` and gives the
discs the cell's spin (the skew part of L) while the cell turns, so that a rigid rotation leaves the
stress objective; :func:`check_increment` fails loudly if a YADE build applies something else.
"""
import time

import numpy as np

from .exchange import dem_steps_for
from .yade_env import O, Matrix3, Vector3


INCREMENT_RTOL = 1e-9  # largest error of the applied increment, relative to max|dH| (measured: ~1e-13)


class IncrementError(RuntimeError):
    """YADE applied a deformation increment other than the one asked for (see RVE.apply)."""


def check_increment(error, dH, steps):
    """Raise IncrementError if ``error`` (max abs difference between the applied and the asked increment
    I + dH) exceeds INCREMENT_RTOL x max|dH| plus the round-off of ``steps`` products of near-unit matrices
    (1e-15 each; a lagging or missing step would be off by max|dH| / steps instead)."""
    size = float(np.max(np.abs(dH)))
    if not error <= INCREMENT_RTOL * size + 1e-15 * (steps + 1):
        raise IncrementError(
            f"YADE applied the cell deformation increment with an error of {error:.3g} (max|dH| = {size:.3g}, "
            f"allowed {INCREMENT_RTOL:g} relative): this YADE build does not integrate O.cell.velGrad as "
            "yade_rve.deformation._deform assumes (one-step lag, trsf <- (I + dt L) trsf), so its RVE results would "
            "be wrong")


def matrix_root(m, n, rtol=1e-17, max_terms=300):
    """Principal n-th root of a 3x3 matrix close to the identity, via log/exp series.

    Each series stops once its terms fall below ``rtol`` times its first term (the
    increment), below the round-off of the result: a handful of terms for load-step
    increments of order 1e-3.  (A bound relative to the identity instead would leave
    errors of 1e-13 in the increment per DEM step, which the DEM amplifies.)"""
    a = m - np.eye(3)
    size = np.abs(a).max()
    if size > 0.5:
        raise ValueError(f"deformation increment too large for one RVE step: max|dH| = {size:.3g}")
    log, p = np.zeros((3, 3)), np.eye(3)
    for k in range(1, max_terms + 1):
        p = p @ a
        term = ((-1) ** (k + 1) / k) * p
        log += term
        if np.abs(term).max() <= rtol * size:
            break
    x = log / n
    size = np.abs(x).max()
    out, p = np.eye(3), np.eye(3)
    for k in range(1, max_terms + 1):
        p = p @ x / k
        out += p
        if np.abs(p).max() <= rtol * size:
            break
    return out


_stepping = [0.0]  # seconds spent inside O.step() in this process


def _steps(n):
    """Run n DEM steps synchronously (O.step avoids O.run's ~40 ms wait overhead per call)."""
    t0 = time.perf_counter()
    for _ in range(n):
        O.step()
    _stepping[0] += time.perf_counter() - t0


def settle_cell_rate():
    """Consume a cell velocity gradient left pending in a loaded scene, so that its next DEM step runs at zero
    rate as :func:`_deform` assumes.  A scene saved right after its cell was servoed (e.g. by a
    PeriTriaxController removed in the same step, as the original authors' ``prepareRVE.py`` does) still
    applies the old rate at its first step: one DEM step at zero requested rate consumes it (for that
    packing a strain of 1.6e-7).  Returns the largest pending rate component (1/s; 0: nothing done)."""
    pending = max(abs(O.cell.velGrad[i, j]) for i in range(3) for j in range(3))
    if pending > 0:
        O.cell.velGrad = Matrix3.Zero
        _steps(1)
    return pending


def relax(tol, max_steps):
    """Step the scene at its current cell rate until YADE's unbalanced force ratio is below ``tol`` (checked
    every 100 steps, at most ``max_steps``); return the DEM steps run."""
    from .yade_env import utils
    n = 0
    while n < max_steps:
        _steps(100)
        n += 100
        if utils.unbalancedForce() < tol:
            break
    return n


def _add_spin(states, w):
    """Add the angular velocity w (rad/s, a 3-vector; in 2D only its z component is non-zero) to every
    particle (``states``: their State objects)."""
    if np.any(w):
        dw = Vector3(*map(float, w))
        for st in states:
            st.angVel = st.angVel + dw


def spin_of(lgrad):
    """The spin (rad/s, 3-vector) of a 3x3 velocity gradient: the axial vector of its skew part."""
    return 0.5 * np.array([lgrad[2, 1] - lgrad[1, 2], lgrad[0, 2] - lgrad[2, 0], lgrad[1, 0] - lgrad[0, 1]])


def _deform(dH, ns, states):
    """Deform the current scene by the gradient increment dH (dim x dim, 2 or 3) in ns DEM steps.

    (I + dt L)^ns == I + dH exactly; the cell integrates trsf <- (I + dt L) trsf.
    ``states``: the State of every particle of the scene (see RVE._body_states).  Returns
    (error of the applied increment, spin): the particles keep the cell's spin (rad/s, 3-vector)
    in their angular velocities until it is taken off with ``_add_spin(states, -spin)``,
    which must happen before any further DEM step (most trials are discarded first).
    (The same DEM steps as :func:`begin_stage` with ``hold`` 0, then :func:`finish_stage` on to dH.)
    """
    stage = begin_stage(dH, ns, 0, states)
    return finish_stage(stage, dH, states, None)


def tail_hold(ns, tail):
    """DEM steps of a stage of ``ns`` at its rate after which a continued evaluation branches off (its
    ``hold``): the last ``tail`` part of the stage (0 < tail <= 1; at least one step) is run again towards the
    new increment, so that the RVE never pauses on a continued path (a stopped RVE relaxes:
    benchmarks/relaxation.py)."""
    return max(0, ns - 1 - int(np.ceil(tail * ns - 1e-9)))


def begin_stage(dH, ns, hold, states):
    """Start deforming the current (paused) scene by dH in ns DEM steps and stop after its first ``hold``
    steps at the rate L, the cell still moving (its rate L pending, the particles carrying its spin).

    Returns the stage: a dict that :func:`finish_stage` completes, on to dH or to another increment."""
    f0 = Matrix3(O.cell.trsf)  # minieigen: numpy conversions of the cell's matrices cost 0.06 ms each
    dH = np.asarray(dH, dtype=float)
    dim = dH.shape[0]
    inc = np.eye(3)
    inc[:dim, :dim] += dH
    lgrad = (matrix_root(inc, ns) - np.eye(3)) / O.dt
    spin = spin_of(lgrad)
    hold = int(min(max(hold, 0), ns - 1))
    O.cell.velGrad = _m3(lgrad)
    _steps(1)                # this step still runs at the old (zero) rate: YADE's one-step lag
    _add_spin(states, spin)  # particles turn with the cell's rigid rotation: objectivity
    _steps(hold)
    # the inverse of the deformation run to the branch point, for the tails towards other increments (computed
    # here, in the process that holds the branch point, once for all its continued evaluations)
    branch_inverse = np.linalg.inv(np.linalg.matrix_power(np.eye(3) + O.dt * lgrad, hold + 1))
    return dict(dH=dH, ns=int(ns), hold=hold, lgrad=lgrad, spin=spin, f0=f0, branch_inverse=branch_inverse)


def finish_stage(stage, dH, states, strain_per_step):
    """Complete a stage of :func:`begin_stage` so that the cell has deformed by dH since it began: the rest of
    its steps if dH is the stage's own increment (then exactly the DEM steps of one uninterrupted stage),
    else a tail towards dH at most ``strain_per_step`` per step.  The tail's first step still runs at the
    stage's rate (the lag), so the RVE does not pause; its rate L_t is what takes the cell on to dH in as
    many steps as the DEM rate needs: (I + dt L_t)^n (I + dt L)^(hold + 1) = I + dH.  Ends paused.  Returns
    (error of the applied increment, the spin the particles carry)."""
    dH = np.asarray(dH, dtype=float)
    dim = dH.shape[0]
    inc = np.eye(3)
    inc[:dim, :dim] += dH
    spin = stage["spin"]
    if np.array_equal(dH, stage["dH"]):
        _steps(stage["ns"] - 1 - stage["hold"])
    else:
        rest = inc @ stage["branch_inverse"]
        n = dem_steps_for(rest - np.eye(3), strain_per_step, least=1)
        lgrad = (matrix_root(rest, n) - np.eye(3)) / O.dt
        O.cell.velGrad = _m3(lgrad)
        _steps(1)                # still at the stage's rate (the lag): no pause
        new_spin = spin_of(lgrad)
        _add_spin(states, new_spin - spin)
        spin = new_spin
        _steps(n - 1)
    O.cell.velGrad = Matrix3.Zero
    _steps(1)                # ... the last step at the rate; the next step runs at zero rate
    applied = O.cell.trsf * stage["f0"].inverse()  # I + the increment actually applied
    return max(abs(applied[i, j] - inc[i, j]) for i in range(3) for j in range(3)), spin


def _m3(a):
    return Matrix3(*[float(x) for x in np.asarray(a).ravel()])
