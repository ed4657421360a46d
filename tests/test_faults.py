"""Faults in the RVE farm (real processes killed, crashed, hung, garbled) are recovered or stop cleanly."""
import os
import subprocess

import numpy as np
import pytest

from conftest import ENV, PY, ROOT
from yade_rve.file_io import read_csv

# no checkpoints; the step-1 states saved for the micro output are the recovery base: a fault in step 3
# must replay step 2 on the restarted worker
SHORT = ["--particles", "60", "--steps", "3", "--strain-per-step", "2e-3", "--no-reference", "--no-render",
         "--checkpoint-every", "0"]


def run(out, *opts, fault=None):
    env = dict(ENV)
    if fault:  # the farms run the tests' fault-injecting worker and batch job (tests/faults)
        env["FEMXDEM_TEST_SCRIPTS"] = (f"worker={ROOT / 'tests' / 'faults' / 'worker.py'},"
                                       f"batch_job={ROOT / 'tests' / 'faults' / 'batch_job.py'}")
        env["FEMXDEM_FAULT"] = fault
        marker = out.parent / (out.name + ".fault")
        marker.write_text("once")
        env["FEMXDEM_FAULT_ONCE"] = str(marker)
        env["FEMXDEM_FAULT_COUNTER"] = str(out.parent / (out.name + ".count"))
    return subprocess.run([PY, str(ROOT / "demos" / "single_element.py"), "--out", str(out), *SHORT, *opts],
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=900)


