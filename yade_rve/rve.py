"""One RVE: a converged YADE scene that can be deformed, committed or reverted.

The RVE object is the YADE half of the exchange (see :mod:`yade_rve.exchange`):
``apply(dH)`` deforms the last converged state by the displacement-gradient
increment ``dH`` (2x2, d(du)/dx, full, rotation included, relative to the
converged configuration) and returns stress and tangent; ``commit()`` makes
that trial state the converged one and returns its micro state; ``revert()``
discards it.  Sign convention: tension positive; units SI.
"""
import math
import os
import time

import numpy as np

from .yade_env import O, Matrix3, Vector3, utils
from . import homogenise
from .exchange import STEP_INFO_KEYS
from .files import atomic_path, fast_copy_path


TANGENTS = ("eq5", "perturbation")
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
            "yade_rve.rve._deform assumes (one-step lag, trsf <- (I + dt L) trsf), so its RVE results would "
            "be wrong")


def matrix_root(m, n, rtol=1e-17, max_terms=300):
    """Principal n-th root of a 3x3 matrix close to the identity, via log/exp series.

    Each series stops once its terms fall below ``rtol`` times its first term (the
    increment), below the round-off of the result: a handful of terms for load-step
    increments of order 1e-3.  (A bound relative to the identity instead would leave
    errors of 1e-13 in the increment per DEM step, which the DEM amplifies.)"""
    a = m - np.eye(3)
    size = np.max(np.abs(a))
    if size > 0.5:
        raise ValueError(f"deformation increment too large for one RVE step: max|dH| = {size:.3g}")
    log, p = np.zeros((3, 3)), np.eye(3)
    for k in range(1, max_terms + 1):
        p = p @ a
        term = ((-1) ** (k + 1) / k) * p
        log += term
        if np.max(np.abs(term)) <= rtol * size:
            break
    x = log / n
    size = np.max(np.abs(x))
    out, p = np.eye(3), np.eye(3)
    for k in range(1, max_terms + 1):
        p = p @ x / k
        out += p
        if np.max(np.abs(p)) <= rtol * size:
            break
    return out


def dem_steps_for(dH, strain_per_step):
    """Number of DEM steps so that no strain component grows faster than strain_per_step per step."""
    return max(int(math.ceil(np.max(np.abs(dH)) / strain_per_step - 1e-9)), 2)


_stepping = [0.0]  # seconds spent inside O.step() in this process


def _steps(n):
    """Run n DEM steps synchronously (O.step avoids O.run's ~40 ms wait overhead per call)."""
    t0 = time.perf_counter()
    for _ in range(n):
        O.step()
    _stepping[0] += time.perf_counter() - t0


def _add_spin(states, w):
    """Add the angular velocity w (rad/s, about z) to every disc (``states``: their State objects)."""
    if w != 0.0:
        dw = Vector3(0, 0, w)
        for st in states:
            st.angVel = st.angVel + dw


def _deform(dH, ns, states):
    """Deform the current scene by the gradient increment dH (2x2) in ns DEM steps.

    (I + dt L)^ns == I + dH exactly; the cell integrates trsf <- (I + dt L) trsf.
    ``states``: the State of every disc of the scene (see RVE._body_states).  Returns
    (error of the applied increment, spin): the discs keep the cell's spin (rad/s)
    in their angular velocities until it is taken off with ``_add_spin(states, -spin)``,
    which must happen before any further DEM step (most trials are discarded first).
    """
    f0 = Matrix3(O.cell.trsf)  # minieigen: numpy conversions of the cell's matrices cost 0.06 ms each
    inc = np.eye(3)
    inc[:2, :2] += dH
    lgrad = (matrix_root(inc, ns) - np.eye(3)) / O.dt
    spin = 0.5 * (lgrad[1, 0] - lgrad[0, 1])  # rad/s about z
    O.cell.velGrad = _m3(lgrad)
    _steps(1)                # this step still runs at the old (zero) rate: YADE's one-step lag
    _add_spin(states, spin)  # discs turn with the cell's rigid rotation: objectivity
    _steps(ns - 1)
    O.cell.velGrad = Matrix3.Zero
    _steps(1)                # ... the ns-th step of lgrad; the next step runs at zero rate
    applied = O.cell.trsf * f0.inverse()  # I + the increment actually applied
    return max(abs(applied[i, j] - inc[i, j]) for i in range(3) for j in range(3)), spin


