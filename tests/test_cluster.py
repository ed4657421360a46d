"""The cluster recipe (scripts/slurm/run.sbatch) and many ranks: a time-limited multi-rank job resumed by the
same submission, and 4 MPI ranks against the serial run."""
import os
import signal
import subprocess
import time

import numpy as np
import pytest

from conftest import ENV, ROOT
from yade_rve.file_io import read_csv

JOB = str(ROOT / "scripts" / "slurm" / "run.sbatch")
# a 2 x 2 biaxial specimen of 60-disc RVEs, 8 steps; no pure-DEM reference or micro output (not what is tested)
OPTS = ["--mesh", "2", "2", "--particles", "60", "--steps", "8", "--no-reference", "--no-micro", "--no-render"]


def slurm_env(tasks, cpus=1):
    """What sbatch puts in a job's environment (one node of ``tasks`` tasks of ``cpus`` CPUs), the MPI launcher
    oversubscribing this machine's cores, the RVE cache the tests', and a checkpoint every 2 steps (by wall time, the first would come
    after 20 x its estimated cost, about a minute: after this short run's end; the policy's own test:
    test_coupling.py::test_checkpoint_policy_keeps_unscheduled_checkpoints_within_its_budget)."""
    return dict(ENV, SLURM_JOB_NAME="femxdem", SLURM_NTASKS=str(tasks), SLURM_NTASKS_PER_NODE=f"{tasks}(x1)",
                SLURM_CPUS_PER_TASK=str(cpus), SLURM_SUBMIT_DIR=str(ROOT), MPIRUN="mpirun --oversubscribe",
                CHECKPOINT_EVERY="2", FEMXDEM_CACHE=ENV.get("FEMXDEM_CACHE", ""))


def job(out, env, timeout=900):
    return subprocess.run(["bash", JOB, str(out), "demos/biaxial.py", *OPTS], env=env, cwd=ROOT,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)


def completed_steps(out):
    d = out / "checkpoints"
    return sorted(int(p.name.split("_")[1]) for p in d.glob("step_*") if (p / "COMPLETE").exists()) if d.exists() else []


def killed_job(out, env, until, log):
    """The job script started as sbatch would, then killed as SLURM kills a job at its time limit (SIGTERM to
    every process of the job, SIGKILL 2 s later) once ``until()`` holds; its output."""
    with open(log, "w") as f:
        p = subprocess.Popen(["bash", JOB, str(out), "demos/biaxial.py", *OPTS], env=env, cwd=ROOT, stdout=f,
                             stderr=subprocess.STDOUT, start_new_session=True)
        t0 = time.time()
        while not until() and p.poll() is None and time.time() - t0 < 600:
            time.sleep(0.05)
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(timeout=2)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()
    return open(log).read()


@pytest.mark.slow
def test_a_time_limited_two_rank_job_resumes_to_the_same_response(tmp_path, cache):
    """The job script on 2 tasks, submitted again after each job's time limit: a first job killed before its
    first complete checkpoint (the next starts afresh), a second killed once a checkpoint is complete but
    before the run's end (the next resumes from it); the response is the uninterrupted 2-rank job's to 1e-8
    (residual and correction, ratios of nearly cancelling norms: 1e-6); a submission after the end does
    nothing."""
    env = slurm_env(2)
    whole = job(tmp_path / "whole", env)
    assert whole.returncode == 0, whole.stdout[-3000:]
    out = tmp_path / "cut"
    killed_job(out, env, lambda: (out / "config.json").exists(), tmp_path / "first.log")
    assert not completed_steps(out) and not (out / "timing.json").exists()
    second = killed_job(out, env, lambda: bool(completed_steps(out)), tmp_path / "second.log")
    assert "starting " + str(out) + " again" in second, second[-3000:]
    done = completed_steps(out)
    assert done and done[-1] < 8 and not (out / "timing.json").exists(), done
    again = job(out, env)
    assert again.returncode == 0, again.stdout[-3000:]
    assert f"resuming after step {done[-1]}" in again.stdout and "resuming " + str(out) in again.stdout
    a, b = read_csv(tmp_path / "whole" / "response.csv"), read_csv(out / "response.csv")
    assert len(a["step"]) == len(b["step"]) == 9
    for col in a:
        if col != "wall_seconds":
            tol = 1e-6 if col in ("residual", "correction") else 1e-8
            assert np.allclose(a[col], b[col], rtol=tol, atol=1e-12, equal_nan=True), col
    after = job(out, env, timeout=120)
    assert after.returncode == 0 and "nothing to do" in after.stdout, after.stdout


def test_a_job_that_ends_where_the_last_resumed_stops_the_chain(tmp_path):
    """A resubmitted job whose last complete checkpoint is the one the job before resumed from (a time limit
    too short for one step and its checkpoint) exits 3 saying so, instead of resuming it for ever."""
    out = tmp_path / "o"
    (out / "checkpoints" / "step_00002").mkdir(parents=True)
    (out / "checkpoints" / "step_00002" / "COMPLETE").write_text("")
    (out / "logs").mkdir()
    (out / "logs" / "slurm_resumed_from").write_text("step_00002\n")
    p = subprocess.run(["bash", JOB, str(out), "demos/biaxial.py"], env=slurm_env(2), cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 3 and "step_00002" in p.stderr and "more time" in p.stderr, p.stderr


def test_the_job_script_refuses_a_demo_it_cannot_find(tmp_path):
    p = subprocess.run(["bash", JOB, str(tmp_path / "o"), "demos/no_such_demo.py"], env=slurm_env(2), cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "no_such_demo.py" in p.stderr and not (tmp_path / "o").exists()
