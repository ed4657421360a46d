"""Persistent RVE worker: one YADE process holding many RVEs in memory.

Started by the coupling as ``python -m yade_rve worker [--trials fork|restore]``;
it reads framed requests (:data:`yade_rve.exchange.REQUESTS`: load, state,
evaluate, commit, revert, save, export, quit) from stdin and answers on the
original stdout, which is moved to a private descriptor so that YADE's own
printing goes to stderr (the worker's log).  Each RVE has a YADE scene of its
own.

How a Newton iteration restarts every RVE from its converged state (procedure II):

* ``--trials fork`` (default): the process holding the converged scenes never
  steps them.  Each ``evaluate`` runs in a ``fork()`` of it, whose copy-on-write
  memory starts from exactly the converged scenes; the next ``evaluate`` or a
  ``revert`` discards that process (SIGKILL), a ``commit`` makes it the holder
  (the old one exits); while it waits, it settles its trials for a commit
  (the cell's spin off the discs, micro states).  Restoring costs one fork per
  worker per iteration (about 3.5 ms for 16 400-disc RVEs) instead of ~11 ms
  per RVE, and committing copies nothing.  The
  process started by the coupling stays as a small anchor (child subreaper)
  that reaps the chain, so its pid lives as long as the worker does.
  Loaded for continued evaluations (``tail`` set, the default), the fork of an
  ``evaluate`` first runs every RVE to the branch point of its tail (RVE.begin:
  the stage's last ``tail`` part still to run) and holds it: it forks the trial
  process that finishes the stage, and for each ``continue`` the holder passes
  on, one that runs the tails towards the new increments instead.  A commit
  goes to the current trial process, which takes over as above.

* ``--trials restore``: one process; each RVE keeps a scene-string copy of its
  converged state (``O.sceneToString()`` at commit) and restores it before any
  evaluation after the first.

* ``--trials compact``: one process and one scene; each RVE is only its converged state and its last trial as
  compressed scene strings (RVE ``compact``), restored into the scene for every evaluation and its trial
  serialised after it: the least memory (no live scene per RVE), the most time per evaluation.
"""
import ctypes
import os
import signal
import sys
import time
import traceback

PR_SET_CHILD_SUBREAPER = 36


def _anchor():
    """Fork the real worker and stay as its anchor: reap the process chain, exit with it.

    Returns in the worker process only.  Returns False (no fork) where Linux's
    child-subreaper is unavailable.
    """
    try:
        if ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if os.fork() == 0:
        return True
    devnull = os.open(os.devnull, os.O_RDWR)  # the chain alone holds the pipes: EOF when it is gone
    os.dup2(devnull, 0)
    os.dup2(devnull, 1)
    status = 0
    while True:
        try:
            _, st = os.wait()
        except ChildProcessError:
            os._exit(status)
        if os.WIFSIGNALED(st) or os.WEXITSTATUS(st) != 0:
            status = 128 + os.WTERMSIG(st) if os.WIFSIGNALED(st) else os.WEXITSTATUS(st)


class _Trial:
    """The forked process that holds one evaluation's trial states, seen from its holder."""

    def __init__(self, pid, orders, reports):
        self.pid, self.reports = pid, reports
        self.orders = os.fdopen(orders, "wb", buffering=0)

    def answered(self):
        """Wait until the trial process has sent its answer; False if it died first."""
        return os.read(self.reports, 1) == b"R"

    def take_over(self):
        """Tell the trial process to commit and become the holder; True once it has taken over."""
        try:
            self.orders.write(b"C")
            return os.read(self.reports, 1) == b"T"
        except OSError:
            return False

    def forward(self, req):
        """Hand the trial process a ``continue`` request (it answers on the exchange stream); False if it is
        gone."""
        from . import exchange
        try:
            self.orders.write(b"E")
            exchange.send(self.orders, req)
            return True
        except OSError:
            return False

    def discard(self):
        """Kill the trial process at once (it may still be computing its speculative micro states).

        Its exit (the kernel freeing its copied pages, a few ms) is waited for by :meth:`reap`,
        which the holder calls once the next trial runs, off the evaluation's critical path."""
        try:
            os.kill(self.pid, signal.SIGKILL)
        except OSError:
            pass
        self.orders.close()
        os.close(self.reports)

    def reap(self):
        os.waitpid(self.pid, 0)


