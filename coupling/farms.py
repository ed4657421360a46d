"""RVE farms: who evaluates the Gauss points' materials (the coupling side of the exchange).

A farm owns the RVEs of a set of Gauss points ``gps`` (rows ``(original cell
index, point index)``) and implements, in the order of ``gps``:

* ``converged() -> stress (n, 3), tangent (n, 3, 3)`` of the converged states as they are (no DEM
  step; the tangent is Eq. 5's): the material before the first load step;
* ``evaluate(dH) -> stress (n, 3), tangent (n, 3, 3), info {key: (n,)}`` with dH (n, 2, 2)
  the load step's displacement-gradient increment from the converged state;
* ``commit() -> micro {key: (n,)}``, ``revert()``;
* ``save_states(folder)``: converged states as ``folder/rve_<cell>_<point>.xml.bz2``;
* ``close()``.

Backends: ``persistent`` (long-lived YADE workers; the default), ``batch``
(one ``yade-batch`` job per Gauss point per evaluation, states as .xml.bz2
files), and ``elastic`` (linear elastic test double for the FEM side).  No
YADE object is touched here: the RVEs live in other processes.
"""
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np

from yade_rve import exchange
from yade_rve.exchange import STEP_INFO_KEYS, MICRO_KEYS, TRIALS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BACKENDS = ("persistent", "batch", "elastic")


class FarmError(RuntimeError):
    """An RVE evaluation failed; the message names the Gauss point and its log."""


def worker_env():
    """Environment for YADE processes: one thread each, this checkout importable."""
    env = dict(os.environ, OMP_NUM_THREADS="1", YADE_RVE_ROOT=ROOT)
    env["PYTHONPATH"] = ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _gp_key(gp):
    return (int(gp[0]), int(gp[1]))


def _finite(stress, tangent):
    """True when an RVE's stress and tangent are all finite (anything else is a fault, never used)."""
    return bool(np.all(np.isfinite(stress)) and np.all(np.isfinite(tangent)))


def polar_log(dH):
    """Rotation R and logarithmic (Hencky) stretch log U of F = I + dH = R U, (n, 2, 2) each."""
    F = np.eye(2) + np.asarray(dH, dtype=float).reshape(-1, 2, 2)
    lam, vec = np.linalg.eigh(np.swapaxes(F, 1, 2) @ F)  # C = F^T F = V diag(lam) V^T
    U_inv = vec @ (lam[:, :, None] ** -0.5 * np.swapaxes(vec, 1, 2))
    log_u = vec @ (0.5 * np.log(lam)[:, :, None] * np.swapaxes(vec, 1, 2))
    return F @ U_inv, log_u


class ElasticFarm:
    """Objective linear elastic plane-strain material at every Gauss point (test double for the FEM side).

    An increment F = I + dH = R U adds C [exx, eyy, 2exy] of its Hencky strain log U to the converged
    stress and rotates the sum by R: rigid rotations rotate the stress and strain nothing; along a
    coaxial path (e.g. a homogeneous biaxial test) the stress is C times the total Hencky strain.
    E (Pa), nu; ``stress0`` the initial stress [sxx, syy, sxy] (Pa).
    """

    def __init__(self, gps, young=1e7, poisson=0.3, stress0=(0.0, 0.0, 0.0)):
        self.gps = np.asarray(gps)
        lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
        mu = young / (2 * (1 + poisson))
        self.C = np.array([[lam + 2 * mu, lam, 0], [lam, lam + 2 * mu, 0], [0, 0, mu]])
        self.stress = np.tile(np.asarray(stress0, float), (len(self.gps), 1))
        self._trial = None
        self.timing = {}

    def converged(self):
        return self.stress.copy(), np.broadcast_to(self.C, (len(self.gps), 3, 3)).copy()

    def evaluate(self, dH):
        R, log_u = polar_log(dH)
        eps = np.stack([log_u[:, 0, 0], log_u[:, 1, 1], 2 * log_u[:, 0, 1]], axis=1)
        s = self.stress + eps @ self.C.T
        t = np.stack([np.stack([s[:, 0], s[:, 2]], 1), np.stack([s[:, 2], s[:, 1]], 1)], 1)
        t = R @ t @ np.swapaxes(R, 1, 2)
        self._trial = np.stack([t[:, 0, 0], t[:, 1, 1], t[:, 0, 1]], axis=1)
        n = len(self.gps)
        info = {k: np.zeros(n) for k in STEP_INFO_KEYS}
        return self._trial.copy(), np.broadcast_to(self.C, (n, 3, 3)).copy(), info

    def commit(self):
        self.stress, self._trial = self._trial, None
        return {k: np.zeros(len(self.gps)) for k in MICRO_KEYS}

    def revert(self):
        self._trial = None

    def save_states(self, folder):
        os.makedirs(folder, exist_ok=True)
        np.save(os.path.join(folder, "elastic_stress.npy"), self.stress)

    def close(self):
        pass


