"""One RVE: a converged YADE scene that can be deformed, committed or reverted.

The RVE object is the YADE half of the exchange (see :mod:`yade_rve.exchange`):
``apply(dH)`` deforms the last converged state by the displacement-gradient
increment ``dH`` (dim x dim: 2x2 for discs, 3x3 for spheres; d(du)/dx, full, rotation included, relative to the
converged configuration; :mod:`yade_rve.deformation`) and returns stress and
tangent; ``commit()`` makes that trial state the converged one and returns its
micro state; ``revert()`` discards it.  Sign convention: tension positive; units SI.
"""
import sys
import time

import numpy as np

from .yade_env import O, utils
from . import homogenise
from .deformation import (_add_spin, _deform, _stepping, begin_stage, check_increment, finish_stage, relax,
                          settle_cell_rate, tail_hold)
from .exchange import STEP_INFO_KEYS, TAIL, dem_steps_for
from .file_io import atomic_path
from .scene_strings import is_scene_string

TANGENTS = ("eq5", "perturbation")


class RVE:
    """A periodic packing (2D discs or 3D spheres, ``dim``) at one Gauss point, with its converged state in memory.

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
    ``compact=True`` (no scene of its own): the converged state and the trial are kept only as compressed scene
    strings (:func:`packed`), materialised in the process's active scene for each evaluation (the worker's
    ``--trials compact``: the least memory, a restore and a serialisation per evaluation).
    """

    def __init__(self, state, strain_per_step=1e-5, relax_tol=None, relax_max_steps=20000,
                 own_scene=False, tangent="eq5", perturbation=1e-4, snapshots=True, tail=TAIL, compact=False):
        self._scene, self._compact, self._trial_state = None, bool(compact), None
        if compact and own_scene:
            raise ValueError("a compact RVE has no scene of its own")
        if own_scene:  # a scene of its own in this process, so trials of several RVEs coexist
            self._scene = O.addScene()
            O.switchToScene(self._scene)
        if strain_per_step <= 0:
            raise ValueError(f"strain_per_step must be positive, got {strain_per_step}")
        if tangent not in TANGENTS:
            raise ValueError(f"tangent must be one of {TANGENTS}, got {tangent!r}")
        self._snapshots = bool(snapshots) or not own_scene
        self._states = None  # the discs' State objects of the scene, while it is not replaced
        self._spin = None    # cell spin (rad/s, 3-vector) still on the particles after the last deformation
        if compact:
            if not is_scene_string(state):
                from .scene_strings import scene_string
                state = scene_string(state)
            self._converged, self.dim = _compact_input(state, self._load_string)
        elif is_scene_string(state):
            if own_scene:
                self._load_string(state)
                if settle_cell_rate() and self._snapshots:
                    state = O.sceneToString()
        else:
            O.load(str(state))
            pending = settle_cell_rate()
            if pending:
                print(f"RVE {state}: its cell had a pending velocity gradient ({pending:.3g} /s), consumed by "
                      "one DEM step", file=sys.stderr, flush=True)
            state = O.sceneToString() if self._snapshots else None
        if not compact:  # without snapshots the scene itself is the converged state (see ``snapshots``)
            self.dim = homogenise.dimension()
            self._converged = state if self._snapshots else None
        self.strain_per_step = float(strain_per_step)
        self.relax_tol = relax_tol
        self.relax_max_steps = int(relax_max_steps)
        self.tangent, self.perturbation = tangent, float(perturbation)
        if not 0 < tail <= 1:
            raise ValueError(f"tail must be in (0, 1], got {tail}")
        self.tail = float(tail)
        self._has_trial = False  # the scene holds a trial that commit() may keep
        self._stage, self._at_branch = None, False  # a begun stage (begin); this process holds its branch point
        self._first_dH = None  # the increment of the last evaluation not continued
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
        self._states, self._spin = None, None

    def _stop_spin(self):
        """Take the cell's spin of the last deformation off the discs (see _deform); the scene is active."""
        if self._spin is not None:
            _add_spin(self._body_states(), -self._spin)
            self._spin = None

    def _body_states(self):
        """The State of every disc of the active scene (cached: fetching them costs ~1 ms per 400 discs)."""
        if self._states is None:
            self._states = [b.state for b in O.bodies]
        return self._states

    def apply(self, dH, steps=None, continued=False, first=None):
        """Deform the converged state by dH; return (stress, tangent, step info dict) in the Voigt order.

        ``dH`` is the dim x dim displacement-gradient increment (full); the cell's
        deformation gradient changes exactly by I + dH (checked on ``O.cell.trsf``).
        ``steps`` overrides the number of DEM steps (default: from strain_per_step).
        The trial stays in the scene (its own scene with ``own_scene``) until commit().
        ``continued``: a continued evaluation of the step (see :meth:`begin`): the path of the step's first
        increment ``first`` (default: that of the last evaluation not continued) to the branch point of its
        tail, then on to dH at the DEM rate.  Run from the converged state here; in a process that holds
        the branch point (:meth:`begin`, the fork worker), only the tail runs.
        """
        dH = self._checked(dH)
        t0 = time.perf_counter()
        if self._stage is not None and self._at_branch:  # this process holds the branch point: finish it
            self._activate()
            t1 = time.perf_counter()
            steps0, stepping0 = O.iter, _stepping[0]
            begun = self._stage["cost"] if not continued else (0.0, 0.0, 0.0)
        else:
            if continued:
                first = self._first_dH if first is None else self._checked(first)
                if first is None:
                    raise RuntimeError("a continued evaluation needs the step's first increment: call apply() first")
            self._restore()
            self._pristine = False
            t1 = time.perf_counter()
            steps0, stepping0 = O.iter, _stepping[0]
            begun = (0.0, 0.0, 0.0)
            if not continued:
                ns = int(steps) if steps else dem_steps_for(dH, self.strain_per_step)
                err, self._spin = _deform(dH, ns, self._body_states())
                check_increment(err, dH, ns)
                self._first_dH = dH
                return self._trial(err, t0, t1, steps0, stepping0, begun)
            self.begin(first, at_branch=False)
        self._at_branch = False
        err, self._spin = finish_stage(self._stage, dH, self._body_states(), self.strain_per_step)
        check_increment(err, dH, self._stage["ns"] + 2)
        return self._trial(err, t0, t1, steps0, stepping0, begun)

    def begin(self, dH, at_branch=True):
        """Start the evaluation of a step's first increment dH from the converged state and stop at the
        branch point of its tail (deformation.tail_hold: the stage's last ``tail`` part still to run), the cell
        moving: :meth:`apply` then finishes it (on to dH), or, for ``continued`` evaluations, runs the tail
        on to another increment.  The fork worker calls it in a process that it then forks for every
        evaluation of the step (``at_branch``)."""
        dH = self._checked(dH)
        if self.relax_tol is not None or self.tangent != "eq5":
            raise ValueError("continued evaluations need the Eq. 5 tangent and no relaxation")
        t0 = time.perf_counter()
        if at_branch:
            self._restore()
            self._pristine = False
        steps0, stepping0 = O.iter, _stepping[0]
        ns = dem_steps_for(dH, self.strain_per_step)
        self._stage = begin_stage(dH, ns, tail_hold(ns, self.tail), self._body_states())
        self._stage["cost"] = (float(O.iter - steps0), time.perf_counter() - t0, _stepping[0] - stepping0)
        self._first_dH, self._at_branch = dH, at_branch

    @property
    def at_branch(self):
        """True in a process that holds the branch point of a begun stage (see begin)."""
        return self._stage is not None and self._at_branch

    def _checked(self, dH):
        dH = np.asarray(dH, dtype=float)
        if dH.shape != (self.dim, self.dim):
            raise ValueError(f"a {self.dim}D RVE takes a {self.dim}x{self.dim} increment, got shape {dH.shape}")
        if not np.all(np.isfinite(dH)):
            raise ValueError(f"non-finite deformation increment {dH.tolist()}")
        return dH

    def _trial(self, err, t0, t1, steps0, stepping0, begun):
        """Finish an evaluation (relaxation, homogenisation, tangent); its (stress, tangent, info); ``begun``
        = (DEM steps, seconds, stepping seconds) of the part of it run before (begin)."""
        relax_steps = 0
        if self.relax_tol is not None:
            self._stop_spin()
            relax_steps = relax(self.relax_tol, self.relax_max_steps)
        stress, tangent = homogenise.stress_and_tangent(self.dim)
        if self.tangent == "perturbation":
            tangent = trial_tangent(self)
        info = dict(dem_steps=float(O.iter - steps0) + begun[0], dem_seconds=time.perf_counter() - t1 + begun[1],
                    stepping_seconds=_stepping[0] - stepping0 + begun[2], restore_seconds=t1 - t0,
                    relax_steps=float(relax_steps), unbalanced=float(utils.unbalancedForce()),
                    increment_error=err)
        assert set(info) == set(STEP_INFO_KEYS)
        self._has_trial, self._micro = True, None
        if self._compact:  # the next RVE's evaluation replaces the scene: keep the trial, settled, as a string
            self.settle()
            self._trial_state = packed(O.sceneToString())
        return stress, tangent, info

    def commit(self):
        """Make the last trial the converged state; return its micro state (dict of floats)."""
        if not self._has_trial:
            raise RuntimeError("commit() without a trial: call apply() first")
        micro = self.settle()
        if self._compact:
            self._converged, self._trial_state = self._trial_state, None
        else:
            self._converged = O.sceneToString() if self._snapshots else None
        self._has_trial, self._micro = False, None
        self._stage, self._at_branch, self._first_dH = None, False, None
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
        if self._compact and self._micro is not None:
            return self._micro  # settled when the trial was kept (the scene may hold another RVE now)
        self._activate()
        self._stop_spin()
        if self._micro is None:
            self._micro = homogenise.micro_state(self._body_states(), self.dim)
        return self._micro

    def revert(self):
        """Discard the trial; the next apply() starts from the converged state again."""
        self._has_trial, self._micro, self._trial_state = False, None, None
        self._stage, self._at_branch, self._first_dH = None, False, None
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
            self._load_string(unpacked(self._snapshot()) if self._compact else self._snapshot())
        self._pristine = self._scene is not None

    @property
    def converged_state(self):
        """The converged scene as a string (for shipping or checkpointing)."""
        if self._converged is not None:
            return unpacked(self._converged) if self._compact else self._converged
        self._restore()
        return O.sceneToString()

    def save(self, path):
        """Write the converged state to ``path`` (format from its suffix, e.g. .xml.bz2)."""
        self._restore()
        with atomic_path(path) as tmp:
            O.save(tmp)

    def converged_response(self):
        """Stress (Voigt, Pa) and Eq. 5 tangent (Pa) of the converged state, without a DEM step.

        (Eq. 5 whatever ``tangent`` says: a perturbation would step the converged state.)"""
        self._restore()
        return homogenise.stress_and_tangent(self.dim)