def _fork_trial():
    """Fork; return (True, (orders_r, reports_w)) in the trial process, (False, _Trial) in the holder."""
    orders_r, orders_w = os.pipe()
    reports_r, reports_w = os.pipe()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        os.close(orders_w)
        os.close(reports_r)
        return True, (orders_r, reports_w)
    os.close(orders_r)
    os.close(reports_w)
    return False, _Trial(pid, orders_w, reports_r)


def _await_order(pipes, rves):
    """In the trial process, after answering: exit unless told to commit (then return).

    While the coupling assembles, solves and the other workers finish, the trials are
    settled ahead (spin off, micro states computed: a commit then only sends them)."""
    orders_r, reports_w = pipes
    os.write(reports_w, b"R")
    for r in rves:
        r.settle()
    orders = os.fdopen(orders_r, "rb", buffering=0)
    if orders.read(1) != b"C":
        os._exit(0)
    os.write(reports_w, b"T")
    orders.close()
    os.close(reports_w)


def _hold_branch(pipes, req, rves, answer, out):
    """In the process forked for an ``evaluate`` of a worker loaded for continued evaluations: begin every
    RVE's stage and hold its branch point (RVE.begin), then fork the trial process that finishes it, and for
    every ``continue`` forwarded by the holder (order E) discard that trial and fork one that runs the tails
    on to the new increments.  A commit (order C) is passed on to the current trial process, which takes
    over; anything else ends this process (its trial process sees its orders end and exits).

    Returns in a trial process, once it has taken over (the caller then answers the commit)."""
    from . import exchange
    orders_r, reports_w = pipes
    orders = os.fdopen(orders_r, "rb", buffering=0)
    try:
        for gp, dh in req["dH"].items():
            rves[gp].begin(dh)
    except Exception as e:
        traceback.print_exc(file=sys.stderr)
        exchange.send(out, exchange.answer_failed(f"{type(e).__name__}: {e}"))
        os.write(reports_w, b"R")
        os._exit(0)
    discarded = None  # the last trial process, killed but not yet reaped
    while True:
        child, trial = _fork_trial()
        if child:
            orders.close()
            os.close(trial[1])  # (it reports to the holder, on reports_w)
            ans = answer(req)
            exchange.send(out, ans)
            _await_order((trial[0], reports_w), [rves[gp] for gp in req["dH"]] if ans["ok"] else [])
            return
        if discarded is not None:  # reaped once the next trial runs: its exit is off the critical path
            discarded.reap()
            discarded = None
        order = orders.read(1)
        if order == b"E":
            req = exchange.receive(orders)
            trial.discard()
            discarded = trial
            continue
        if order == b"C":
            trial.orders.write(b"C")  # the trial process takes over and tells the holder (T)
        else:
            trial.discard()
        os._exit(0)


def evaluate_one(rve, gp, dH, out, continued=False):
    """One RVE's evaluation for request ``evaluate`` (``continue``: ``continued``), logged, so that a crash
    names its Gauss point.  ``out`` is the exchange stream; the tests wrap this function to inject faults."""
    print(f"evaluating {gp[0]} {gp[1]}", file=sys.stderr, flush=True)
    return rve.apply(dH, continued=continued)


