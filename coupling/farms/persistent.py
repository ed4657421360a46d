"""The persistent farm (the default backend): long-lived YADE workers holding the RVEs in memory.

:class:`WorkerPool` sends requests (:data:`yade_rve.exchange.REQUESTS`) to W worker processes at once,
with deadlines, and recovers faults: a worker that dies, hangs past its deadline or answers garbage, and
an RVE that returns non-finite values, are detected; the worker is restarted, its RVEs are reloaded from
their last saved states and the committed increments since are replayed (the RVE step is deterministic),
and the request is redone.  The same Gauss point failing MAX_FAILURES times raises FarmError.
:class:`PersistentFarm` is the farm interface of :mod:`coupling.farms` on top of it, with the balance of
the workers' shares.
"""
import os
import signal
import time

import numpy as np

from yade_rve import exchange
from yade_rve.exchange import STEP_INFO_KEYS, MICRO_KEYS, TRIALS

from coupling.farms import MAX_FAILURES, FarmError, finite, gp_key
from coupling.progress import current
from coupling.farms.workers import Worker

FILE_SECONDS = 2.0  # allowance per RVE state file read or written (400 discs: ~0.25 s to read, ~0.35 s to write)


class WorkerPool:
    """W YADE worker processes, each owning the RVEs of the Gauss points ``keys`` that ``owner`` gives it.

    ``load_request(rves)`` builds the request that loads {gp: state}; ``base`` holds each RVE's last saved
    state, ``history`` the committed steps since, each the chain of requests its committed trials were
    reached by ([[(cmd, {gp: dH})]], cmd "evaluate" then any "continue"), ``chain`` that of the trials in
    progress."""

    def __init__(self, keys, n, base, load_request, log_dir, trials, timeout, timing):
        self.keys, self.base, self.load_request, self.timing = keys, dict(base), load_request, timing
        self.log_dir, self.trials, self.base_timeout = log_dir, trials, timeout
        os.makedirs(log_dir, exist_ok=True)
        # PETSc's SIGPIPE handler would abort the run when a dead worker's pipe is written to
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)
        self.workers = [Worker(w, log_dir, trials=trials) for w in range(n)]
        self.restarts = [0] * n
        self.owner = {k: i % max(n, 1) for i, k in enumerate(keys)}
        self.cost = {k: 1.0 for k in keys}   # seconds of the last evaluation
        self.work = {k: 0.0 for k in keys}   # its DEM steps (0: none yet)
        self.asked = {k: 0.0 for k in keys}  # DEM steps the current evaluation asks for
        self.failures = {k: 0 for k in keys}
        self.history, self.chain = [], []
        self.broken = False  # set when a Gauss point failed too often: nothing more is sent

    def keys_of(self, w):
        return [k for k in self.keys if self.owner[k] == w]

    def _expected(self, k, kind):
        """Seconds RVE k's part of a request is expected to take: its last measured cost, for an evaluation
        scaled up by the DEM steps it asks for against those of the last one (a predictor after cuts, an
        Aitken factor of 5 can ask for many times more)."""
        if kind in ("evaluate", "continue") and self.work[k] > 0:
            return self.cost[k] * max(1.0, self.asked[k] / self.work[k])
        return self.cost[k]

    def _deadline(self, w, kind):
        """Time allowed for worker w's answer: a base plus 5 x its RVEs' expected cost, plus, for
        requests that read or write .xml.bz2 files, FILE_SECONDS per RVE (and YADE's start-up for a load)."""
        mine = [self._expected(k, kind) for k in self.keys_of(w)]
        per = 0.5 if kind == "load" else 1.0
        files = FILE_SECONDS * len(mine) if kind in ("load", "save") else 0.0
        return (time.monotonic() + self.base_timeout + 5 * per * sum(mine) + files
                + (60 if kind == "load" else 0))

    def all(self, requests, kind):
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
                    faults[w] = (f"died (exit status {self.workers[w].proc.poll()})", None)
                    continue
                except Exception as e:  # garbled frame or pickle
                    faults[w] = (f"sent a garbled answer ({type(e).__name__}: {e})", None)
                    continue
                if not ans["ok"]:
                    raise FarmError(f"YADE worker {w} failed: {ans['error']}; log {self.workers[w].log_path}")
                bad = self._non_finite(ans["result"]) if kind in ("evaluate", "continue") else None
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
        """The first Gauss point of a worker's answer {gp: (stress, tangent, info)} whose stress or tangent is
        not finite, else None (all of them checked at once, one by one only when some is not)."""
        if finite([s for s, _, _ in result.values()], [t for _, t, _ in result.values()]):
            return None
        return next(gp for gp, (stress, tangent, _) in result.items() if not finite(stress, tangent))

    def _recover(self, w, why, gp, kind):
        """Count the failure against its Gauss point, then restart worker w from saved states + replay."""
        worker = self.workers[w]
        gp = gp or worker.last_gp()
        culprits = [gp] if gp in self.failures else self.keys_of(w)
        for k in culprits:
            self.failures[k] += 1
            if self.failures[k] >= MAX_FAILURES:
                worker.stop(kill=True)
                self.broken = True
                raise FarmError(f"RVE at Gauss point {k} failed {self.failures[k]} times (last: worker {why}); "
                                f"RVE file {self.base[k]}, {len(self.history)} committed steps since; "
                                f"log {worker.log_path}")
        current().warning(f"  RVE worker {w} {why}; restarting it from the saved states (+{len(self.history)} steps)")
        worker.stop(kill=True)
        self.restarts[w] += 1
        self.timing["restarts"] += 1
        self.workers[w] = Worker(w, self.log_dir, self.restarts[w], self.trials)
        keys = self.keys_of(w)
        if kind == "load":
            return  # the load request itself is resent
        self.one(w, self.load_request({k: self.base[k] for k in keys}))
        for chain in self.history:
            self._replay(w, chain)
            self.one(w, exchange.request("commit"))
        if kind == "commit":  # the trials being committed were lost with the worker: recompute them
            self._replay(w, self.chain)
        elif kind in ("evaluate", "continue"):  # the trials the failed request continues (it is resent)
            self._replay(w, self.chain[:-1])

    def _replay(self, w, chain):
        """Redo a chain of evaluate/continue requests on worker w's RVEs (deterministic: the same trials)."""
        keys = self.keys_of(w)
        for cmd, dh in chain:
            self.one(w, exchange.request(cmd, dH={k: dh[k] for k in keys}))

    def one(self, w, req):
        """A request to one worker (a fault here counts like any other)."""
        return self.all({w: req}, req["cmd"])[w]

    def close(self):
        for wk in self.workers:
            if not wk.log.closed:
                wk.stop(kill=self.broken)
        self.workers = []