MAX_FAILURES = 3  # the same Gauss point failing this often stops the run
FILE_SECONDS = 2.0  # allowance per RVE state file read or written (400 discs: ~0.25 s to read, ~0.35 s to write)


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


class _Worker:
    """One YADE worker (``python -m yade_rve worker``) on unbuffered pipes, with its log.

    With ``trials="fork"`` the worker is a small tree of processes under the one
    started here (see :mod:`yade_rve.worker`); it is killed and measured as a tree."""

    def __init__(self, index, log_dir, restart=0, trials="fork"):
        self.index = index
        self.log_path = os.path.join(log_dir, f"worker_{os.getpid()}_{index}_{restart}.log")
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen([sys.executable, "-m", "yade_rve", "worker", "--trials", trials],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log,
                                     env=worker_env(), cwd=ROOT, bufsize=0)

    def send(self, req):
        exchange.send(self.proc.stdin, req)

    def receive(self, deadline):
        return exchange.receive(self.proc.stdout, deadline)

    def rss_mb(self):
        """Resident memory (MB) of the worker's largest process (the one holding the RVEs), 0 if unknown."""
        rss = [0.0]
        for pid in process_tree(self.proc.pid):
            try:
                with open(f"/proc/{pid}/status") as f:
                    rss += [int(l.split()[1]) / 1024 for l in f if l.startswith("VmRSS:")]
            except OSError:
                pass
        return max(rss)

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
                exchange.send(self.proc.stdin, {"cmd": "quit"})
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


