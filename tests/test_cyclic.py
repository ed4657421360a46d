"""Cyclic simple shear (issue 8): stress-controlled reversals, constant-volume mean-stress decay,
and the single-element run against the pure-DEM cyclic test of the same RVE."""
import json

import numpy as np
import pytest

from conftest import ROOT, run_py
from yade_rve.files import read_csv

DEMO = ROOT / "demos" / "cyclic_simple_shear.py"


@pytest.mark.slow
def test_stress_controlled_run_reverses_at_the_amplitude(tmp_path, cache):
    out = tmp_path / "cyc"
    log = run_py(DEMO, "--out", out, "--mesh", 2, 2, "--amplitude", 2e4, "--cycles", 1, "--strain-per-step", 2e-3,
                 "--no-micro", timeout=900)
    r = read_csv(out / "response.csv")
    assert all(np.all(np.isfinite(v)) for k, v in r.items() if k != "floor")  # floor: NaN where none was met
    turns = np.where(np.diff(r["reversals"]) > 0)[0] + 1
    assert len(turns) == 2 and r["reversals"][-1] == 2 and turns[-1] == len(r["step"]) - 1
    tau = r["shear_stress"][turns]
    assert tau[0] > 0 > tau[1]                                   # +amplitude first, then -amplitude
    assert np.all(np.abs(np.abs(tau) - 2e4) <= 0.02 * 2e4 + 1e-9), tau  # no overshoot beyond 2 %
    # between the turns the stress changes sign once, and the strain goes back through zero
    half = slice(turns[0], turns[1] + 1)
    assert np.sum(np.diff(np.sign(r["shear_stress"][half])) != 0) >= 1
    assert r["shear_strain"][turns[0]] > 0 and r["shear_strain"][turns[1]] < r["shear_strain"][turns[0]]
    assert np.max(np.abs(r["shear_strain"])) < 0.5                 # finite, not running away
    # the rigid top platen carries the normal stress
    assert np.max(np.abs(r["normal_stress"] + 1e5)) < 0.03e5
    # no liquefaction: p stays above 5 % of its initial value and the run says none happened
    assert r["p"].min() > 0.05 * r["p"][0] and r["liquefied"].max() == 0 and "liquefied since" not in log
    # timing.json counts the load steps that ran (the run ends at its last turn, not at --steps)
    assert json.load(open(out / "timing.json"))["steps"] == len(r["step"]) - 1


@pytest.mark.slow
def test_constant_volume_run_holds_the_top_and_mean_stress_falls(tmp_path, cache):
    out = tmp_path / "cv"
    log = run_py(DEMO, "--out", out, "--mesh", 2, 2, "--constant-volume", "--strain-amplitude", 0.02, "--cycles", 2,
                 "--strain-per-step", 4e-3, "--no-micro", timeout=900)
    r = read_csv(out / "response.csv")
    assert np.max(np.abs(r["vertical_strain"])) < 1e-12
    turns = np.where(np.diff(r["reversals"]) > 0)[0] + 1
    assert len(turns) == 4
    assert np.allclose(np.abs(r["shear_strain"][turns]), 0.02, atol=1e-9)   # exactly on the amplitude
    p_turn = r["p"][turns]
    # cycle by cycle, the mean stress at the same turning point is lower (contractive loose packing)
    assert p_turn[2] < p_turn[0] and p_turn[3] < p_turn[1] and r["p"][-1] < 0.9 * r["p"][0], p_turn
    # the liquefied flag follows p: set from the first step with p below 5 % of its initial value
    below = np.maximum.accumulate(r["p"] < 0.05 * r["p"][0]).astype(float)
    assert np.array_equal(r["liquefied"], below)
    if below.any():
        assert f"liquefied since step {int(r['step'][np.argmax(below)])}" in log


@pytest.mark.slow
def test_single_element_cyclic_agrees_with_pure_dem(tmp_path, cache):
    """Constant volume, one cycle of 2 %: the multiscale element must agree with the pure-DEM test of its
    RVE as closely as two pure-DEM runs agree that differ only in the DEM rate (1e-5 and 9e-6 per step)."""
    from coupling.simple_shear import cyclic_deviations
    from coupling.rve_files import prepared_rve
    out = tmp_path / "se"
    run_py(DEMO, "--out", out, "--single-element", "--constant-volume", "--strain-amplitude", 0.02, "--cycles", 1,
           "--strain-per-step", 2e-3, "--no-micro", timeout=900)
    ms, ref = read_csv(out / "response.csv"), read_csv(out / "reference.csv")
    scale = float(np.max(np.abs(ref["sxy"])))
    dev = cyclic_deviations(ms, ref, scale)
    alt_dir = tmp_path / "alt"
    run_py("-m", "yade_rve", "reference", "--rve", prepared_rve(100, 1e5, 1, loose=True), "--test",
           "cyclic-simple-shear", "--constant-volume", "--amplitude", 0.02, "--cycles", 1, "--strain-per-step", 9e-6,
           "--out", alt_dir)
    alt = read_csv(alt_dir / "response.csv")
    alt = dict(shear_strain=alt["shear_strain"], shear_stress=alt["sxy"], normal_stress=alt["syy"],
               reversals=2 * alt["cycle"])
    yard = cyclic_deviations(alt, ref, scale)
    assert dev["turning_points"] == 2 and dev["turning_strain"] < 2e-5  # the reference turns within a DEM step
    assert dev["tau_rms"] <= 1.5 * yard["tau_rms"] + 0.01, (dev, yard)
    assert dev["sn_rms"] <= 1.5 * yard["sn_rms"] + 0.01, (dev, yard)


@pytest.mark.parametrize("opts,name", [(["--cycles", "0"], "--cycles"), (["--amplitude", "-3e4"], "--amplitude"),
                                       (["--constant-volume", "--strain-amplitude", "0"], "--strain-amplitude"),
                                       (["--mesh", "0", "2"], "--mesh")])
def test_bad_cyclic_options_exit_2_naming_the_input(tmp_path, opts, name):
    import subprocess
    from conftest import ENV, PY
    p = subprocess.run([PY, str(DEMO), "--out", str(tmp_path / "o"), *opts], capture_output=True, text=True,
                       env=ENV, timeout=120)
    assert p.returncode == 2 and name in p.stderr and not (tmp_path / "o").exists(), p.stderr
