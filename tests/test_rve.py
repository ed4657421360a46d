"""The YADE RVE: preparation, one step, homogenisation, state files, pure-DEM references (real YADE)."""
import csv
import json
import subprocess

import numpy as np
import pytest

from conftest import PY, ROOT, run_py
from yade_rve.exchange import MICRO_KEYS, dem_steps_each


def measured(script, work):
    """The RESULT json of a YADE-side measurement script run in ``work``, and ``work``."""
    out = run_py(ROOT / "tests" / script, str(work), timeout=600)
    line = [l for l in out.splitlines() if l.startswith("RESULT ")][-1]
    return json.loads(line[7:]), work


@pytest.fixture(scope="module")
def checks(tmp_path_factory):
    return measured("yade_checks.py", tmp_path_factory.mktemp("rve"))


def test_dem_steps_of_a_stack_of_increments():
    # no strain component faster than the rate per DEM step: ceil(max|dH| / rate), at least `least`
    dH = np.zeros((4, 2, 2))
    dH[1, 0, 1] = -1e-3          # 100 steps of 1e-5
    dH[2, 1, 1] = 1.00000001e-3  # just over: 101
    dH[3, 0, 0] = 3e-6           # fewer than `least`
    assert dem_steps_each(dH, 1e-5).tolist() == [2, 100, 101, 2]
    assert dem_steps_each(dH, 1e-5, least=1).tolist() == [1, 100, 101, 1]
    assert dem_steps_each(np.zeros((0, 3, 3)), 1e-5).tolist() == []


def test_prepared_packing_is_isotropic_at_target(checks):
    r, _ = checks
    sxx, syy, sxy = r["prepared_stress"]
    assert abs(sxx + 1e5) < 1e3 and abs(syy + 1e5) < 1e3 and abs(sxy) < 1e3
    j = r["prepared_json"]
    assert j["particles"] == 60 and 0.1 < j["void_ratio"] < 0.4 and j["coordination"] > 3
    assert j["parameters"]["friction"] == 0.5 and len(j["fabric"]) == 2


def test_same_seed_gives_same_file(checks):
    assert checks[0]["same_seed_same_file"]


def test_fast_copy_is_the_same_scene_and_checked(checks):
    assert checks[0]["fast_copy_same_bytes"] and checks[0]["stale_fast_copy_ignored"]


def test_eq4_stress_equals_yade(checks):
    r, _ = checks
    eq4, ys = np.array(r["eq4"]), np.array(r["getStress"])
    assert np.abs(eq4 - ys).max() <= 1e-10 * np.abs(ys).max()
    s = r["stress_and_tangent"]
    assert np.allclose(s, [ys[0, 0], ys[1, 1], 0.5 * (ys[0, 1] + ys[1, 0])], rtol=1e-10, atol=0)


def test_increment_is_applied_exactly_and_repeatably(checks):
    r, _ = checks
    assert r["increment_error"] < 1e-12 and r["rotation_increment_error"] < 1e-12
    assert r["bit_identical"]


def test_continued_evaluation_runs_the_tail_again_without_the_pause_that_relaxes(checks):
    """The continued evaluation of a step (its trial along 0.97 dH, the tail re-run towards dH) gives the
    restart's q/p along dH within 0.1 %; pausing the trial for 3 DEM steps, as a correction applied after it
    would, relaxes q/p by more than 0.25 % (measured 0.48 %; 0.02 % for the tail)."""
    r = checks[0]
    assert abs(r["continued_qp_change"]) < 1e-3, r["continued_qp_change"]
    assert r["paused_qp_change"] < -2.5e-3, r["paused_qp_change"]
    assert r["continued_increment_error"] < 1e-12
    assert r["continued_same_increment_is_the_restart"]


def test_rotation_is_objective(checks):
    assert checks[0]["rotation_error"] < 1e-6


def test_a_pending_cell_rate_is_consumed_on_loading(checks):
    """Without the settling step the first DEM step would apply the pending 1e-2 /s rate (3e-7 strain), and
    the increment check would stop the run."""
    assert checks[0]["pending_rate_increment_error"] < 1e-12


def test_increment_applied_wrongly_fails_loudly(checks):
    msg = checks[0]["increment_error_raised"]
    assert "YADE applied the cell deformation increment with an error" in msg and "velGrad" in msg