class PersistentFarm:
    """W long-lived YADE worker processes, each owning a share of the Gauss points' RVEs.

    Only numbers cross the pipes per iteration.  ``rve_states`` maps each gp to
    an RVE file (or one path for all).  The share of each worker is rebalanced
    at commits from the measured DEM seconds (largest first onto the least loaded),
    migrating converged states as scene strings.

    Faults: a worker that dies, hangs past its deadline or answers garbage, and an
    RVE that returns non-finite values, are detected; the worker is restarted, its
    RVEs are reloaded from their last saved states and the committed increments since
    are replayed (the RVE step is deterministic), and the request is redone.  The
    same Gauss point failing MAX_FAILURES times raises :class:`FarmError`.
    """

    def __init__(self, gps, rve_states, workers=2, strain_per_step=1e-5, relax_tol=None,
                 log_dir=".", rebalance=True, timeout=10.0, tangent="eq5", trials="fork"):
        if trials not in TRIALS:
            raise ValueError(f"trials must be one of {TRIALS}, got {trials!r}")
        self.trials = trials
        self.gps = np.asarray(gps)
        self.tangent = tangent
        self.keys = [_gp_key(g) for g in self.gps]
        self.strain_per_step, self.relax_tol = strain_per_step, relax_tol
        self.rebalance_enabled = rebalance
        self.base_timeout = timeout
        self.log_dir = log_dir
        nw = max(1, min(int(workers), len(self.keys))) if self.keys else 0
        os.makedirs(log_dir, exist_ok=True)
        # PETSc's SIGPIPE handler would abort the run when a dead worker's pipe is written to
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)
        self.workers = [_Worker(w, log_dir, trials=trials) for w in range(nw)]
        self.restarts = [0] * nw
        self.owner = {k: i % max(nw, 1) for i, k in enumerate(self.keys)}
        self.cost = {k: 1.0 for k in self.keys}   # seconds of the last evaluation
        self.work = {k: 0.0 for k in self.keys}   # its DEM steps (0: none yet)
        self.asked = {k: 0.0 for k in self.keys}  # DEM steps the current evaluation asks for
        self.failures = {k: 0 for k in self.keys}
        self.timing = dict(dem_seconds=0.0, restore_seconds=0.0, evaluate_seconds=0.0, commit_seconds=0.0,
                           migrate_seconds=0.0, workers=nw, restarts=0, worker_rss_mb=0.0,
                           slowest_worker_seconds=0.0, stepping_seconds=0.0)
        states = rve_states if isinstance(rve_states, dict) else {k: str(rve_states) for k in self.keys}
        self.base = {k: states[k] for k in self.keys}   # last saved state file of each RVE
        self.history = []                               # committed increments since then: [{gp: dH}]
        self._last_dH = {}
        self.broken = False  # set when a Gauss point failed too often: nothing more is sent
        self._all({w: self._load_request(w) for w in range(nw)}, "load")

    def _load_request(self, w, keys=None):
        """Load worker w's RVEs (or ``keys``) from their last saved states."""
        keys = [k for k in self.keys if self.owner[k] == w] if keys is None else keys
        return self._load_message({k: self.base[k] for k in keys})

    def _load_message(self, rves):
        """The worker request that loads ``rves`` {gp: path or scene string} with this farm's settings."""
        return {"cmd": "load", "rves": rves, "strain_per_step": self.strain_per_step,
                "relax_tol": self.relax_tol, "tangent": self.tangent}

    def _expected(self, k, kind):
        """Seconds RVE k's part of a request is expected to take: its last measured cost, for an evaluation
        scaled up by the DEM steps it asks for against those of the last one (a predictor after cuts, an
        Aitken factor of 5 can ask for many times more)."""
        if kind == "evaluate" and self.work[k] > 0:
            return self.cost[k] * max(1.0, self.asked[k] / self.work[k])
        return self.cost[k]

    def _deadline(self, w, kind):
        """Time allowed for worker w's answer: a base plus 5 x its RVEs' expected cost, plus, for
        requests that read or write .xml.bz2 files, FILE_SECONDS per RVE (and YADE's start-up for a load)."""
        mine = [self._expected(k, kind) for k in self.keys if self.owner[k] == w]
        per = 0.5 if kind == "load" else 1.0
        files = FILE_SECONDS * len(mine) if kind in ("load", "save") else 0.0
        return (time.monotonic() + self.base_timeout + 5 * per * sum(mine) + files
                + (60 if kind == "load" else 0))

    def _all(self, requests, kind):
        """Send each worker its request, gather the answers (workers run concurrently), recover faults."""
        pending, results = dict(requests), {}
        while pending:
            for w, req in pending.items():
                try:
                    self.workers[w].send(req)
                except (BrokenPipeError, OSError):
                    pass  # found dead when its answer is missing
            t_sent = time.monotonic()
            deadlines = {w: self._deadline(w, kind) for w in pending}
            faults = {}
            for w in pending:
                try:
                    ans = self.workers[w].receive(deadlines[w])
                except exchange.Timeout:
                    faults[w] = (f"gave no answer within {deadlines[w] - t_sent:.0f} s (hung)", None)
                    continue
                except (EOFError, OSError):
                    code = self.workers[w].proc.poll()
                    faults[w] = (f"died (exit status {code})", None)
                    continue
                except Exception as e:  # garbled frame or pickle
                    faults[w] = (f"sent a garbled answer ({type(e).__name__}: {e})", None)
                    continue
                if not ans["ok"]:
                    raise FarmError(f"YADE worker {w} failed: {ans['error']}; log {self.workers[w].log_path}")
                bad = self._non_finite(ans["result"]) if kind == "evaluate" else None
                if bad is not None:
                    faults[w] = (f"returned non-finite stress or tangent at Gauss point {bad}", bad)
                    continue
                results[w] = ans["result"]
            for w, (why, gp) in faults.items():
                self._recover(w, why, gp, kind)
            pending = {w: requests[w] for w in faults}
        return results

    @staticmethod
    def _non_finite(result):
        for gp, (stress, tangent, _) in result.items():
            if not _finite(stress, tangent):
                return gp
        return None

    def _recover(self, w, why, gp, kind):
        """Count the failure against its Gauss point, then restart worker w from saved states + replay."""
        worker = self.workers[w]
        gp = gp or worker.last_gp()
        culprits = [gp] if gp in self.failures else [k for k in self.keys if self.owner[k] == w]
        for k in culprits:
            self.failures[k] += 1
            if self.failures[k] >= MAX_FAILURES:
                worker.stop(kill=True)
                self.broken = True
                raise FarmError(f"RVE at Gauss point {k} failed {self.failures[k]} times (last: worker {why}); "
                                f"RVE file {self.base[k]}, {len(self.history)} committed steps since; "
                                f"log {worker.log_path}")
        print(f"  RVE worker {w} {why}; restarting it from the saved states (+{len(self.history)} steps)",
              file=sys.stderr, flush=True)
        worker.stop(kill=True)
        self.restarts[w] += 1
        self.timing["restarts"] += 1
        self.workers[w] = _Worker(w, self.log_dir, self.restarts[w], self.trials)
        keys = [k for k in self.keys if self.owner[k] == w]
        if kind == "load":
            return  # the load request itself is resent
        self._one(w, self._load_request(w, keys))
        for dh in self.history:
            self._one(w, {"cmd": "evaluate", "dH": {k: dh[k] for k in keys}})
            self._one(w, {"cmd": "commit"})
        if kind == "commit":  # the trial being committed was lost with the worker: recompute it
            self._one(w, {"cmd": "evaluate", "dH": {k: self._last_dH[k] for k in keys}})

    def _one(self, w, req):
        """A request to one worker during recovery (a fault here counts like any other)."""
        kind = req["cmd"]
        return self._all({w: req}, kind)[w]

    def _by_worker(self, values):
        req = {w: {} for w in range(len(self.workers))}
        for k, v in zip(self.keys, values):
            req[self.owner[k]][k] = v
        return req

    def converged(self):
        res = {}
        for part in self._all({w: {"cmd": "state"} for w in range(len(self.workers))}, "state").values():
            res.update(part)
        return (np.array([res[k][0] for k in self.keys]).reshape(-1, 3),
                np.array([res[k][1] for k in self.keys]).reshape(-1, 3, 3))

    def evaluate(self, dH):
        t0 = time.perf_counter()
        self._last_dH = {k: np.array(d) for k, d in zip(self.keys, dH)}
        for k, d in self._last_dH.items():  # the DEM steps asked for (yade_rve.rve.dem_steps_for)
            self.asked[k] = max(np.ceil(np.max(np.abs(d)) / self.strain_per_step), 2.0)
        res = {}
        for part in self._all({w: {"cmd": "evaluate", "dH": d} for w, d in self._by_worker(list(dH)).items()},
                              "evaluate").values():
            res.update(part)
        stress = np.array([res[k][0] for k in self.keys]).reshape(-1, 3)
        tangent = np.array([res[k][1] for k in self.keys]).reshape(-1, 3, 3)
        info = {n: np.array([res[k][2][n] for k in self.keys]) for n in STEP_INFO_KEYS}
        per_worker = np.zeros(len(self.workers))
        for k, s, n in zip(self.keys, info["dem_seconds"] + info["restore_seconds"], info["dem_steps"]):
            self.cost[k] = s         # seconds: for the deadlines
            self.work[k] = float(n)  # DEM steps: for the balance (deterministic, so runs repeat exactly)
            per_worker[self.owner[k]] += s
        self.timing["dem_seconds"] += float(info["dem_seconds"].sum())
        self.timing["stepping_seconds"] += float(info["stepping_seconds"].sum())
        self.timing["slowest_worker_seconds"] += float(per_worker.max(initial=0.0))  # its DEM + restores
        self.timing["restore_seconds"] += float(info["restore_seconds"].sum())
        self.timing["evaluate_seconds"] += time.perf_counter() - t0
        return stress, tangent, info

    def commit(self):
        t0 = time.perf_counter()
        res = {}
        for part in self._all({w: {"cmd": "commit"} for w in range(len(self.workers))}, "commit").values():
            res.update(part)
        self.history.append(self._last_dH)
        self.timing["commit_seconds"] += time.perf_counter() - t0
        self.timing["worker_rss_mb"] = max([self.timing["worker_rss_mb"]] + [w.rss_mb() for w in self.workers])
        if self.rebalance_enabled:
            self._rebalance()
        return {n: np.array([res[k][n] for k in self.keys]) for n in MICRO_KEYS}

    def _rebalance(self, threshold=1.1):
        """Move RVEs so that the workers' summed DEM steps of the last evaluation are within ``threshold``
        of each other.  Steps, not seconds: the same run then migrates the same RVEs at the same commits
        (a migrated RVE restarts from its scene string, which differs from continuing it in memory at
        round-off), so a run repeats exactly, whatever the machine's load."""
        nw = len(self.workers)
        if nw < 2:
            return
        load = np.zeros(nw)
        for k in self.keys:
            load[self.owner[k]] += self.work[k]
        if load.max() <= threshold * load.mean():
            return
        t0 = time.perf_counter()
        new_load, new_owner = np.zeros(nw), {}
        for k in sorted(self.keys, key=lambda k: (-self.work[k], k)):  # longest processing time first
            w = int(np.argmin(new_load))
            new_owner[k] = w
            new_load[w] += self.work[k]
        moves = {w: [k for k in self.keys if self.owner[k] == w and new_owner[k] != w] for w in range(nw)}
        exported = {}
        for part in self._all({w: {"cmd": "export", "gps": ks} for w, ks in moves.items() if ks},
                              "export").values():
            exported.update(part)
        loads = {w: {} for w in range(nw)}
        for k, s in exported.items():
            loads[new_owner[k]][k] = s
        self._all({w: self._load_message(r) for w, r in loads.items() if r}, "migrate")
        self.owner = new_owner
        self.timing["migrate_seconds"] += time.perf_counter() - t0

    def revert(self):
        if not self.broken:
            self._all({w: {"cmd": "revert"} for w in range(len(self.workers))}, "revert")

    def save_states(self, folder):
        os.makedirs(folder, exist_ok=True)
        paths = {k: os.path.join(folder, exchange.state_file_name(k)) for k in self.keys}
        self._all({w: {"cmd": "save", "paths": {k: paths[k] for k in ks}}
                   for w, ks in self._by_worker(self.keys).items()}, "save")
        self.base, self.history = paths, []

    def close(self):
        for wk in self.workers:
            if not wk.log.closed:
                wk.stop(kill=self.broken)
        self.workers = []