def is_scene_string(state):
    """True for a scene string (``O.sceneToString()``), False for a file path."""
    return isinstance(state, (bytes, bytearray)) or (
        isinstance(state, str) and not state.endswith((".bz2", ".gz", ".xml")))


_scratch = []
FAST_COPY_MAGIC = b"femxdem-scene-1"


def _fast_copy_header(path):
    """First line of a valid fast copy of ``path``: tied to this YADE build and to the file's SHA-256."""
    import hashlib
    from yade import config
    with open(path, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    return b" ".join([FAST_COPY_MAGIC, config.version.encode(), str(config.highPrecisionBits).encode(),
                      digest.encode()]) + b"\n"


def _load_scene_string(path):
    active = O.thisScene
    if not _scratch:
        _scratch.append(O.addScene())
    O.switchToScene(_scratch[0])
    O.load(str(path))
    s = O.sceneToString()
    O.switchToScene(active)
    return s


def scene_string(path):
    """The scene of a YADE file as a string (bytes), read in a scratch scene (the active one is untouched).

    An .xml.bz2 file takes about 0.2 s for 400 discs; if its fast copy (:func:`write_fast_copy`) is
    valid for this file and this YADE, the same bytes are read from it in about 1 ms instead."""
    fast = fast_copy_path(path)
    if fast and os.path.exists(fast):
        with open(fast, "rb") as f:
            head, data = f.readline(), f.read()
        if head == _fast_copy_header(path):
            return data
    return _load_scene_string(path)


def write_fast_copy(path):
    """Write the fast-loading copy of the .xml.bz2 scene ``path``: the scene string YADE reads from it.

    Used for prepared RVEs, which every worker reads at start-up; checkpoints stay .xml.bz2 only."""
    with atomic_path(fast_copy_path(path)) as tmp:
        with open(tmp, "wb") as f:
            f.write(_fast_copy_header(path) + _load_scene_string(path))


def _m3(a):
    return Matrix3(*[float(x) for x in np.asarray(a).ravel()])


class RVE:
    """A periodic 2D disc packing at one Gauss point, with its converged state in memory.

    Parameters: ``state`` is a scene string (``O.sceneToString()``) or a path to a
    YADE file (.xml.bz2 or .yade.gz); ``strain_per_step`` is the largest strain
    increment per DEM step (default 1e-5, the original authors' rate);
    ``relax_tol``, if set, relaxes the cell at fixed shape after the increment until
    YADE's unbalanced force ratio is below it (at most ``relax_max_steps``).
    ``tangent``: "eq5" (the homogenised contact stiffness, Eq. 5; free) or
    "perturbation" (finite differences at the trial state with strain
    ``perturbation``; four more DEM runs per evaluation).
    ``snapshots=False`` (own scene only) keeps no copy of the converged state:
    commit() then costs nothing, and apply() may only be called while the scene
    is still the converged state -- the persistent worker guarantees that by
    running every evaluation in a fork of itself (:mod:`yade_rve.worker`).
    """

    def __init__(self, state, strain_per_step=1e-5, relax_tol=None, relax_max_steps=20000,
                 own_scene=False, tangent="eq5", perturbation=1e-4, snapshots=True):
        self._scene = None
        if own_scene:  # a scene of its own in this process, so trials of several RVEs coexist
            self._scene = O.addScene()
            O.switchToScene(self._scene)
        if strain_per_step <= 0:
            raise ValueError(f"strain_per_step must be positive, got {strain_per_step}")
        if tangent not in TANGENTS:
            raise ValueError(f"tangent must be one of {TANGENTS}, got {tangent!r}")
        self._snapshots = bool(snapshots) or not own_scene
        self._states = None  # the discs' State objects of the scene, while it is not replaced
        self._spin = 0.0     # cell spin (rad/s) still on the discs after the last deformation
        if is_scene_string(state):
            if own_scene:
                self._load_string(state)
        else:
            O.load(str(state))
            state = O.sceneToString() if self._snapshots else None
        # without snapshots the scene itself is the converged state (see ``snapshots``)
        self._converged = state if self._snapshots else None
        self.strain_per_step = float(strain_per_step)
        self.relax_tol = relax_tol
        self.relax_max_steps = int(relax_max_steps)
        self.tangent, self.perturbation = tangent, float(perturbation)
        self._has_trial = False  # the scene holds a trial that commit() may keep
        self._micro = None       # the trial's micro state, once computed
        # own scene holding the converged state, unstepped: apply() needs no restore
        self._pristine = own_scene
        if own_scene:  # fetched once here, so that forked trials inherit them
            self._body_states()

    # -- the exchange -----------------------------------------------------
    def _activate(self):
        if self._scene is not None:
            O.switchToScene(self._scene)

    def _load_string(self, state):
        """Replace the active scene by the scene string ``state`` (its bodies are new objects)."""
        O.stringToScene(state)
        self._states, self._spin = None, 0.0

    def _stop_spin(self):
        """Take the cell's spin of the last deformation off the discs (see _deform); the scene is active."""
        if self._spin:
            _add_spin(self._body_states(), -self._spin)
            self._spin = 0.0

    def _body_states(self):
        """The State of every disc of the active scene (cached: fetching them costs ~1 ms per 400 discs)."""
        if self._states is None:
            self._states = [b.state for b in O.bodies]
        return self._states

    def apply(self, dH, steps=None):
        """Deform the converged state by dH; return (stress[3], tangent[3x3], step info dict).

        ``dH`` is the 2x2 displacement-gradient increment (full); the cell's
        deformation gradient changes exactly by I + dH (checked on ``O.cell.trsf``).
        ``steps`` overrides the number of DEM steps (default: from strain_per_step).
        The trial stays in the scene (its own scene with ``own_scene``) until commit().
        """
        dH = np.asarray(dH, dtype=float).reshape(2, 2)
        if not np.all(np.isfinite(dH)):
            raise ValueError(f"non-finite deformation increment {dH.tolist()}")
        t0 = time.perf_counter()
        self._restore()
        self._pristine = False
        t1 = time.perf_counter()
        steps0, stepping0 = O.iter, _stepping[0]
        ns = int(steps) if steps else dem_steps_for(dH, self.strain_per_step)
        err, self._spin = _deform(dH, ns, self._body_states())
        check_increment(err, dH, ns)
        relax_steps = 0
        if self.relax_tol is not None:
            self._stop_spin()
            relax_steps = self._relax()
        stress, tangent = homogenise.stress_and_tangent()
        if self.tangent == "perturbation":
            tangent = self._trial_tangent()
        info = dict(dem_steps=float(O.iter - steps0), dem_seconds=time.perf_counter() - t1,
                    stepping_seconds=_stepping[0] - stepping0, restore_seconds=t1 - t0,
                    relax_steps=float(relax_steps), unbalanced=float(utils.unbalancedForce()),
                    increment_error=err)
        assert set(info) == set(STEP_INFO_KEYS)
        self._has_trial, self._micro = True, None
        return stress, tangent, info

    def _trial_tangent(self):
        """Forward-difference tangent (3x3) at the trial state; the trial is kept.

        Columns [exx, eyy, gamma = 2 exy]: each applies ``perturbation`` strain over
        as many DEM steps as the rate allows, against the same number of steps at
        zero deformation (so that the trial's own drift cancels).
        """
        self._stop_spin()
        trial = O.sceneToString()
        eps = self.perturbation
        ns = dem_steps_for(np.array([[eps]]), self.strain_per_step)
        out = []
        for dh in (np.zeros((2, 2)), np.array([[eps, 0], [0, 0]]), np.array([[0, 0], [0, eps]]),
                   np.array([[0, eps / 2], [eps / 2, 0]])):
            self._load_string(trial)
            _deform(dh, ns, self._body_states())  # its spin stays: the state is dropped
            out.append(homogenise.stress_and_tangent()[0])
        self._load_string(trial)
        return np.column_stack([(s - out[0]) / eps for s in out[1:]])

    def _relax(self):
        n = 0
        while n < self.relax_max_steps:
            _steps(100)
            n += 100
            if utils.unbalancedForce() < self.relax_tol:
                break
        return n

    def commit(self):
        """Make the last trial the converged state; return its micro state (dict of floats)."""
        if not self._has_trial:
            raise RuntimeError("commit() without a trial: call apply() first")
        micro = self.settle()
        self._converged = O.sceneToString() if self._snapshots else None
        self._has_trial, self._micro = False, None
        # in its own scene, the committed trial is the converged state: the next apply() continues it in
        # memory instead of restoring it (a restored copy differs from it at round-off, ~1e-14)
        self._pristine = self._scene is not None
        return micro

    def settle(self):
        """Ready the last trial for commit(): take the cell's spin off its discs and compute its micro state
        (dict of floats, see :func:`homogenise.micro_state`), once; return the micro state.

        The persistent worker calls it while the coupling decides whether the trial is kept."""
        if not self._has_trial:
            raise RuntimeError("no trial: call apply() first")
        self._activate()
        self._stop_spin()
        if self._micro is None:
            self._micro = homogenise.micro_state(self._body_states())
        return self._micro

    def revert(self):
        """Discard the trial; the next apply() starts from the converged state again."""
        self._has_trial, self._micro = False, None
        self._pristine = False

    # -- state ------------------------------------------------------------
    def _snapshot(self):
        if self._converged is None:
            raise RuntimeError("this RVE keeps no copy of its converged state (snapshots=False) and its scene "
                               "has been stepped since: evaluate in a fork of the process instead")
        return self._converged

    def _restore(self):
        """Put the converged state into the (active) scene unless it is already there."""
        self._activate()
        if not self._pristine:
            self._load_string(self._snapshot())
        self._pristine = self._scene is not None

    @property
    def converged_state(self):
        """The converged scene as a string (for shipping or checkpointing)."""
        if self._converged is not None:
            return self._converged
        self._restore()
        return O.sceneToString()

    def save(self, path):
        """Write the converged state to ``path`` (format from its suffix, e.g. .xml.bz2)."""
        self._restore()
        with atomic_path(path) as tmp:
            O.save(tmp)

    def current_stress(self):
        """Stress [sxx, syy, sxy] (Pa) of the converged state."""
        return self.converged_response()[0]

    def converged_response(self):
        """Stress [sxx, syy, sxy] (Pa) and Eq. 5 tangent (3x3, Pa) of the converged state, without a DEM step.

        (Eq. 5 whatever ``tangent`` says: a perturbation would step the converged state.)"""
        self._restore()
        return homogenise.stress_and_tangent()

    def perturbation_tangent(self, eps=1e-5):
        """Finite-difference tangent (3x3) from the converged state: columns for [exx, eyy, 2exy].

        Each column applies a small strain increment (eps in exx, eyy, or a
        symmetric shear with gamma = eps) and differences the stress against
        the same increment's negative (central differences).  Trial is discarded.
        """
        cols = []
        for dh in (np.array([[eps, 0], [0, 0]]), np.array([[0, 0], [0, eps]]),
                   np.array([[0, eps / 2], [eps / 2, 0]])):
            sp = self.apply(dh)[0]
            sm = self.apply(-dh)[0]
            cols.append((sp - sm) / (2 * eps))
        self.revert()
        return np.column_stack(cols)