def test_tangent_shear_convention_is_engineering_shear(checks):
    """A nearly pure shear increment: the shear stress change predicted by the tangents' shear column
    (dsxy = D[2, 2] gamma with gamma = 2 exy) within 20 % of the DEM's.  A tangent built for the tensor
    shear exy (D[2, 2] halved or doubled) would be 50 % or 100 % off, so it fails."""
    r, _ = checks
    ds, pred, pert = (np.array(r[k])[2] for k in ("shear_ds", "shear_pred", "shear_pert_pred"))
    assert abs(ds) > 1.0                       # the increment does change the shear stress (Pa)
    assert abs(pred - ds) < 0.2 * abs(ds), (pred, ds)
    assert abs(pert - ds) < 0.2 * abs(ds), (pert, ds)


def test_tangent_predictive(checks):
    r, _ = checks
    ds, pred, pert = map(np.array, (r["elastic_ds"], r["elastic_pred"], r["perturbation_pred"]))
    assert np.linalg.norm(pred - ds) < 0.10 * np.linalg.norm(ds)
    assert np.linalg.norm(pert - ds) < 0.10 * np.linalg.norm(ds)
    trial = np.array(r["trial_tangent_pred"])  # --tangent perturbation: the same, taken at the trial
    assert np.linalg.norm(trial - ds) < 0.10 * np.linalg.norm(ds) and r["trial_tangent_keeps_trial"]
    relaxed = np.array(r["relaxed_ds"])  # non-affine relaxation only softens: work below Eq. 5's
    de = np.array([2e-6, -3e-6, 1e-6])
    assert 0 < relaxed @ de < pred @ de


def test_commit_and_revert(checks):
    r, _ = checks
    assert r["revert_keeps"] and r["commit_moves"]
    m = r["micro"]
    assert set(m) == set(MICRO_KEYS)
    assert 0.1 < m["void_ratio"] < 0.4 and m["coordination"] > 2
    assert abs(m["fabric_xx"] + m["fabric_yy"] - 1) < 1e-9


def test_saved_state_steps_the_same_in_another_process(checks):
    r, work = checks
    code = ("import json, numpy as np\n"
            "from yade_rve.rve import RVE\n"
            "s = RVE(%r).apply(np.array([[4e-4, 2e-4], [-1e-4, -1e-3]]))[0]\n"
            "print('RESULT', json.dumps(s.tolist()))") % str(work / "committed.xml.bz2")
    out = run_py("-c", code)
    other = np.array(json.loads(out.split("RESULT")[-1]))
    assert np.abs(other - np.array(r["in_memory_next"])).max() <= 1e-9 * np.abs(other).max()