class BatchFarm:
    """One ``yade-batch`` job per Gauss point per evaluation; states live as .xml.bz2 files.

    Folders under ``work_dir``: ``states/`` (converged), ``trial/`` (last
    evaluation), ``results/`` (.npz per job), ``logs/``.  yade-batch exits 0
    even when jobs fail, so every job's result file is checked.
    """

    def __init__(self, gps, rve_states, workers=2, strain_per_step=1e-5, relax_tol=None,
                 work_dir="batch"):
        self.gps = np.asarray(gps)
        self.keys = [_gp_key(g) for g in self.gps]
        self.jobs = max(1, int(workers))
        self.strain_per_step, self.relax_tol = strain_per_step, relax_tol
        self.dirs = {n: os.path.join(os.path.abspath(work_dir), n) for n in ("states", "trial", "results", "logs")}
        for d in self.dirs.values():
            os.makedirs(d, exist_ok=True)
        for k in self.keys:
            src = rve_states[k] if isinstance(rve_states, dict) else rve_states
            dst = self._path("states", k)
            if os.path.abspath(src) != dst:
                shutil.copyfile(src, dst)
        self._micro = None
        self.failures = {k: 0 for k in self.keys}
        self.timing = dict(dem_seconds=0.0, stepping_seconds=0.0, restore_seconds=0.0, evaluate_seconds=0.0,
                           commit_seconds=0.0, workers=self.jobs)
        self.batch = shutil.which("yade-batch") or "/usr/bin/yade-batch"

    def timeout(self, dH, n_jobs):
        """Seconds allowed for one yade-batch run: dispatch (0.5 s a job), start-up and DEM, with a margin."""
        steps = np.max(np.abs(dH)) / self.strain_per_step
        return 30 + n_jobs * (0.5 + (3 + steps * 0.003) / self.jobs)

    def _path(self, kind, k, ext=".xml.bz2"):
        return os.path.join(self.dirs[kind], exchange.state_file_name(k).replace(".xml.bz2", ext))

    def _results(self, dH, mode):
        """{key: result} of one yade-batch job per Gauss point (``mode`` evaluate or state), failed jobs rerun."""
        results, todo = {}, list(self.keys)
        while todo:
            got, why = self._run_jobs(todo, dH, mode)
            results.update(got)
            todo = [k for k in todo if k not in got]
            for k in todo:
                self.failures[k] += 1
                if self.failures[k] >= MAX_FAILURES:
                    raise FarmError(f"RVE at Gauss point {k} failed {self.failures[k]} times (last: {why[k]}); "
                                    f"RVE file {self._path('states', k)}; log {self._log(k)}")
            if todo:
                print(f"  yade-batch: {len(todo)} job(s) failed ({why[todo[0]]}); running them again",
                      file=sys.stderr, flush=True)
        return results

    def converged(self):
        results = self._results({k: np.zeros((2, 2)) for k in self.keys}, "state")
        return (np.array([results[k]["stress"] for k in self.keys]),
                np.array([results[k]["tangent"] for k in self.keys]))

    def evaluate(self, dH):
        t0 = time.perf_counter()
        results = self._results({k: d for k, d in zip(self.keys, dH)}, "evaluate")
        stress = np.array([results[k]["stress"] for k in self.keys])
        tangent = np.array([results[k]["tangent"] for k in self.keys])
        info = np.array([results[k]["info"] for k in self.keys])
        self._micro = np.array([results[k]["micro"] for k in self.keys])
        self.timing["dem_seconds"] += float(info[:, STEP_INFO_KEYS.index("dem_seconds")].sum())
        self.timing["stepping_seconds"] += float(info[:, STEP_INFO_KEYS.index("stepping_seconds")].sum())
        self.timing["restore_seconds"] += float(info[:, STEP_INFO_KEYS.index("restore_seconds")].sum())
        self.timing["evaluate_seconds"] += time.perf_counter() - t0
        return stress, tangent, {n: info[:, i] for i, n in enumerate(STEP_INFO_KEYS)}

    def _log(self, k):
        return os.path.join(self.dirs["logs"], f"job.{exchange.state_file_name(k)[:-8]}.log")

    def _run_jobs(self, keys, dH, mode="evaluate"):
        """One yade-batch run for ``keys``; return ({key: result dict}, {key: why it failed})."""
        for k in keys:
            for p in (self._path("results", k, ".npz"), self._path("trial", k)):
                if os.path.exists(p):
                    os.remove(p)
        table = os.path.join(self.dirs["results"], "table.txt")
        with open(table, "w") as f:
            f.write("description state trial result dh00 dh01 dh10 dh11 rate relax mode\n")
            for k in keys:
                f.write(" ".join([exchange.state_file_name(k)[:-8], repr(self._path("states", k)),
                                  repr(self._path("trial", k)), repr(self._path("results", k, ".npz"))]
                                 + [repr(float(x)) for x in np.ravel(dH[k])]
                                 + [repr(float(self.strain_per_step)), repr(self.relax_tol), repr(mode)]) + "\n")
        cmd = [self.batch, "-j", str(self.jobs), "--job-threads", "1", "--log",
               os.path.join(self.dirs["logs"], "job.@.log"), table,
               os.path.join(os.path.dirname(exchange.__file__), "batch_job.py")]
        timeout = self.timeout(np.array([dH[k] for k in keys]), len(keys))
        proc = subprocess.Popen(cmd, env=worker_env(), cwd=self.dirs["results"], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:  # yade-batch waits forever if one of its job threads dies: bound it
            proc.communicate(timeout=timeout)
            hung = False
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.communicate()
            hung = True
        got, why = {}, {}
        for k in keys:
            res = self._path("results", k, ".npz")
            try:
                with np.load(res) as r:
                    d = {n: r[n] for n in ("stress", "tangent", "info", "micro")}
            except FileNotFoundError:
                why[k] = f"job hung, killed after {timeout:.0f} s" if hung else "job left no result"
                continue
            except Exception as e:
                why[k] = f"garbled result ({type(e).__name__})"
                continue
            if not _finite(d["stress"], d["tangent"]):
                why[k] = "non-finite stress or tangent"
                continue
            got[k] = d
        return got, why

    def commit(self):
        for k in self.keys:
            os.replace(self._path("trial", k), self._path("states", k))
        return {n: self._micro[:, i] for i, n in enumerate(MICRO_KEYS)}

    def revert(self):
        for k in self.keys:
            p = self._path("trial", k)
            if os.path.exists(p):
                os.remove(p)

    def save_states(self, folder):
        os.makedirs(folder, exist_ok=True)
        for k in self.keys:
            shutil.copyfile(self._path("states", k), os.path.join(folder, exchange.state_file_name(k)))

    def close(self):
        pass


def make_farm(backend, gps, rve_states, workers, strain_per_step, relax_tol, work_dir, tangent="eq5",
              trials="fork"):
    """Build the farm named ``backend`` (one of BACKENDS) for the Gauss points ``gps``.

    ``tangent`` "perturbation" (finite-difference RVE tangent) needs the persistent backend;
    ``trials`` (persistent backend) is how iterations restart from the converged states."""
    if tangent != "eq5" and backend != "persistent":
        raise ValueError(f"tangent {tangent!r} needs the persistent backend, not {backend!r}")
    if backend == "persistent":
        return PersistentFarm(gps, rve_states, workers, strain_per_step, relax_tol,
                              log_dir=os.path.join(work_dir, "logs"), tangent=tangent, trials=trials)
    if backend == "batch":
        return BatchFarm(gps, rve_states, workers, strain_per_step, relax_tol, work_dir=work_dir)
    if backend == "elastic":
        return ElasticFarm(gps)
    raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