@pytest.fixture(scope="module")
def clean(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("clean") / "out"
    p = run(out)
    assert p.returncode == 0, p.stdout[-3000:]
    return read_csv(out / "response.csv")


def same(a, b, skip=("wall_seconds",)):
    for col in a:
        if col not in skip:
            assert np.allclose(a[col], b[col], rtol=1e-9, atol=1e-12, equal_nan=True), col


@pytest.mark.slow
# evaluation 10 of Gauss point (0, 1) is in load step 3 (4 + 4 iterations before it)
@pytest.mark.parametrize("kind", ["kill", "segv", "exit", "hang", "garble", "nan"])
def test_persistent_worker_fault_is_recovered(tmp_path, clean, kind):
    p = run(tmp_path / "o", fault=f"{kind} 0 1 10")
    assert p.returncode == 0, p.stdout[-3000:]
    assert "restarting it from the saved states (+1 steps)" in p.stdout
    same(clean, read_csv(tmp_path / "o" / "response.csv"))


@pytest.mark.slow
def test_fault_in_a_continued_evaluation_is_recovered(tmp_path, cache):
    """--continuation on (the default): evaluation 10 of Gauss point (0, 1) is a continued one of step 3 (its
    third): the restarted worker replays step 2's chain of evaluations and step 3's first two (the branch
    point its fork holds again), then the run goes on as if nothing happened."""
    ref = tmp_path / "ref"
    assert run(ref, "--continuation", "on").returncode == 0
    p = run(tmp_path / "o", "--continuation", "on", fault="kill 0 1 10")
    assert p.returncode == 0, p.stdout[-3000:]
    assert "restarting it from the saved states (+1 steps)" in p.stdout
    run_log = (tmp_path / "o" / "logs" / "run.log").read_text()  # the iterations (the terminal shows steps)
    after = run_log[run_log.index("load step 3/3"):].split("restarting", 1)[1]
    redone = [line for line in after.splitlines() if "iteration" in line][0]
    assert "iteration 3:" in redone and "(continued)" in redone, redone  # the fault hit a continued evaluation
    same(read_csv(ref / "response.csv"), read_csv(tmp_path / "o" / "response.csv"))


@pytest.mark.slow
def test_repeated_failure_stops_cleanly_naming_the_gauss_point(tmp_path, clean):
    p = run(tmp_path / "o", "--checkpoint-every", "1", fault="exit 0 2 10 always")
    assert p.returncode == 4
    err = [l for l in p.stdout.splitlines() if l.startswith("error:")][-1]
    assert "Gauss point (0, 2)" in err and "rve_0_2.xml.bz2" in err and ".log" in err
    ck = tmp_path / "o" / "checkpoints" / "step_00002"                                 # last checkpoint kept
    assert (ck / "COMPLETE").exists() and (ck / "states" / "rve_0_2.xml.bz2").exists()
    assert list(read_csv(tmp_path / "o" / "response.csv")["step"]) == [0, 1, 2]       # rows kept


@pytest.mark.slow
def test_batch_job_fault_is_retried(tmp_path, clean):
    # its first job: the initial state; one load step after it (yade-batch costs about 10 s an iteration)
    p = run(tmp_path / "o", "--backend", "batch", "--steps", "1", fault="kill 0 3")
    assert p.returncode == 0, p.stdout[-3000:]
    assert "running them again" in p.stdout
    # (yade-batch jobs run continued evaluations from the converged states: the same answers, more DEM work)
    same({k: v[:2] for k, v in clean.items()}, read_csv(tmp_path / "o" / "response.csv"),
         skip=("wall_seconds", "dem_work"))


RESUMABLE = {  # case -> demo and the options of a short run with a checkpoint at step 2
    # (with the extrapolated predictor: step 3's predictor needs the increments of steps 1 and 2 from the checkpoint;
    # with the carried relaxation, step 3's first correction needs step 2's first Aitken factor)
    # (four steps after the resume: the solver's modulus, the tangent floor's and the platens' scale, is the run's)
    "single_element": ("single_element", ["--particles", "60", "--steps", "6", "--strain-per-step", "2e-3",
                                          "--no-reference", "--no-render", "--checkpoint-every", "2",
                                          "--extrapolation", "0.5", "--carry-relaxation", "2"]),
    # 3D: eight sphere RVEs in one brick
    "single_element_3d": ("single_element", ["--dim", "3", "--particles", "100", "--steps", "4", "--strain-per-step",
                                             "2e-3", "--no-reference", "--no-render", "--checkpoint-every", "2"]),
    # the u-p problem: the pore pressure is part of the checkpoint (2 s steps at 1e-4 m/s: 2e-3 of strain each;
    # rtol 1e-2: the residual of 100-disc undrained RVEs stalls near 4e-3)
    "undrained_biaxial": ("undrained_biaxial", ["--mesh", "1", "1", "--particles", "100", "--steps", "4",
                                                "--time-step", "2", "--rtol", "1e-2", "--no-reference", "--no-render",
                                                "--checkpoint-every", "2"]),
    # stress-controlled reversals: the control state (direction, turning points) must survive the restart
    "cyclic_simple_shear": ("cyclic_simple_shear", ["--single-element", "--amplitude", "1.5e4", "--cycles", "1",
                                                    "--strain-per-step", "2e-3", "--no-reference",
                                                    "--no-render", "--checkpoint-every", "2"]),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(RESUMABLE))
def test_killed_run_resumes_to_the_same_response(tmp_path, cache, case):
    demo, opts = RESUMABLE[case]
    script = str(ROOT / "demos" / f"{demo}.py")
    whole = subprocess.run([PY, script, "--out", str(tmp_path / "whole"), *opts], env=ENV, capture_output=True,
                           text=True, timeout=900)
    assert whole.returncode == 0, whole.stdout[-2000:]
    import signal
    import time
    out = tmp_path / "cut"
    p = subprocess.Popen([PY, script, "--out", str(out), *opts], env=ENV,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    ck = out / "checkpoints" / "step_00002" / "COMPLETE"
    t0 = time.time()
    while not ck.exists() and p.poll() is None and time.time() - t0 < 600:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGKILL)                    # the run and its YADE workers, mid step 3
    p.wait()
    assert ck.exists()
    r = subprocess.run([PY, script, "--resume", str(out)], env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "resuming after step 2" in r.stdout
    # every response column to 1e-9 (the 2D single element's correction too, since the solver's modulus is
    # checkpointed)
    a, b = read_csv(tmp_path / "whole" / "response.csv"), read_csv(out / "response.csv")
    if demo == "cyclic_simple_shear":
        # the control state survives: the same turning points, directions and steps.  A resumed RVE restarts
        # from its file, which differs from the in-memory continuation at round-off (1e-14); the loose RVE
        # near its turning points amplifies that (measured: 3e-8 relative one step after the restart, 2e-5
        # four steps later), so the mechanical columns are compared to 1e-3 here, not 1e-9.
        assert a["reversals"][-1] == 2 and len(a["step"]) > 4
        for col in ("step", "direction", "reversals", "cycle"):
            assert np.array_equal(a[col], b[col]), col
        for col in ("shear_strain", "vertical_strain", "shear_stress", "normal_stress", "p", "void_ratio"):
            assert np.allclose(a[col], b[col], rtol=1e-3, atol=1e-3 * np.abs(a[col]).max()), col
        return
    if case == "single_element_3d":
        # the same round-off grows faster in the 3D packings (unbalanced force ratio ~0.04 against ~1e-3 in
        # 2D; measured: below 1e-9 in the first step after the restart, 3e-6 in the strains of the second,
        # where the Newton iterations then stop at another iterate within the tolerance, rtol 1e-3: sxx,
        # the side's resultant, 3e-4 apart), so the first resumed step is compared to 1e-7 and the next to
        # 3 x the Newton tolerance
        assert len(a["step"]) == 5
        for col in ("axial_strain", "lateral_strain", "volumetric_strain", "sxx", "szz", "p", "q", "void_ratio"):
            assert np.allclose(a[col][:4], b[col][:4], rtol=1e-7, atol=1e-12), col
            assert np.allclose(a[col], b[col], rtol=3e-3, atol=1e-9), col
        return
    if demo == "undrained_biaxial":
        # the u-p run after a restart: measured between 1e-10 and 1e-8 relative in the mechanical columns and
        # the residual (the block system's assembly and MUMPS's pivoting see the restored arrays in another
        # order): compared to 1e-6, a thousandth of the Newton tolerance
        for col in a:
            if col not in ("wall_seconds", "correction", "residual"):
                assert np.allclose(a[col], b[col], rtol=1e-6, atol=1e-12, equal_nan=True), col
        return
    assert len(a["step"]) == 7
    same(a, b, skip=("wall_seconds",))


def test_resume_without_checkpoint_is_refused(tmp_path):
    (tmp_path / "o").mkdir()
    p = subprocess.run([PY, str(ROOT / "demos" / "biaxial.py"), "--out", str(tmp_path / "o"), "--resume"],
                       env=ENV, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "--resume" in p.stderr and "no complete checkpoint" in p.stderr


@pytest.mark.slow
def test_unconverged_step_is_checkpointed_and_resumes_with_looser_tolerances(tmp_path, cache):
    """A load step that does not converge (60-disc RVEs at rtol 3e-4, no floor, one cut: step 4, near their
    peak) ends the run with exit 3 after checkpointing the last converged step: this short run's checkpoints
    by wall time wrote none, and the error says how to go on.  Resumed with --rtol 1e-3 --max-cuts 2, the run
    ends as one at those tolerances from the start (steps 1 to 3 pass either tolerance with the same
    iterates), and config.json records the change."""
    script = str(ROOT / "demos" / "single_element.py")
    base = ["--particles", "60", "--steps", "5", "--strain-per-step", "2e-3", "--no-reference", "--no-micro",
            "--floor-factor", "0", "--max-iter", "4"]

    def demo(*opts):
        return subprocess.run([PY, script, *opts], env=ENV, capture_output=True, text=True, timeout=900)
    ref, out = tmp_path / "ref", tmp_path / "o"
    whole = demo("--out", str(ref), *base, "--rtol", "1e-3", "--max-cuts", "2")
    assert whole.returncode == 0, whole.stdout[-2000:] + whole.stderr[-2000:]
    failed = demo("--out", str(out), *base, "--rtol", "3e-4", "--max-cuts", "1")
    assert failed.returncode == 3, failed.stdout[-2000:] + failed.stderr[-2000:]
    err = failed.stderr[failed.stderr.index("error:"):]
    assert "load step 4 did not converge" in err and "step 3, the last converged one, is checkpointed" in err
    assert f"--resume {out}" in err
    assert [p.name for p in sorted((out / "checkpoints").iterdir())] == ["step_00003"]
    assert list(read_csv(out / "response.csv")["step"]) == [0, 1, 2, 3]
    resumed = demo("--resume", str(out), "--rtol", "1e-3", "--max-cuts", "2")
    assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr[-2000:]
    assert "resuming after step 3" in resumed.stdout and "--rtol 0.0003 -> 0.001" in resumed.stdout
    same(read_csv(ref / "response.csv"), read_csv(out / "response.csv"), skip=("wall_seconds", "correction"))
    import json
    config = json.load(open(out / "config.json"))
    assert config["options"]["rtol"] == 1e-3 and config["options"]["max_cuts"] == 2
    assert config["resumed"] == [{"after_step": 3, "changed": {"rtol": [3e-4, 1e-3], "max_cuts": [1, 2]}}]


@pytest.mark.slow
def test_failure_after_an_accepted_sub_step_resumes_from_the_step_before(tmp_path, cache):
    """A load step that fails after some of its sub-steps were accepted (60-disc RVEs at rtol 3e-4, no floor:
    step 5 fails 0.375 done, after three cuts) can still be resumed: the last converged step was checkpointed
    before the step was first cut (with a step interval that the run never reaches).  Resumed with --rtol 1e-3,
    it ends as the same run does when resumed from a scheduled checkpoint of that step (--checkpoint-every 4)."""
    script = str(ROOT / "demos" / "single_element.py")
    base = ["--particles", "60", "--steps", "6", "--strain-per-step", "2e-3", "--no-reference", "--no-micro",
            "--floor-factor", "0", "--max-iter", "4", "--rtol", "3e-4", "--max-cuts", "3"]

    def demo(*opts):
        return subprocess.run([PY, script, *opts], env=ENV, capture_output=True, text=True, timeout=900)
    runs = {"before cut": (tmp_path / "o", "10"), "scheduled": (tmp_path / "ref", "4")}
    for name, (out, every) in runs.items():
        failed = demo("--out", str(out), *base, "--checkpoint-every", every)
        assert failed.returncode == 3, failed.stdout[-2000:] + failed.stderr[-2000:]
        err = failed.stderr[failed.stderr.index("error:"):]
        assert "load step 5 did not converge" in err and "step 4, the last converged one, is checkpointed" in err
        run_log = (out / "logs" / "run.log").read_text()
        assert ("checkpoint of step 4 before cutting step 5" in run_log) == (name == "before cut")
        assert list(read_csv(out / "response.csv")["step"]) == [0, 1, 2, 3, 4]
        resumed = demo("--resume", str(out), "--rtol", "1e-3")
        assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr[-2000:]
        assert "resuming after step 4" in resumed.stdout
    a, b = (read_csv(out / "response.csv") for out, _ in runs.values())
    assert list(a["step"]) == list(b["step"]) == [0, 1, 2, 3, 4, 5, 6]
    same(a, b, skip=("wall_seconds",))


def test_a_run_too_large_for_fork_trials_stops_before_its_first_step(tmp_path, cache):
    """Fork trials copy the workers' RVE memory while an evaluation runs (coupling.farms.trial_memory).  With less memory
    available than one copy (FEMXDEM_MEMORY_AVAILABLE_MB = 2 stands in for a full machine; holding the four 60-disc
    RVEs is expected to take about 1 MB, which passes) the run stops once the workers hold their RVEs, before step 1:
    exit 2, naming --trials restore, no response written.  With --trials restore (no copies) the same run
    completes."""
    env = dict(ENV, FEMXDEM_MEMORY_AVAILABLE_MB="2")
    cmd = [PY, str(ROOT / "demos" / "single_element.py"), *SHORT]
    p = subprocess.run(cmd + ["--out", str(tmp_path / "fork")], env=env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 2 and "--trials restore" in p.stderr and "first evaluation" in p.stderr, p.stderr
    assert "load step 1" not in p.stdout and not (tmp_path / "fork" / "response.csv").exists()
    p = subprocess.run(cmd + ["--out", str(tmp_path / "restore"), "--trials", "restore"], env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert len(read_csv(tmp_path / "restore" / "response.csv")["step"]) == 4


def test_a_run_too_large_to_hold_stops_before_its_workers_load(tmp_path, cache):
    """Holding 512 RVEs of 100 discs as live scenes takes about 190 MB (coupling.farms.trial_memory.holding_mb); with
    50 MB available the run stops before its workers start: exit 2, naming --trials compact, no response written.
    With --trials compact (compressed strings only) the same run completes its step."""
    env = dict(ENV, FEMXDEM_MEMORY_AVAILABLE_MB="50")
    cmd = [PY, str(ROOT / "demos" / "biaxial.py"), "--mesh", "8", "16", "--steps", "1", "--no-reference", "--no-micro",
           "--no-render", "--checkpoint-every", "0"]
    p = subprocess.run(cmd + ["--out", str(tmp_path / "fork")], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "--trials compact" in p.stderr and "while they load" in p.stderr, p.stderr
    assert not (tmp_path / "fork" / "response.csv").exists() and "load step 1" not in p.stdout
    p = subprocess.run(cmd + ["--out", str(tmp_path / "compact"), "--trials", "compact"], env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert len(read_csv(tmp_path / "compact" / "response.csv")["step"]) == 2
