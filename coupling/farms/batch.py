"""The yade-batch farm: one ``yade-batch`` job per Gauss point per evaluation (see :mod:`coupling.farms`)."""
import os
import shutil
import subprocess
import time

import numpy as np

from yade_rve import exchange
from yade_rve.exchange import STEP_INFO_KEYS, MICRO_KEYS

from coupling.farms import MAX_FAILURES, FarmError, batch_job_script, finite, gp_key, worker_env
from coupling.progress import current


def padded3(d):
    """A dim x dim increment padded to 3 x 3 with zeros (a job takes its RVE's dim x dim part)."""
    out = np.zeros((3, 3))
    n = np.shape(d)[0]
    out[:n, :n] = d
    return out


class BatchFarm:
    """One ``yade-batch`` job per Gauss point per evaluation; states live as .xml.bz2 files.

    Folders under ``work_dir``: ``states/`` (converged), ``trial/`` (last
    evaluation), ``results/`` (.npz per job), ``logs/``.  yade-batch exits 0
    even when jobs fail, so every job's result file is checked.
    """

    def __init__(self, gps, rve_states, workers=2, strain_per_step=1e-5, relax_tol=None,
                 work_dir="batch", tail=exchange.TAIL):
        self.gps = np.asarray(gps)
        self.keys = [gp_key(g) for g in self.gps]
        self.jobs = max(1, int(workers))
        self.strain_per_step, self.relax_tol, self.tail = strain_per_step, relax_tol, float(tail)
        self.dirs = {n: os.path.join(os.path.abspath(work_dir), n)
                     for n in ("states", "trial", "results", "logs")}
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

    def _results(self, dH, mode, source="states"):
        """{key: result} of one yade-batch job per Gauss point (``mode`` evaluate or state) on the states in
        folder ``source``, failed jobs rerun."""
        results, todo = {}, list(self.keys)
        while todo:
            got, why = self._run_jobs(todo, dH, mode, source)
            results.update(got)
            todo = [k for k in todo if k not in got]
            for k in todo:
                self.failures[k] += 1
                if self.failures[k] >= MAX_FAILURES:
                    raise FarmError(f"RVE at Gauss point {k} failed {self.failures[k]} times (last: {why[k]}); "
                                    f"RVE file {self._path('states', k)}; log {self._log(k)}")
            if todo:
                current().warning(f"  yade-batch: {len(todo)} job(s) failed ({why[todo[0]]}); running them again")
        return results

    def converged(self):
        results = self._results({k: np.zeros((3, 3)) for k in self.keys}, "state")  # dH unused by "state"
        return (np.array([results[k]["stress"] for k in self.keys]),
                np.array([results[k]["tangent"] for k in self.keys]))

    def evaluate(self, dH, continued=False):
        """``continued``: each job runs its converged state along the step's first increment (the last
        evaluation not continued) to the branch point of its tail, then on to dH (yade_rve.rve.RVE.apply)."""
        t0 = time.perf_counter()
        step_dH = {k: np.asarray(d) for k, d in zip(self.keys, dH)}
        if not continued:
            self._first_dH = step_dH
        results = self._results(step_dH, "continue" if continued else "evaluate")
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

    def _run_jobs(self, keys, dH, mode="evaluate", source="states"):
        """One yade-batch run for ``keys`` on their states in folder ``source``; return ({key: result dict},
        {key: why it failed})."""
        for k in keys:
            for p in (self._path("results", k, ".npz"), self._path("trial", k)):
                if os.path.exists(p):
                    os.remove(p)
        table = os.path.join(self.dirs["results"], "table.txt")
        with open(table, "w") as f:
            f.write("description " + " ".join(exchange.batch_job_parameters()) + "\n")
            for k in keys:  # dH (and a continued job's first increment) padded to 3 x 3 with zeros
                first = self._first_dH[k] if mode == "continue" else np.zeros((3, 3))
                f.write(" ".join([exchange.state_file_name(k)[:-8], repr(self._path(source, k)),
                                  repr(self._path("trial", k)), repr(self._path("results", k, ".npz"))]
                                 + [repr(float(x)) for x in padded3(dH[k]).ravel()]
                                 + [repr(float(x)) for x in padded3(first).ravel()]
                                 + [repr(float(self.strain_per_step)), repr(self.relax_tol), repr(self.tail),
                                    repr(mode)]) + "\n")
        cmd = [self.batch, "-j", str(self.jobs), "--job-threads", "1", "--log",
               os.path.join(self.dirs["logs"], "job.@.log"), table,
               batch_job_script()]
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
            if not finite(d["stress"], d["tangent"]):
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

    def save_states(self, folder, keys=None, suffix=".xml.bz2"):
        """Copy the converged .xml.bz2 states of ``keys`` (default: all) into ``folder`` (``suffix`` ignored:
        this farm's states are files already)."""
        os.makedirs(folder, exist_ok=True)
        paths = {}
        for k in (self.keys if keys is None else [gp_key(k) for k in keys]):
            paths[k] = os.path.join(folder, exchange.state_file_name(k))
            shutil.copyfile(self._path("states", k), paths[k])
        return paths

    def close(self):
        pass
