"""RVE farms: who evaluates the Gauss points' materials (the coupling side of the exchange).

A farm owns the RVEs of a set of Gauss points ``gps`` (rows ``(original cell
index, point index)``) and implements, in the order of ``gps``:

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
import subprocess
import sys
import time

import numpy as np

from yade_rve import exchange
from yade_rve.exchange import STEP_INFO_KEYS, MICRO_KEYS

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


def _check_finite(gps, stress, tangent):
    bad = ~(np.isfinite(stress).all(axis=1) & np.isfinite(tangent).reshape(len(gps), -1).all(axis=1))
    if bad.any():
        raise FarmError(f"RVE at Gauss point {tuple(gps[np.argmax(bad)])} returned non-finite stress or tangent")


class ElasticFarm:
    """Linear elastic plane-strain material at every Gauss point (small strain, test double).

    stress = stress0 + C [exx, eyy, 2exy] accumulated over committed steps; E (Pa), nu.
    """

    def __init__(self, gps, young=1e7, poisson=0.3, stress0=(0.0, 0.0, 0.0)):
        self.gps = np.asarray(gps)
        lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
        mu = young / (2 * (1 + poisson))
        self.C = np.array([[lam + 2 * mu, lam, 0], [lam, lam + 2 * mu, 0], [0, 0, mu]])
        self.stress = np.tile(np.asarray(stress0, float), (len(self.gps), 1))
        self._trial = None
        self.timing = {}

    def evaluate(self, dH):
        eps = np.stack([dH[:, 0, 0], dH[:, 1, 1], dH[:, 0, 1] + dH[:, 1, 0]], axis=1)
        self._trial = self.stress + eps @ self.C.T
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


class PersistentFarm:
    """W long-lived YADE worker processes, each owning a share of the Gauss points' RVEs.

    Only numbers cross the pipes per iteration.  ``rve_states`` maps each gp to
    an RVE file (or one path for all).  The share of each worker is rebalanced
    at commits from the measured DEM seconds (largest first onto the least loaded),
    migrating converged states as scene strings.
    """

    def __init__(self, gps, rve_states, workers=2, strain_per_step=1e-5, relax_tol=None,
                 log_dir=".", rebalance=True):
        self.gps = np.asarray(gps)
        self.keys = [_gp_key(g) for g in self.gps]
        self.strain_per_step, self.relax_tol = strain_per_step, relax_tol
        self.rebalance_enabled = rebalance
        workers = max(1, min(int(workers), len(self.keys))) if self.keys else 0
        os.makedirs(log_dir, exist_ok=True)
        self.procs, self.logs = [], []
        for w in range(workers):
            log = open(os.path.join(log_dir, f"worker_{os.getpid()}_{w}.log"), "ab")
            p = subprocess.Popen([sys.executable, "-m", "yade_rve", "worker"], stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, stderr=log, env=worker_env(), cwd=ROOT)
            self.procs.append(p)
            self.logs.append(log)
        self.owner = {k: i % max(workers, 1) for i, k in enumerate(self.keys)}
        self.cost = {k: 1.0 for k in self.keys}
        self.timing = dict(dem_seconds=0.0, restore_seconds=0.0, evaluate_seconds=0.0, commit_seconds=0.0,
                           migrate_seconds=0.0, workers=len(self.procs))
        states = rve_states if isinstance(rve_states, dict) else {k: str(rve_states) for k in self.keys}
        self._all({w: {"cmd": "load", "rves": {k: states[k] for k in self.keys if self.owner[k] == w},
                       "strain_per_step": strain_per_step, "relax_tol": relax_tol}
                   for w in range(len(self.procs))})

    def _all(self, requests):
        """Send each worker its request, then gather all answers (workers run concurrently)."""
        for w, req in requests.items():
            exchange.send(self.procs[w].stdin, req)
        out = {}
        for w in requests:
            try:
                ans = exchange.receive(self.procs[w].stdout)
            except EOFError:
                raise FarmError(f"YADE worker {w} (pid {self.procs[w].pid}) died; log {self.logs[w].name}")
            if not ans["ok"]:
                raise FarmError(f"YADE worker {w} failed: {ans['error']}; log {self.logs[w].name}")
            out[w] = ans["result"]
        return out

    def _by_worker(self, values):
        req = {w: {} for w in range(len(self.procs))}
        for k, v in zip(self.keys, values):
            req[self.owner[k]][k] = v
        return req

    def evaluate(self, dH):
        t0 = time.perf_counter()
        res = {}
        for part in self._all({w: {"cmd": "evaluate", "dH": d}
                               for w, d in self._by_worker(list(dH)).items()}).values():
            res.update(part)
        stress = np.array([res[k][0] for k in self.keys]).reshape(-1, 3)
        tangent = np.array([res[k][1] for k in self.keys]).reshape(-1, 3, 3)
        info = {n: np.array([res[k][2][n] for k in self.keys]) for n in STEP_INFO_KEYS}
        _check_finite(self.gps, stress, tangent)
        for k, s in zip(self.keys, info["dem_seconds"]):
            self.cost[k] = s
        self.timing["dem_seconds"] += float(info["dem_seconds"].sum())
        self.timing["restore_seconds"] += float(info["restore_seconds"].sum())
        self.timing["evaluate_seconds"] += time.perf_counter() - t0
        return stress, tangent, info

    def commit(self):
        t0 = time.perf_counter()
        res = {}
        for part in self._all({w: {"cmd": "commit"} for w in range(len(self.procs))}).values():
            res.update(part)
        self.timing["commit_seconds"] += time.perf_counter() - t0
        if self.rebalance_enabled:
            self._rebalance()
        return {n: np.array([res[k][n] for k in self.keys]) for n in MICRO_KEYS}

    def _rebalance(self, threshold=1.1):
        """Move RVEs so that the workers' summed DEM seconds are within ``threshold`` of each other."""
        nw = len(self.procs)
        if nw < 2:
            return
        load = np.zeros(nw)
        for k in self.keys:
            load[self.owner[k]] += self.cost[k]
        if load.max() <= threshold * load.mean():
            return
        t0 = time.perf_counter()
        new_load, new_owner = np.zeros(nw), {}
        for k in sorted(self.keys, key=lambda k: -self.cost[k]):  # longest processing time first
            w = int(np.argmin(new_load))
            new_owner[k] = w
            new_load[w] += self.cost[k]
        moves = {w: [k for k in self.keys if self.owner[k] == w and new_owner[k] != w] for w in range(nw)}
        exported = {}
        for part in self._all({w: {"cmd": "export", "gps": ks} for w, ks in moves.items() if ks}).values():
            exported.update(part)
        loads = {w: {} for w in range(nw)}
        for k, s in exported.items():
            loads[new_owner[k]][k] = s
        self._all({w: {"cmd": "load", "rves": r, "strain_per_step": self.strain_per_step,
                       "relax_tol": self.relax_tol} for w, r in loads.items() if r})
        self.owner = new_owner
        self.timing["migrate_seconds"] += time.perf_counter() - t0

    def revert(self):
        self._all({w: {"cmd": "revert"} for w in range(len(self.procs))})

    def save_states(self, folder):
        os.makedirs(folder, exist_ok=True)
        self._all({w: {"cmd": "save", "paths": {k: os.path.join(folder, exchange.state_file_name(k))
                                                  for k in ks}}
                   for w, ks in self._by_worker(self.keys).items()})

    def close(self):
        for p in self.procs:
            try:
                exchange.send(p.stdin, {"cmd": "quit"})
                p.stdin.close()
            except (BrokenPipeError, OSError):
                pass
        for p, log in zip(self.procs, self.logs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
            log.close()
        self.procs = []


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
        self.timing = dict(dem_seconds=0.0, restore_seconds=0.0, evaluate_seconds=0.0, commit_seconds=0.0,
                           workers=self.jobs)
        self.batch = shutil.which("yade-batch") or "/usr/bin/yade-batch"

    def timeout(self, dH):
        """Seconds allowed for one evaluation: dispatch (0.5 s a job), start-up and DEM, with a wide margin."""
        steps = np.max(np.abs(dH)) / self.strain_per_step
        return 120 + len(self.keys) * (5 + steps * 0.005) / self.jobs

    def _path(self, kind, k, ext=".xml.bz2"):
        return os.path.join(self.dirs[kind], exchange.state_file_name(k).replace(".xml.bz2", ext))

    def evaluate(self, dH):
        t0 = time.perf_counter()
        for k in self.keys:
            for p in (self._path("results", k, ".npz"), self._path("trial", k)):
                if os.path.exists(p):
                    os.remove(p)
        table = os.path.join(self.dirs["results"], "table.txt")
        with open(table, "w") as f:
            f.write("state trial result dh00 dh01 dh10 dh11 rate relax\n")
            for k, d in zip(self.keys, dH):
                f.write(" ".join([repr(self._path("states", k)), repr(self._path("trial", k)),
                                  repr(self._path("results", k, ".npz"))] + [repr(float(x)) for x in d.ravel()]
                                 + [repr(float(self.strain_per_step)), repr(self.relax_tol)]) + "\n")
        log_fmt = os.path.join(self.dirs["logs"], "job.%.log")  # % = the job's table line
        cmd = [self.batch, "-j", str(self.jobs), "--job-threads", "1", "--log", log_fmt, table,
               os.path.join(os.path.dirname(exchange.__file__), "batch_job.py")]
        try:  # yade-batch waits forever if one of its job threads dies: bound it
            proc = subprocess.run(cmd, env=worker_env(), cwd=self.dirs["results"], stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, timeout=self.timeout(dH))
        except subprocess.TimeoutExpired as e:
            raise FarmError(f"yade-batch did not finish in {e.timeout:.0f} s; logs in {self.dirs['logs']}")
        stress, tangent, info, micro = [], [], [], []
        for job, k in enumerate(self.keys):
            res = self._path("results", k, ".npz")
            if not os.path.exists(res):
                raise FarmError(f"yade-batch job for Gauss point {k} left no result (exit {proc.returncode}); "
                                f"RVE {self._path('states', k)}; log {log_fmt.replace('%', str(job + 2))}\n"
                                + proc.stdout[-2000:])
            with np.load(res) as r:
                stress.append(r["stress"])
                tangent.append(r["tangent"])
                info.append(r["info"])
                micro.append(r["micro"])
        stress, tangent = np.array(stress), np.array(tangent)
        _check_finite(self.gps, stress, tangent)
        info = np.array(info)
        self._micro = np.array(micro)
        self.timing["dem_seconds"] += float(info[:, STEP_INFO_KEYS.index("dem_seconds")].sum())
        self.timing["restore_seconds"] += float(info[:, STEP_INFO_KEYS.index("restore_seconds")].sum())
        self.timing["evaluate_seconds"] += time.perf_counter() - t0
        return stress, tangent, {n: info[:, i] for i, n in enumerate(STEP_INFO_KEYS)}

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


def make_farm(backend, gps, rve_states, workers, strain_per_step, relax_tol, work_dir):
    """Build the farm named ``backend`` (one of BACKENDS) for the Gauss points ``gps``."""
    if backend == "persistent":
        return PersistentFarm(gps, rve_states, workers, strain_per_step, relax_tol,
                              log_dir=os.path.join(work_dir, "logs"))
    if backend == "batch":
        return BatchFarm(gps, rve_states, workers, strain_per_step, relax_tol, work_dir=work_dir)
    if backend == "elastic":
        return ElasticFarm(gps)
    raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