def serve(trials="fork"):
    """Answer requests until EOF or ``quit``; ``trials`` is one of exchange.TRIALS (see the module doc)."""
    from . import exchange
    if trials not in exchange.TRIALS:
        raise ValueError(f"trials must be one of {exchange.TRIALS}, got {trials!r}")
    if trials == "fork" and not _anchor():
        trials = "restore"
    fork, compact = trials == "fork", trials == "compact"
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed (YADE, warnings) goes to the log, not into the exchange
    inp = os.fdopen(os.dup(0), "rb", buffering=0)  # unbuffered: a forked successor reads on from here
    t0 = time.perf_counter()
    from .rve import RVE
    from .scene_strings import is_scene_string, scene_string
    from .yade_env import TEMP_FOLDER, remove_temp_folder
    print(f"worker {os.getpid()}: trials by {trials}; YADE imported in {time.perf_counter() - t0:.2f} s; "
          f"its temporary folder {TEMP_FOLDER}", file=sys.stderr, flush=True)
    rves = {}
    branching = [False]  # loaded for continued evaluations (fork: each evaluation holds its branch point)

    def load(req):
        t0, strings = time.perf_counter(), {}
        for gp, state in req["rves"].items():
            if not is_scene_string(state):
                if state not in strings:  # identical RVEs are read from their file once
                    strings[state] = scene_string(state)
                state = strings[state]
            rves[gp] = RVE(state, strain_per_step=req["strain_per_step"], relax_tol=req["relax_tol"],
                           own_scene=not compact, tangent=req["tangent"], snapshots=not fork,
                           tail=req["tail"] or exchange.TAIL, compact=compact)
        branching[0] = fork and req["tail"] is not None
        print(f"loaded {len(req['rves'])} RVEs ({len(strings)} files) in {time.perf_counter() - t0:.2f} s",
              file=sys.stderr, flush=True)
        return sorted(rves)

    def continue_all(req):
        if fork and not all(rves[gp].at_branch for gp in req["dH"]):  # (the holder's scenes are never stepped)
            raise RuntimeError("a continue request needs the step's evaluation begun in this worker: load it "
                               "with continuation")
        return {gp: evaluate_one(rves[gp], gp, dh, out, continued=True) for gp, dh in req["dH"].items()}

    def revert(req):
        if not fork:
            for r in rves.values():
                r.revert()

    def save(req):
        for gp, path in req["paths"].items():
            rves[gp].save(path)

    handlers = {
        "load": load,
        "state": lambda req: {gp: r.converged_response() for gp, r in rves.items()},
        "evaluate": lambda req: {gp: evaluate_one(rves[gp], gp, dh, out) for gp, dh in req["dH"].items()},
        "continue": lambda req: continue_all(req),
        "commit": lambda req: {gp: r.commit() for gp, r in rves.items()},
        "revert": revert,
        "save": save,
        "export": lambda req: {gp: rves.pop(gp).converged_state for gp in req["gps"]},
    }
    assert set(handlers) | {"quit"} == set(exchange.REQUESTS)

    def answer(req):
        """Carry out one request (other than quit) on ``rves``; the answer to send."""
        try:
            cmd = req.get("cmd")
            if cmd not in handlers:
                raise ValueError(f"unknown request {cmd!r}")
            return exchange.answer_ok(handlers[cmd](req))
        except Exception as e:  # reported to the coupling, which decides what to do
            traceback.print_exc(file=sys.stderr)
            return exchange.answer_failed(f"{type(e).__name__}: {e}")

    trial = None  # fork: the process holding the current evaluation's trials
    discarded = None  # fork: the last trial process, killed but not yet reaped
    while True:
        try:
            req = exchange.receive(inp)
        except EOFError:
            remove_temp_folder(last_of_chain=True)
            return 0
        cmd = req.get("cmd")
        if fork and trial is not None:
            if cmd == "commit":
                if trial.take_over():
                    os._exit(0)  # the trial process now holds the converged states and answers
                os._exit(1)      # it died: so does this worker, and the coupling recovers it
            if cmd == "continue" and branching[0]:  # the branch holder forks a trial process that answers
                if not (trial.forward(req) and trial.answered()):
                    os._exit(1)
                continue
            if cmd not in ("save", "state"):  # those only read the converged states
                trial.discard()  # another evaluation, a revert or a change of RVEs: its trials are void
                trial, discarded = None, trial
        if discarded is not None and not (fork and cmd == "evaluate"):
            discarded.reap()
            discarded = None
        if cmd == "quit":
            remove_temp_folder(last_of_chain=True)
            exchange.send(out, exchange.answer_ok(None))
            sys.stderr.flush()
            os._exit(0)  # YADE's scenes need no tidying up (Python's exit would spend ~0.1 s on it)
        if not (fork and cmd == "evaluate"):
            exchange.send(out, answer(req))
            continue
        child, pipes = _fork_trial()
        if not child:
            trial = pipes
            if discarded is not None:
                discarded.reap()
                discarded = None
            if not trial.answered():
                os._exit(1)  # the evaluation died (killed, crashed): the coupling sees this worker die
            continue
        discarded = None  # the holder's child, not this process's
        try:  # in the trial process: answer, then wait to be discarded or to take over
            if branching[0]:
                _hold_branch(pipes, req, rves, answer, out)
            else:
                ans = answer(req)
                exchange.send(out, ans)
                _await_order(pipes, [rves[gp] for gp in req["dH"]] if ans["ok"] else [])
        except BaseException:
            os._exit(1)
        exchange.send(out, answer(exchange.request("commit")))  # now the holder: the loop reads on


if __name__ == "__main__":
    sys.exit(serve())
