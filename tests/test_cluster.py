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
    oversubscribing this machine's cores, and a checkpoint every 2 steps (by wall time, the first would come
    after 20 x its estimated cost, about a minute: after this short run's end; the policy's own test:
    test_coupling.py::test_checkpoint_policy_keeps_unscheduled_checkpoints_within_its_budget)."""
    return dict(ENV, SLURM_JOB_NAME="femxdem", SLURM_NTASKS=str(tasks), SLURM_NTASKS_PER_NODE=f"{tasks}(x1)",
                SLURM_CPUS_PER_TASK=str(cpus), SLURM_SUBMIT_DIR=str(ROOT), MPIRUN="mpirun --oversubscribe",
                CHECKPOINT_EVERY="2")


def job(out, env, timeout=900):
    return subprocess.run(["bash", JOB, str(out), "demos/biaxial.py", *OPTS], env=env, cwd=ROOT,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)


def completed_steps(out):
    d = out / "checkpoints"
    return sorted(int(p.name.split("_")[1]) for p in d.glob("step_*") if (p / "COMPLETE").exists()) if d.exists() else []


@pytest.mark.slow
def test_a_time_limited_two_rank_job_resumes_to_the_same_response(tmp_path, cache):
    """The job script on 2 tasks: a first job killed as SLURM kills one at its time limit (SIGTERM to the
    whole job, SIGKILL 2 s later) once a checkpoint is complete but before the run's end; the
    same submission again resumes from its last complete checkpoint, and the response is the uninterrupted
    2-rank job's to 1e-8 (residual and correction, ratios of nearly cancelling norms: 1e-6); a submission
    after the end does nothing."""
    env = slurm_env(2)
    whole = job(tmp_path / "whole", env)
    assert whole.returncode == 0, whole.stdout[-3000:]
    out = tmp_path / "cut"
    p = subprocess.Popen(["bash", JOB, str(out), "demos/biaxial.py", *OPTS], env=env, cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.time()
    while not completed_steps(out) and p.poll() is None and time.time() - t0 < 600:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGTERM)  # the time limit: every process of the job
    try:
        p.wait(timeout=2)
    except subprocess.TimeoutExpired:
        pass
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait()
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


def test_the_job_script_refuses_a_demo_it_cannot_find(tmp_path):
    p = subprocess.run(["bash", JOB, str(tmp_path / "o"), "demos/no_such_demo.py"], env=slurm_env(2), cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "no_such_demo.py" in p.stderr and not (tmp_path / "o").exists()
