"""The one exchange between the FEM side (``coupling``) and the RVEs (``yade_rve``).

Numpy only: imported by both sides, imports neither YADE nor dolfinx.

Per Gauss point, identified by ``gp = (original cell index, quadrature point index)``:

* in:  ``dH``, the 2x2 displacement-gradient increment d(du)/dx of the whole
  load step, measured from the last converged state (full, non-symmetric);
* out of ``evaluate``: ``stress`` = [sxx, syy, sxy] (Pa, Cauchy, tension positive),
  ``tangent`` = 3x3 symmetric D with dstress = D @ [dexx, deyy, 2 dexy] (Pa),
  ``info`` = STEP_INFO_KEYS (DEM steps, seconds, unbalanced force ratio, ...);
* ``commit``: every RVE makes its last trial its converged state and returns
  its micro state (MICRO_KEYS); ``revert`` drops the trials;
* ``checkpoint(dir)``: every converged state written as ``dir/rve_<cell>_<point>.xml.bz2``.

Messages between processes are pickled Python objects (dicts of numpy arrays)
framed by an 8-byte little-endian length, on pipes (never sockets).
"""
import pickle
import struct

STEP_INFO_KEYS = ("dem_steps", "dem_seconds", "restore_seconds", "relax_steps", "unbalanced", "increment_error")
MICRO_KEYS = ("void_ratio", "coordination", "fabric_xx", "fabric_yy", "fabric_xy", "anisotropy",
              "rotation", "sliding", "unbalanced")


def state_file_name(gp):
    """File name of a Gauss point's converged RVE state."""
    return f"rve_{int(gp[0])}_{int(gp[1])}.xml.bz2"


def send(stream, obj):
    """Write one framed message to a binary stream and flush it."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<Q", len(data)))
    stream.write(data)
    stream.flush()


def receive(stream):
    """Read one framed message; raise EOFError if the peer closed the stream."""
    head = _read_exact(stream, 8)
    (n,) = struct.unpack("<Q", head)
    return pickle.loads(_read_exact(stream, n))


def _read_exact(stream, n):
    buf = bytearray()
    while len(buf) < n:
        chunk = stream.read(n - len(buf))
        if not chunk:
            raise EOFError("peer closed the exchange stream")
        buf += chunk
    return bytes(buf)