def test_micro_output_of_a_state(checks, tmp_path):
    """``yade_rve micro``: force-chain VTK, rose diagram and micro descriptors of a saved state."""
    r, work = checks
    out = run_py("-m", "yade_rve", "micro", "--rve", work / "committed.xml.bz2", "--out", tmp_path, "--name", "gp")
    told = json.loads(out.strip().splitlines()[-1])
    rose = list(csv.DictReader(open(tmp_path / "gp_rose.csv")))
    assert len(rose) == 18 and sum(int(x["contacts"]) for x in rose) == told["contacts"] > 0
    micro = json.load(open(tmp_path / "gp_micro.json"))
    assert abs(micro["sliding"] - r["sliding_counted"]) < 1e-12 and micro["sliding"] == told["sliding"]
    assert abs(micro["coordination"] - r["micro"]["coordination"]) < 1e-12  # the same committed state
    vtk = {p.name.rsplit("-", 1)[0] for p in tmp_path.glob("*.vtk")}  # YADE numbers them: gp-spheres-00000000.vtk
    assert vtk == {"gp-spheres", "gp-intrs"} and (tmp_path / "gp_rose.png").stat().st_size > 1000
    assert "force_n" in next(tmp_path.glob("gp-intrs*.vtk")).read_text()
    # several states in one YADE process (the run's micro output): each one's files as if made alone
    both = tmp_path / "both"
    out = run_py("-m", "yade_rve", "micro", "--rve", work / "committed.xml.bz2", "--name", "a",
                 "--rve", work / "committed.xml.bz2", "--name", "b", "--out", both)
    assert [json.loads(l)["name"] for l in out.strip().splitlines() if l.startswith("{")] == ["a", "b"]
    for name in ("a", "b"):
        assert (both / f"{name}_rose.csv").read_text() == (tmp_path / "gp_rose.csv").read_text()
    bad = subprocess.run([PY, "-m", "yade_rve", "micro", "--rve", work / "committed.xml.bz2", "--rve",
                          work / "committed.xml.bz2", "--name", "a", "--out", tmp_path / "bad"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--name: give one per --rve" in bad.stderr and not (tmp_path / "bad").exists()


def test_biaxial_reference_peaks_and_dilates(tmp_path, small_rve):
    run_py("-m", "yade_rve", "reference", "--rve", small_rve, "--test", "biaxial", "--axial-strain", "0.15",
           "--out", str(tmp_path))
    rows = list(csv.DictReader(open(tmp_path / "response.csv")))
    ratio = np.array([float(x["q"]) / float(x["p"]) for x in rows])
    ev = np.array([float(x["volumetric_strain"]) for x in rows])
    sxx = np.array([float(x["sxx"]) for x in rows])
    k = int(np.argmax(ratio))
    assert 0 < k < len(ratio) - 1 and ratio[k] > ratio[-1]     # a peak, then softening
    assert ev[-1] > ev.min() + 1e-3                             # contracts, then dilates
    assert np.abs(sxx[5:] + 1e5).mean() < 0.02e5               # lateral stress held


def test_bad_rve_file_is_rejected(tmp_path):
    bad = tmp_path / "x.xml.bz2"
    bad.write_bytes(b"not bz2")
    p = subprocess.run([PY, "-m", "yade_rve", "reference", "--rve", str(bad), "--test", "biaxial",
                        "--out", str(tmp_path / "o")], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode != 0 and "--rve" in p.stderr and not (tmp_path / "o").exists()
    p = subprocess.run([PY, "-m", "yade_rve", "prepare", "--particles", "5", "--out", str(tmp_path / "y.xml.bz2")],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and "--particles" in p.stderr


def test_references_through_yade_batch_report_failed_jobs(tmp_path):
    table = tmp_path / "table.txt"
    table.write_text("particles pressure seed test strain\n30 1e5 1 'biaxial' 0.01\n30 2e5 2 'biaxial' 0.01\n"
                     "30 1e5 3 'no-such-test' 0.01\n")
    p = subprocess.run([PY, "-m", "yade_rve", "references", "--table", str(table), "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 1                                  # yade-batch itself exits 0
    assert "table line 2: ok" in p.stdout and "table line 3: ok" in p.stdout
    assert "table line 4: FAILED" in p.stdout
    rows = list(csv.DictReader(open(tmp_path / "o" / "line_3" / "response.csv")))
    assert abs(float(rows[-1]["sxx"]) + 2e5) < 0.05 * 2e5     # the pressure of its own line


# -- 3D: sphere RVEs ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def checks_3d(tmp_path_factory):
    return measured("yade_checks_3d.py", tmp_path_factory.mktemp("rve3d"))


def test_3d_packing_is_isotropic_at_target(checks_3d):
    r, _ = checks_3d
    p = r["prepared"]
    assert r["dim"] == 3 and p["dim"] == 3 and p["particles"] == 150
    for k in ("stress_xx", "stress_yy", "stress_zz"):  # isotropic to 0.2 %
        assert abs(p[k] + 1e5) < 2e2, (k, p[k])
    for k in ("stress_yz", "stress_xz", "stress_xy"):
        assert abs(p[k]) < 2e2, (k, p[k])
    assert 0.4 < p["void_ratio"] < 0.8 and p["coordination"] > 4 and np.shape(p["fabric"]) == (3, 3)


def test_3d_stress_is_eq4_in_the_voigt_order(checks_3d):
    r, _ = checks_3d
    eq4, ys = np.array(r["eq4"]), np.array(r["getStress"])
    assert np.abs(eq4 - ys).max() <= 1e-10 * np.abs(ys).max()
    sym = 0.5 * (ys + ys.T)
    expected = [sym[0, 0], sym[1, 1], sym[2, 2], sym[1, 2], sym[0, 2], sym[0, 1]]
    assert np.allclose(r["stress_and_tangent"], expected, rtol=1e-12, atol=0)


def test_3d_increment_is_applied_exactly(checks_3d):
    r, _ = checks_3d
    assert r["increment_error"] < 1e-12 and r["rotation_increment_error"] < 1e-12 and r["bit_identical"]
    assert r["tangent_shape"] == [6, 6] and r["tangent_symmetric"]
    assert "3x3" in r["wrong_shape"]


def test_3d_rotation_is_objective(checks_3d):
    """A rigid 0.01 rad rotation of a loaded RVE rotates its stress: the rotated-back stress differs from the
    unrotated run by the packing's own dynamic noise (measured 5e-4 of the stress), a tenth of what the
    rotation changes in the components (4.5e-3), which a stress that did not turn would miss in full."""
    r, _ = checks_3d
    assert r["rotation_change"] > 2e-3
    assert r["rotation_error"] < 0.25 * r["rotation_change"], (r["rotation_error"], r["rotation_change"])


def test_3d_tangents_and_shear_convention(checks_3d):
    """At a loaded state the Eq. 5 tangent is within 25 % of central differences of the DEM (measured 13 %;
    its diagonal, shears included, 0.80 to 0.94 of it: a tangent for tensor shears would give 0.4 or 1.7 on the
    shear diagonal).  The --tangent perturbation option agrees with central differences to 3 % (measured 1 %)."""
    r, _ = checks_3d
    eq5, central = np.array(r["loaded_eq5"]), np.array(r["loaded_central"])
    assert np.linalg.norm(eq5 - central) < 0.25 * np.linalg.norm(central)
    ratio = np.diag(eq5) / np.diag(central)
    assert np.all((ratio > 0.7) & (ratio < 1.3)), ratio
    trial, prepared = np.array(r["trial_tangent"]), np.array(r["prepared_central"])
    assert np.linalg.norm(trial - prepared) < 0.03 * np.linalg.norm(prepared)


def test_3d_commit_revert_and_saved_state(checks_3d):
    r, work = checks_3d
    assert r["revert_keeps"] and r["commit_moves"]
    m = r["micro"]
    assert set(m) == set(MICRO_KEYS) and 0.4 < m["void_ratio"] < 0.8
    assert abs(m["fabric_xx"] + m["fabric_yy"] + m["fabric_zz"] - 1) < 1e-9 and m["rotation"] >= 0
    code = ("import json, numpy as np\n"
            "from yade_rve.rve import RVE\n"
            "dH = np.array([[4e-4, 2e-4, -1e-4], [-1e-4, 3e-4, 2e-4], [1e-4, -2e-4, -1e-3]])\n"
            "print('RESULT', json.dumps(RVE(%r).apply(dH)[0].tolist()))") % str(work / "committed.xml.bz2")
    other = np.array(json.loads(run_py("-c", code).split("RESULT")[-1]))
    assert np.abs(other - np.array(r["in_memory_next"])).max() <= 1e-9 * np.abs(other).max()


def test_3d_micro_output_and_triaxial_reference(checks_3d, tmp_path):
    """Force chains of a 3D state, and the pure-DEM triaxial test: lateral stresses held at the confining
    pressure, shear stresses near zero, the deviator rising and the dense packing dilating."""
    r, work = checks_3d
    run_py("-m", "yade_rve", "micro", "--rve", work / "committed.xml.bz2", "--out", tmp_path / "m", "--name", "gp")
    assert "force_n" in next((tmp_path / "m").glob("gp-intrs*.vtk")).read_text()
    assert json.load(open(tmp_path / "m" / "gp_micro.json"))["dim"] == 3
    run_py("-m", "yade_rve", "reference", "--rve", work / "s.xml.bz2", "--test", "triaxial", "--axial-strain", 0.02,
           "--strain-per-step", 3e-5, "--out", tmp_path / "ref")
    rows = list(csv.DictReader(open(tmp_path / "ref" / "response.csv")))
    col = {k: np.array([float(x[k]) for x in rows]) for k in rows[0]}
    assert col["axial_strain"][-1] < -0.0199
    late = slice(len(rows) // 4, None)
    for k in ("sxx", "syy"):  # servoed: on average at -100 kPa; a 150-sphere RVE slips in bursts of a few %
        assert abs(col[k][late].mean() + 1e5) < 1e3 and col[k][late].std() < 3e3, (k, col[k][late].mean(),
                                                                                   col[k][late].std())
    for k in ("syz", "sxz", "sxy"):  # servoed to zero: no drift, scatter 2 % of p (measured; unservoed: ~10 %)
        p_mean = col["p"][late].mean()
        assert abs(col[k][late].mean()) < 0.01 * p_mean and col[k][late].std() < 0.05 * p_mean, (k, col[k][late].std())
    assert col["q"][late].mean() > 0.8 * col["p"][late].mean() and col["volumetric_strain"][-1] > 0.003
    # the other dimension's test is refused
    p = subprocess.run([PY, "-m", "yade_rve", "reference", "--rve", str(work / "s.xml.bz2"), "--test", "biaxial",
                        "--out", str(tmp_path / "bad")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "3D RVE" in p.stderr and not (tmp_path / "bad" / "response.csv").exists()