_compact_inputs = {}  # id of a scene string -> (that string, its packed form, its dimension)


def _compact_input(state, load):
    """(packed form, dimension) of the scene string ``state`` that compact RVEs start from; ``load`` puts a
    scene string into the active scene.  The same string (a worker's identical RVEs) is loaded and packed once,
    and its RVEs share the packed bytes until their first commit."""
    known = _compact_inputs.get(id(state))
    if known is not None and known[0] is state:
        return known[1], known[2]
    load(state)  # (a prepared or committed state has no cell rate pending: settle_cell_rate)
    out = (state, packed(state), homogenise.dimension())
    if len(_compact_inputs) < 64:  # (the few files a worker's RVEs come from)
        _compact_inputs[id(state)] = out
    return out[1], out[2]


def packed(state):
    """The scene string ``state`` compressed (zlib level 1: about half its size in 2D and 3D)."""
    import zlib
    return zlib.compress(state, 1)


def unpacked(state):
    """The scene string of a :func:`packed` one."""
    import zlib
    return zlib.decompress(state)


def trial_tangent(rve):
    """Forward-difference tangent at an RVE's trial state (``--tangent perturbation``); the trial is kept.

    One column per Voigt strain component (engineering shears): each applies ``rve.perturbation`` strain
    over as many DEM steps as the rate allows, against the same number of steps at zero deformation (so
    that the trial's own drift cancels)."""
    from .exchange import VOIGT_PAIRS
    rve._stop_spin()
    trial = O.sceneToString()
    eps = rve.perturbation
    ns = dem_steps_for(np.array([[eps]]), rve.strain_per_step)
    dim = rve.dim
    out = []
    for pair in [None, *VOIGT_PAIRS[dim]]:
        dh = np.zeros((dim, dim))
        if pair is not None:
            i, j = pair
            dh[i, j] = dh[j, i] = eps if i == j else eps / 2
        rve._load_string(trial)
        _deform(dh, ns, rve._body_states())  # its spin stays: the state is dropped
        out.append(homogenise.stress_and_tangent(dim)[0])
    rve._load_string(trial)
    return np.column_stack([(s - out[0]) / eps for s in out[1:]])
