"""The one exchange between the FEM side (``coupling``) and the RVEs (``yade_rve``).

Numpy only: imported by both sides, imports neither YADE nor dolfinx.

Per Gauss point, identified by ``gp = (original cell index, quadrature point index)``:

* in:  ``dH``, the dim x dim displacement-gradient increment d(du)/dx of the whole
  load step, measured from the last converged state (full, non-symmetric; dim 2 for a disc
  packing, 3 for spheres: the RVE's own dimension, see ``yade_rve.homogenise.dimension``);
* out of ``evaluate``: ``stress`` in the Voigt order :data:`VOIGT_PAIRS` ([sxx, syy, sxy] in 2D,
  [sxx, syy, szz, syz, sxz, sxy] in 3D; Pa, Cauchy, tension positive), ``tangent`` = the symmetric
  D (3x3 or 6x6, Pa) with dstress = D @ dstrain, strains with engineering shears (2 de_ij),
  ``info`` = STEP_INFO_KEYS: DEM steps; ``dem_seconds``, the RVE's whole computation of the
  evaluation (deformation set-up, DEM steps, homogenisation; restoring excluded);
  ``stepping_seconds``, the part spent inside YADE's ``O.step()``; ``restore_seconds``;
  relaxation steps, unbalanced force ratio, error of the applied increment;
* ``state`` (before the first load step): ``stress`` and Eq. 5 ``tangent`` of the converged
  states as they are, no DEM step;
* ``continue`` (Newton iterations after the step's last ``evaluate``, where the coupling asks for it):
  ``dH`` is again the whole step's increment; each RVE runs the last part (``tail``, default TAIL) of
  that evaluation's path again, towards dH, without pausing (``yade_rve.rve.RVE.apply``, ``continued``):
  that part of the DEM steps of an evaluation, where a worker holds the branch point;
* ``commit``: every RVE makes its last trial its converged state and returns
  its micro state (MICRO_KEYS); ``revert`` drops the trials;
* ``checkpoint(dir)``: every converged state written as ``dir/rve_<cell>_<point>.xml.bz2``.

The persistent workers' protocol is :data:`REQUESTS` (names and fields), built with :func:`request`;
every answer is :func:`answer_ok` or :func:`answer_failed`.  Messages between processes are pickled
Python objects (dicts of numpy arrays) framed by an 8-byte little-endian length, on pipes (never sockets).
"""
import pickle
import struct

import numpy as np

TAIL = 0.25  # default part of an evaluation's DEM steps that a continued evaluation runs again (RVE.begin)
TRIALS = ("fork", "restore", "compact")  # how a persistent worker restarts its RVEs for each evaluation (worker)
STEP_INFO_KEYS = ("dem_steps", "dem_seconds", "stepping_seconds", "restore_seconds", "relax_steps", "unbalanced",
                  "increment_error")
MICRO_KEYS = ("void_ratio", "coordination", "fabric_xx", "fabric_yy", "fabric_zz", "fabric_yz", "fabric_xz",
              "fabric_xy", "anisotropy", "rotation", "unbalanced", "bonds")  # 2D: fabric_zz = fabric_yz = fabric_xz = 0;
# bonds: the intact cohesive bonds (0 without cohesion; yade_rve.homogenise.intact_bonds)
# Voigt order of stresses, strains and tangents, by dimension: (i, j) of each component.  Strains carry
# engineering shears (gamma_ij = 2 e_ij), so stress . strain is the work per volume.  3D is YADE's own order.
VOIGT_PAIRS = {2: ((0, 0), (1, 1), (0, 1)), 3: ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))}


REQUESTS = {  # name -> (fields, what the answer's result is)
    "load": (("rves", "strain_per_step", "relax_tol", "tangent", "tail"),
             "the sorted gps held; rves = {gp: .xml.bz2 path or scene string}, tangent 'eq5' | 'perturbation', "
             "tail: the part of an evaluation's DEM steps that continue requests run again (None: no continue "
             "requests will come)"),
    "state": ((), "{gp: (stress, tangent)} of the converged states (no DEM step)"),
    "evaluate": (("dH",), "{gp: (stress, tangent, info)} for dH = {gp: (dim, dim) increment}"),
    "continue": (("dH",), "{gp: (stress, tangent, info)}: each RVE's step evaluated again for the increment "
                          "dH = {gp: (dim, dim)} by the tail of the step's first evaluation (RVE.apply)"),
    "commit": ((), "{gp: micro state}: the last trials become the converged states"),
    "revert": ((), "None: the trials are dropped"),
    "save": (("paths",), "None: converged states written to paths = {gp: .xml.bz2 path}"),
    "export": (("gps",), "{gp: scene string} of the converged states, which the worker forgets (migration)"),
    "quit": ((), "None, then the worker exits"),
}


