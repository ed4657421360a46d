"""RVE farms: who evaluates the Gauss points' materials (the coupling side of the exchange).

A farm owns the RVEs of a set of Gauss points ``gps`` (rows ``(original cell
index, point index)``) and implements, in the order of ``gps`` (Voigt order and
engineering shear of :mod:`coupling.voigt`, size 3 in 2D):

* ``converged() -> stress (n, size), tangent (n, size, size)`` of the converged states as they are (no DEM
  step; the tangent is Eq. 5's): the material before the first load step;
* ``evaluate(dH) -> stress, tangent, info {key: (n,)}`` with dH (n, dim, dim)
  the load step's displacement-gradient increment from the converged state;
* ``commit() -> micro {key: (n,)}``, ``revert()``;
* ``save_states(folder, keys=None, suffix=".xml.bz2")``: converged states (of ``keys``, default all) as
  ``folder/rve_<cell>_<point><suffix>`` (".bin": YADE's fast binary, where the farm can write it);
* ``close()``.

Backends (:func:`make_farm`): ``persistent`` (long-lived YADE workers, :mod:`coupling.farms.persistent`;
the default), ``batch`` (one ``yade-batch`` job per Gauss point per evaluation, states as .xml.bz2 files,
:mod:`coupling.farms.batch`), and ``elastic`` (an objective elastic test double for the FEM side,
:mod:`coupling.farms.elastic`).  No YADE object is touched here: the RVEs live in other processes.
"""
import os
import sys

import numpy as np

from yade_rve import exchange

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
BACKENDS = ("persistent", "batch", "elastic")
MAX_FAILURES = 3  # the same Gauss point failing this often stops the run


class FarmError(RuntimeError):
    """An RVE evaluation failed; the message names the Gauss point and its log."""


def worker_env():
    """Environment for YADE processes: one thread each, this checkout importable."""
    env = dict(os.environ, OMP_NUM_THREADS="1", YADE_RVE_ROOT=ROOT)
    env["PYTHONPATH"] = ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def script(name):
    """The script that runs a YADE ``worker`` or ``batch_job``: yade_rve's own, unless the environment
    variable FEMXDEM_TEST_SCRIPTS ("worker=PATH,batch_job=PATH") substitutes one (the tests' fault
    injection; the only place it is read)."""
    subs = dict(item.split("=", 1) for item in os.environ.get("FEMXDEM_TEST_SCRIPTS", "").split(",") if item)
    return subs.get(name)


def worker_command(trials):
    """The command line of one persistent YADE worker."""
    sub = script("worker")
    return [sys.executable] + ([sub] if sub else ["-m", "yade_rve"]) + ["worker", "--trials", trials]


def batch_job_script():
    """The yade-batch job script of one RVE evaluation."""
    return script("batch_job") or os.path.join(ROOT, "yade_rve", "batch_job.py")


def gp_key(gp):
    return (int(gp[0]), int(gp[1]))


def finite(stress, tangent):
    """True when an RVE's stress and tangent are all finite (anything else is a fault, never used)."""
    return bool(np.all(np.isfinite(stress)) and np.all(np.isfinite(tangent)))


def make_farm(backend, gps, rve_states, workers, strain_per_step, relax_tol, work_dir, tangent="eq5",
              trials="fork", dim=2, tail=exchange.TAIL):
    """Build the farm named ``backend`` (one of BACKENDS) for the Gauss points ``gps`` of a ``dim``-D problem
    (the RVEs' own dimension; the elastic test double needs it told).

    ``tangent`` "perturbation" (finite-difference RVE tangent) needs the persistent backend;
    ``trials`` (persistent backend) is how iterations restart from the converged states; ``tail``: the part
    of an evaluation's DEM steps that continued evaluations run again (None: the Newton loop asks for none;
    else the fork workers hold each evaluation's branch point)."""
    if tangent != "eq5" and backend != "persistent":
        raise ValueError(f"tangent {tangent!r} needs the persistent backend, not {backend!r}")
    if backend == "persistent":
        from coupling.farms.persistent import PersistentFarm
        return PersistentFarm(gps, rve_states, workers, strain_per_step, relax_tol,
                              log_dir=os.path.join(work_dir, "logs"), tangent=tangent, trials=trials,
                              tail=tail)
    if backend == "batch":
        from coupling.farms.batch import BatchFarm
        return BatchFarm(gps, rve_states, workers, strain_per_step, relax_tol, work_dir=work_dir,
                         tail=tail or exchange.TAIL)
    if backend == "elastic":
        from coupling.farms.elastic import ElasticFarm
        return ElasticFarm(gps, stress0=np.zeros(3 if dim == 2 else 6))
    raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