def balanced_owners(keys, work, n):
    """{gp: worker} with the DEM steps ``work`` {gp: steps} spread over n workers, longest first onto the
    least loaded (ties by gp, so that the same run migrates the same RVEs)."""
    load, owner = np.zeros(n), {}
    for k in sorted(keys, key=lambda k: (-work[k], k)):
        w = int(np.argmin(load))
        owner[k] = w
        load[w] += work[k]
    return owner


class PersistentFarm:
    """W long-lived YADE worker processes, each owning a share of the Gauss points' RVEs.

    Only numbers cross the pipes per iteration.  ``rve_states`` maps each gp to an RVE file (or one path
    for all).  The share of each worker is rebalanced at commits from the DEM steps of the last evaluation,
    migrating converged states as scene strings.  Faults: see :class:`WorkerPool`.
    """

    def __init__(self, gps, rve_states, workers=2, strain_per_step=1e-5, relax_tol=None,
                 log_dir=".", rebalance=True, timeout=10.0, tangent="eq5", trials="fork", tail=exchange.TAIL):
        if trials not in TRIALS:
            raise ValueError(f"trials must be one of {TRIALS}, got {trials!r}")
        self.gps = np.asarray(gps)
        self.tangent, self.tail = tangent, tail
        self.keys = [gp_key(g) for g in self.gps]
        self.strain_per_step, self.relax_tol = strain_per_step, relax_tol
        self.rebalance_enabled = rebalance
        nw = max(1, min(int(workers), len(self.keys))) if self.keys else 0
        states = rve_states if isinstance(rve_states, dict) else {k: str(rve_states) for k in self.keys}
        self.timing = dict(dem_seconds=0.0, restore_seconds=0.0, evaluate_seconds=0.0, commit_seconds=0.0,
                           migrate_seconds=0.0, workers=nw, restarts=0, worker_rss_mb=0.0,
                           slowest_worker_seconds=0.0, stepping_seconds=0.0)
        self.pool = WorkerPool(self.keys, nw, {k: states[k] for k in self.keys}, self._load_message, log_dir,
                               trials, timeout, self.timing)
        pool = self.pool
        pool.all({w: self._load_message({k: pool.base[k] for k in pool.keys_of(w)}) for w in range(nw)}, "load")

    def _load_message(self, rves):
        """The worker request that loads ``rves`` {gp: path or scene string} with this farm's settings."""
        return exchange.request("load", rves=rves, strain_per_step=self.strain_per_step, relax_tol=self.relax_tol,
                                tangent=self.tangent, tail=self.tail)

    def _to_all(self, cmd, kind=None, **fields):
        """The same request to every worker; {gp: result} merged over the workers."""
        res = {}
        for part in self.pool.all({w: exchange.request(cmd, **fields) for w in range(len(self.pool.workers))},
                                  kind or cmd).values():
            res.update(part or {})
        return res

    def _by_worker(self, values):
        req = {w: {} for w in range(len(self.pool.workers))}
        for k, v in zip(self.keys, values):
            req[self.pool.owner[k]][k] = v
        return req

    def _stacked(self, res, size=None):
        """(stress (n, size), tangent (n, size, size)) of the answers {gp: (stress, tangent, ...)}."""
        size = size or (len(res[self.keys[0]][0]) if self.keys else 3)
        return (np.array([res[k][0] for k in self.keys]).reshape(-1, size),
                np.array([res[k][1] for k in self.keys]).reshape(-1, size, size))

    def converged(self):
        return self._stacked(self._to_all("state"))

    def evaluate(self, dH, continued=False):
        t0, pool = time.perf_counter(), self.pool
        cmd = "continue" if continued else "evaluate"
        step_dH = {k: np.array(d) for k, d in zip(self.keys, dH)}
        # the DEM steps asked for (at most; a continued one runs a tail of them)
        pool.asked.update(zip(self.keys, exchange.dem_steps_each(dH, self.strain_per_step).astype(float)))
        pool.chain = (pool.chain if continued else []) + [(cmd, step_dH)]
        res = {}
        for part in pool.all({w: exchange.request(cmd, dH=d) for w, d in self._by_worker(list(dH)).items()},
                             cmd).values():
            res.update(part)
        stress, tangent = self._stacked(res)
        info = {name: np.array([res[k][2][name] for k in self.keys]) for name in STEP_INFO_KEYS}
        per_worker = np.zeros(len(pool.workers))
        for k, s, steps in zip(self.keys, info["dem_seconds"] + info["restore_seconds"], info["dem_steps"]):
            if not continued:  # a whole step's: seconds for the deadlines, DEM steps for the balance
                pool.cost[k] = s             # (steps: deterministic, so runs repeat exactly)
                pool.work[k] = float(steps)
            per_worker[pool.owner[k]] += s
        self.timing["dem_seconds"] += float(info["dem_seconds"].sum())
        self.timing["stepping_seconds"] += float(info["stepping_seconds"].sum())
        self.timing["slowest_worker_seconds"] += float(per_worker.max(initial=0.0))  # its DEM + restores
        self.timing["restore_seconds"] += float(info["restore_seconds"].sum())
        self.timing["evaluate_seconds"] += time.perf_counter() - t0
        return stress, tangent, info

    def commit(self):
        t0 = time.perf_counter()
        res = self._to_all("commit")
        self.pool.history.append(self.pool.chain)
        self.pool.chain = []
        self.timing["commit_seconds"] += time.perf_counter() - t0
        self.timing["worker_rss_mb"] = max([self.timing["worker_rss_mb"]] + [w.rss_mb() for w in self.pool.workers])
        if self.rebalance_enabled:
            self._rebalance()
        return {n: np.array([res[k][n] for k in self.keys]) for n in MICRO_KEYS}

    def _rebalance(self, threshold=1.1):
        """Move RVEs so that the workers' summed DEM steps of the last evaluation are within ``threshold``
        of each other.  Steps, not seconds: the same run then migrates the same RVEs at the same commits
        (a migrated RVE restarts from its scene string, which differs from continuing it in memory at
        round-off), so a run repeats exactly, whatever the machine's load."""
        pool, nw = self.pool, len(self.pool.workers)
        if nw < 2:
            return
        load = np.zeros(nw)
        for k in self.keys:
            load[pool.owner[k]] += pool.work[k]
        if load.max() <= threshold * load.mean():
            return
        t0 = time.perf_counter()
        new_owner = balanced_owners(self.keys, pool.work, nw)
        moves = {w: [k for k in pool.keys_of(w) if new_owner[k] != w] for w in range(nw)}
        exported = {}
        for part in pool.all({w: exchange.request("export", gps=ks) for w, ks in moves.items() if ks},
                             "export").values():
            exported.update(part)
        loads = {w: {} for w in range(nw)}
        for k, s in exported.items():
            loads[new_owner[k]][k] = s
        pool.all({w: self._load_message(r) for w, r in loads.items() if r}, "migrate")
        pool.owner = new_owner
        self.timing["migrate_seconds"] += time.perf_counter() - t0

    def revert(self):
        self.pool.chain = []
        if not self.pool.broken:
            self._to_all("revert")

    def save_states(self, folder, keys=None, suffix=".xml.bz2"):
        """Write the converged states of ``keys`` (default: all) as ``folder/rve_<cell>_<point><suffix>`` (the
        format follows the suffix: ".bin" is YADE's fast binary).  A save of all RVEs becomes the base that
        faulty workers are recovered from."""
        os.makedirs(folder, exist_ok=True)
        keys = self.keys if keys is None else [gp_key(k) for k in keys]
        paths = {k: os.path.join(folder, exchange.state_file_name(k, suffix)) for k in keys}
        self.pool.all({w: exchange.request("save", paths={k: paths[k] for k in ks if k in paths})
                       for w, ks in self._by_worker(self.keys).items() if any(k in paths for k in ks)}, "save")
        if len(keys) == len(self.keys):
            self.pool.base, self.pool.history = paths, []
        return paths

    def trial_copies(self):
        """Copies of its RVEs' memory a worker makes while an evaluation runs (coupling.farms.trial_memory): a fork trial
        1, and with continued evaluations the fork holding the step's branch point 1 more; restore trials
        none (each RVE's scene-string copy is already held)."""
        return 0 if self.pool.trials != "fork" else (1 if self.tail is None else 2)

    def held_mb(self):
        """Private memory (MB) of the workers' processes that hold the RVEs, summed."""
        return sum(w.private_mb() for w in self.pool.workers)

    def close(self):
        self.pool.close()
