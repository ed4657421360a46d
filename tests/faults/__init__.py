"""Fault injection for the tests (never imported by the project's own code).

``FEMXDEM_FAULT="KIND CELL POINT [N] [always]"`` with KIND one of kill, segv, exit, hang, garble, nan: the
fault fires at the N-th evaluation of that Gauss point (default 1; counted in this process, or across
processes in the file ``FEMXDEM_FAULT_COUNTER``); without ``always`` it fires once, consuming the file named
by ``FEMXDEM_FAULT_ONCE`` (which must exist).  The farms run :mod:`tests.faults.worker` and
:mod:`tests.faults.batch_job` instead of the real worker and job when ``FEMXDEM_TEST_SCRIPTS`` names them
(``coupling.farms.script``); those wrap the real ones.
"""
import os
import signal
import time

_seen = {}


def injected(gp):
    """The fault to inject for Gauss point ``gp`` now, or None."""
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
        try:
            os.remove(os.environ.get("FEMXDEM_FAULT_ONCE", ""))
        except OSError:
            return None
    return kind


def fire(kind):
    """Carry out a process fault in this process (kill, segv, exit, hang); others are the caller's."""
    if kind == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    elif kind == "segv":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif kind == "exit":
        os._exit(3)
    elif kind == "hang":
        time.sleep(1e6)
