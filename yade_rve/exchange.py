"""The one exchange between the FEM side (``coupling``) and the RVEs (``yade_rve``).

Numpy only: imported by both sides, imports neither YADE nor dolfinx.

Per Gauss point, identified by ``gp = (original cell index, quadrature point index)``:

* in:  ``dH``, the 2x2 displacement-gradient increment d(du)/dx of the whole
  load step, measured from the last converged state (full, non-symmetric);
* out of ``evaluate``: ``stress`` = [sxx, syy, sxy] (Pa, Cauchy, tension positive),
  ``tangent`` = 3x3 symmetric D with dstress = D @ [dexx, deyy, 2 dexy] (Pa),
  ``info`` = STEP_INFO_KEYS: DEM steps; ``dem_seconds``, the RVE's whole computation of the
  evaluation (deformation set-up, DEM steps, homogenisation; restoring excluded);
  ``stepping_seconds``, the part spent inside YADE's ``O.step()``; ``restore_seconds``;
  relaxation steps, unbalanced force ratio, error of the applied increment;
* ``state`` (before the first load step): ``stress`` and Eq. 5 ``tangent`` of the converged
  states as they are, no DEM step;
* ``commit``: every RVE makes its last trial its converged state and returns
  its micro state (MICRO_KEYS); ``revert`` drops the trials;
* ``checkpoint(dir)``: every converged state written as ``dir/rve_<cell>_<point>.xml.bz2``.

Messages between processes are pickled Python objects (dicts of numpy arrays)
framed by an 8-byte little-endian length, on pipes (never sockets).
"""
import pickle
import struct

TRIALS = ("fork", "restore")  # how a persistent worker restarts its RVEs for each evaluation (see worker)
STEP_INFO_KEYS = ("dem_steps", "dem_seconds", "stepping_seconds", "restore_seconds", "relax_steps", "unbalanced",
                  "increment_error")
MICRO_KEYS = ("void_ratio", "coordination", "fabric_xx", "fabric_yy", "fabric_xy", "anisotropy",
              "rotation", "unbalanced")


def state_file_name(gp):
    """File name of a Gauss point's converged RVE state."""
    return f"rve_{int(gp[0])}_{int(gp[1])}.xml.bz2"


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


def injected_fault(gp, where="worker"):
    """Test hook: the fault to inject for Gauss point ``gp`` now, or None.

    ``FEMXDEM_FAULT="KIND CELL POINT [N] [always]"`` with KIND one of kill, segv, exit,
    hang, garble, nan, from the N-th evaluation of that point on (default 1; counted in this
    process, or across processes in the file ``FEMXDEM_FAULT_COUNTER``); without ``always`` it fires once, consuming the file named by ``FEMXDEM_FAULT_ONCE``
    (which must exist).  Unset in normal runs.
    """
    import os
    spec = os.environ.get("FEMXDEM_FAULT")
    if not spec:
        return None
    kind, cell, point, *mode = spec.split()
    if (int(cell), int(point)) != (int(gp[0]), int(gp[1])):
        return None
    nth = int(mode[0]) if mode and mode[0].isdigit() else 1
    counter = os.environ.get("FEMXDEM_FAULT_COUNTER")  # counts across processes (restarts, batch jobs)
    if counter:
        seen = int(open(counter).read() or 0) + 1 if os.path.exists(counter) else 1
        with open(counter, "w") as f:
            f.write(str(seen))
    else:
        seen = _seen[gp] = _seen.get(gp, 0) + 1
    if seen < nth:
        return None
    if "always" not in mode:
        marker = os.environ.get("FEMXDEM_FAULT_ONCE", "")
        try:
            os.remove(marker)
        except OSError:
            return None
    return kind


_seen = {}


def fire_fault(kind):
    """Carry out an injected fault in this process (see :func:`injected_fault`)."""
    import os
    import signal
    import time
    if kind == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    elif kind == "segv":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif kind == "exit":
        os._exit(3)
    elif kind == "hang":
        time.sleep(1e6)
