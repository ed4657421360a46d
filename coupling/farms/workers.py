"""Process handling for the persistent farm: process trees from /proc, and one YADE worker process.

A worker (``python -m yade_rve worker``) may be a small tree of processes (forked trials, see
:mod:`yade_rve.worker`): it is killed and measured as a tree.
"""
import os
import signal
import subprocess

from yade_rve import exchange

from coupling.farms import ROOT, worker_command, worker_env


def _children_files():
    """True where Linux lists each thread's children in /proc/PID/task/TID/children."""
    return os.path.exists(f"/proc/{os.getpid()}/task/{os.getpid()}/children")


def _children(pid):
    """Child pids of ``pid`` from /proc/PID/task/*/children ([] once it is gone)."""
    kids = []
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                kids += [int(x) for x in f.read().split()]
    except OSError:
        pass
    return kids


def _children_by_scan():
    """{parent pid: [child pids]} from every process's /proc/PID/stat (where the children files are missing)."""
    children = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d))
    return children


def process_tree(pid):
    """``pid`` and all its descendants (from /proc), parents first."""
    if _children_files():
        children_of = _children
    else:
        scan = _children_by_scan()
        children_of = lambda p: scan.get(p, [])  # noqa: E731
    tree, todo = [], [pid]
    while todo:
        p = todo.pop(0)
        tree.append(p)
        todo += children_of(p)
    return tree


def _rss_mb(pid):
    """Resident memory (MB) of process ``pid``, 0 if unknown."""
    try:
        with open(f"/proc/{pid}/status") as f:
            return sum(int(l.split()[1]) / 1024 for l in f if l.startswith("VmRSS:"))
    except OSError:
        return 0.0


class Worker:
    """One YADE worker (``python -m yade_rve worker``) on unbuffered pipes, with its log.

    With ``trials="fork"`` the worker is a small tree of processes under the one
    started here (see :mod:`yade_rve.worker`); it is killed and measured as a tree."""

    def __init__(self, index, log_dir, restart=0, trials="fork"):
        self.index = index
        self.log_path = os.path.join(log_dir, f"worker_{os.getpid()}_{index}_{restart}.log")
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(worker_command(trials),
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log,
                                     env=worker_env(), cwd=ROOT, bufsize=0)

    def send(self, req):
        exchange.send(self.proc.stdin, req)

    def receive(self, deadline):
        return exchange.receive(self.proc.stdout, deadline)

    def _largest(self, measure):
        """The largest ``measure(pid)`` (MB) over the worker's processes: the one holding the RVEs."""
        return max([0.0] + [measure(pid) for pid in process_tree(self.proc.pid)])

    def rss_mb(self):
        """Resident memory (MB) of the worker's largest process (the one holding the RVEs), 0 if unknown."""
        return self._largest(_rss_mb)

    def private_mb(self):
        """Private memory (MB) of the worker's largest process (the one holding the RVEs), 0 if unknown."""
        from coupling.farms.trial_memory import private_mb
        return self._largest(private_mb)

    def last_gp(self):
        """The Gauss point the worker last started to evaluate (from its log), or None."""
        self.log.flush()
        try:
            with open(self.log_path, "rb") as f:
                lines = [l for l in f.read().decode(errors="replace").splitlines() if l.startswith("evaluating ")]
        except OSError:
            return None
        if not lines:
            return None
        c, k = lines[-1].split()[1:3]
        return (int(c), int(k))

    def stop(self, kill=False):
        """Ask the worker to quit (or kill its whole process tree), wait for it, close its pipes and log."""
        if not kill:
            try:
                exchange.send(self.proc.stdin, exchange.request("quit"))
                self.proc.stdin.close()
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                kill = True
        if kill:
            for pid in reversed(process_tree(self.proc.pid)):
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                f.close()
            except OSError:
                pass
        self.log.close()