def batch_job_parameters():
    """The yade-batch job table's columns (``yade_rve/batch_job.py``) with their defaults, in the table's
    order: the states' paths, the increment dH and a continued job's first increment (3 x 3, zero padded),
    the DEM rate, relaxation, tail and mode."""
    return dict(state="", trial="", result="", **{f"dh{i}{j}": 0.0 for i in range(3) for j in range(3)},
                **{f"fh{i}{j}": 0.0 for i in range(3) for j in range(3)}, rate=1e-5, relax=None, tail=TAIL,
                mode="evaluate")


def dem_steps_for(dH, strain_per_step, least=2):
    """DEM steps of the deformation by the increment ``dH``: no strain component grows faster than
    ``strain_per_step`` per step, at least ``least`` (2 for an evaluation, which runs one more: YADE's lag,
    yade_rve.deformation; 1 for a continued evaluation's tail, whose lag step runs at the branch's rate)."""
    return int(_steps_for_strain(np.max(np.abs(dH)), strain_per_step, least))


def dem_steps_each(dH, strain_per_step, least=2):
    """:func:`dem_steps_for` of each increment of the stack ``dH`` (n, dim, dim), as an int array (n,): the
    same numbers, without a Python call per Gauss point (the coupling asks for all of them every evaluation)."""
    dH = np.asarray(dH, dtype=float)
    if dH.size == 0:
        return np.zeros(len(dH), dtype=int)
    return _steps_for_strain(np.abs(dH).reshape(len(dH), -1).max(axis=1), strain_per_step, least).astype(int)


def _steps_for_strain(size, strain_per_step, least):
    """DEM steps (float, scalar or array like ``size``) for a largest strain component ``size``."""
    return np.maximum(np.ceil(size / strain_per_step - 1e-9), least)


def request(cmd, **fields):
    """A request message ``cmd`` (one of REQUESTS) with exactly its fields."""
    if cmd not in REQUESTS:
        raise ValueError(f"unknown request {cmd!r}; known: {', '.join(REQUESTS)}")
    if set(fields) != set(REQUESTS[cmd][0]):
        raise ValueError(f"request {cmd!r} takes {REQUESTS[cmd][0]}, got {tuple(fields)}")
    return dict(cmd=cmd, **fields)


def answer_ok(result):
    return {"ok": True, "result": result}


def answer_failed(error):
    return {"ok": False, "error": error}


def state_file_name(gp, suffix=".xml.bz2"):
    """File name of a Gauss point's converged RVE state (``suffix``: YADE's format, .xml.bz2 the state format)."""
    return f"rve_{int(gp[0])}_{int(gp[1])}{suffix}"


def send(stream, obj):
    """Write one framed message to a binary stream and flush it."""
    payload = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    data = memoryview(struct.pack("<Q", len(payload)) + payload)
    while len(data):  # an unbuffered pipe may take less than all
        n = stream.write(data)
        data = data[n:]
    stream.flush()


class Timeout(RuntimeError):
    """No complete message arrived before the deadline."""


def receive(stream, deadline=None):
    """Read one framed message; raise EOFError if the peer closed the stream.

    With ``deadline`` (a ``time.monotonic()`` value) the stream must be unbuffered
    (``bufsize=0``) and :class:`Timeout` is raised when it passes.
    """
    head = _read_exact(stream, 8, deadline)
    (n,) = struct.unpack("<Q", head)
    if n > MAX_MESSAGE:
        raise ValueError(f"garbled message header (length {n})")
    return pickle.loads(_read_exact(stream, n, deadline))


MAX_MESSAGE = 1 << 34


def _read_exact(stream, n, deadline=None):
    import select
    import time
    buf = bytearray()
    while len(buf) < n:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([stream], [], [], left)[0]:
                raise Timeout("no answer before the deadline")
        chunk = stream.read(n - len(buf))
        if not chunk:
            raise EOFError("peer closed the exchange stream")
        buf += chunk
    return bytes(buf)
