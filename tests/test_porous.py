"""The u-p (saturated) problem: Terzaghi's consolidation against the series solution, a homogeneous undrained
elastic sample against its closed form, the undrained and drained limits of a single element against pure DEM
and the drained run, MPI, bad input."""
import json
import subprocess

import numpy as np
import pytest

from conftest import PY, ROOT, ENV, run_py
from yade_rve.file_io import read_csv


def consolidation(cells=16, dT=0.002, mpi=0):
    out = run_py(ROOT / "tests" / "consolidation_check.py", cells, dT, mpi=mpi, timeout=600)
    return json.loads([l for l in out.splitlines() if l.startswith("RESULT ")][-1][7:])


def test_terzaghi_consolidation_matches_the_series_solution():
    """Pore pressure (largest error over the column's axis, relative to the initial excess p0) and settlement
    within 1 % of Terzaghi's solution at T = 0.1, 0.3 and 0.6; both smaller on a finer mesh and time step."""
    fine, coarse = consolidation(16, 0.002), consolidation(4, 0.008)
    for (ep, es), (cp, cs) in zip(fine["errors"], coarse["errors"]):
        assert ep < 0.01 and es < 0.01, fine["errors"]
        assert ep < cp and es < cs, (fine["errors"], coarse["errors"])


def test_undrained_elastic_sample_matches_the_closed_form():
    """The saturated biaxial specimen (2 x 3 eight-node elements, Q1 pore pressure, impermeable) on the elastic
    double, three steps of 0.1 % compression with the fluid as stiff as the skeleton (K_f / n = 1e7 Pa): the
    lateral strain, the pore pressure (its area mean and every pressure dof) and every Gauss point's effective
    stress are the homogeneous undrained state's (tests/elastic_check.py: the side pressure held in total stress
    and the fluid's storage, solved for the lateral strain without the FEM) to 1e-9; the drained state, 36 %
    less lateral strain here, is far from it."""
    out = run_py(ROOT / "tests" / "elastic_check.py", "undrained", timeout=600)
    rows = json.loads([line for line in out.splitlines() if line.startswith("RESULT ")][-1][7:])["rows"]
    p0 = 1e5
    for row in rows:
        assert row["residual"] < 1e-10, row
        assert abs(row["lateral"] - row["lateral_exact"]) < 1e-9 * abs(row["lateral_exact"]), row
        excess = row["pore_pressure_exact"] - p0
        for k in ("pore_pressure", "pore_pressure_max", "pore_pressure_min"):
            assert abs(row[k] - row["pore_pressure_exact"]) < 1e-9 * abs(excess), (k, row)
        assert row["gp_stress_err"] < 1e-9 * 1e5, row  # Pa, against the effective pressure 1e5 Pa
        assert abs(row["lateral_exact"] - row["drained_lateral"]) > 0.2 * abs(row["lateral_exact"])  # told apart
    assert rows[-1]["pore_pressure_exact"] - p0 > 5e3  # compressed undrained: the pore pressure rises


def test_two_ranks_give_the_serial_consolidation():
    serial, two = consolidation(16, 0.004), consolidation(16, 0.004, mpi=2)
    for a, b in zip(serial["profiles"], two["profiles"]):
        assert np.allclose(a, b, rtol=1e-8, atol=1e-8 * max(map(abs, a)))
    assert np.allclose(serial["settlements"], two["settlements"], rtol=1e-8)


@pytest.mark.parametrize("opts,name", [(["--permeability", "0"], "--permeability"),
                                       (["--fluid-modulus", "-1"], "--fluid-modulus"),
                                       (["--time-step", "0"], "--time-step"), (["--drained", "roof"], "--drained"),
                                       (["--pressure", "5e4"], "--pressure")])
def test_bad_fluid_input_exits_2(tmp_path, opts, name):
    p = subprocess.run([PY, ROOT / "demos" / "undrained_biaxial.py", "--out", tmp_path / "o", *opts], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and name in p.stderr and not (tmp_path / "o").exists(), p.stderr


def single_element(out, steps, *opts):
    """One element of 400-disc RVEs compressed 1e-3 per step (1e-4 m/s, time step 1 s)."""
    run_py(ROOT / "demos" / "undrained_biaxial.py", "--out", out, "--mesh", 1, 1, "--steps", steps, *opts, timeout=1200)
    return read_csv(out / "response.csv")


@pytest.mark.slow
def test_undrained_single_element_matches_pure_dem(tmp_path, cache):
    """Impermeable all round: against the pure-DEM undrained biaxial test of the same RVE (the pore fluid a
    volumetric spring, the total lateral stress held) to 3 % strain, where the dense packing's excess pore
    pressure has turned negative (it has no peak of q here): q, p' and the excess pore pressure RMS within 3 %
    (measured 0.46, 0.28 and 0.97 %; two pure-DEM runs whose servo gains differ by 2 differ by 0.6, 0.1 and
    1.0 %)."""
    ms = single_element(tmp_path / "u", 30, "--no-micro")
    ref = read_csv(tmp_path / "u" / "reference.csv")
    from coupling.comparisons.undrained import undrained_deviations
    dq, dp, du = undrained_deviations(ms, ref)
    assert dq < 0.03 and dp < 0.03 and du < 0.03, (dq, dp, du)
    assert ms["excess_pore_pressure"].max() > 2e4 and ms["excess_pore_pressure"][-1] < 0  # contracts, dilates
    # (the u-p solve itself is checked against closed forms on the elastic double: Terzaghi's consolidation and
    # test_undrained_elastic_sample_matches_the_closed_form)


@pytest.mark.slow
def test_undrained_steps_converge_along_the_coupled_newton_direction(tmp_path, cache):
    """The quick default's 2 x 4 specimen of 100-disc RVEs, its first six steps: each converges in at most 4
    RVE evaluations, none cut (measured 3, 2, 2, 2, 2, 2).  Displacement and pore pressure are relaxed by one
    Aitken factor; relaxed each by its own, the corrections leave the undrained constraint and the same steps
    took 5, 2, 2, 8, 2 and 36 evaluations with 2 cuts (the whole quick default: 825 evaluations, 23 cuts, q 4.9 %
    RMS from pure DEM, against 154, 1 and 2.0 %)."""
    out = tmp_path / "u"
    run_py(ROOT / "demos" / "undrained_biaxial.py", "--out", out, "--steps", 6, "--no-reference", "--no-micro",
           timeout=600)
    r = read_csv(out / "response.csv")
    assert len(r["step"]) == 7 and r["iterations"][1:].max() <= 4 and r["cuts"].sum() == 0, (r["iterations"], r["cuts"])


@pytest.mark.slow
def test_drained_limit_gives_the_drained_response(tmp_path, cache):
    """Drained at the top, Kozeny-Carman permeability, 1 s per step (the consolidation time of the 0.1 m
    element is milliseconds): the excess pore pressure stays below 1 % of the initial pore pressure and q/p' is
    the drained single element's (the biaxial demo's, same RVE and strain) within 1 % RMS to its peak plus 1 %
    strain (measured 0.43 %; to 3 %, 1.3 %: past the peak the two discretisations, 9 and 4 RVEs, part ways)."""
    ms = single_element(tmp_path / "d", 30, "--drained", "top", "--no-micro", "--no-reference")
    run_py(ROOT / "demos" / "single_element.py", "--out", tmp_path / "dry", "--steps", 30, "--strain-per-step", 1e-3,
           "--no-micro", "--no-reference")
    dry = read_csv(tmp_path / "dry" / "response.csv")
    assert np.abs(ms["excess_pore_pressure"]).max() < 0.01 * 1e5
    ratio = dry["q"] / dry["p"]
    window = -ms["axial_strain"] <= -dry["axial_strain"][int(np.argmax(ratio))] + 0.01 + 1e-9
    ms = {k: v[window] for k, v in ms.items()}
    ratio, dry_ratio = ms["q"] / ms["p"], np.interp(-ms["axial_strain"], -dry["axial_strain"], dry["q"] / dry["p"])
    rms = np.sqrt(np.mean((ratio - dry_ratio) ** 2)) / np.sqrt(np.mean(dry_ratio ** 2))
    assert rms < 0.01, rms


def test_saturated_fields_open_in_paraview(tmp_path, cache):
    """fields.xdmf of a u-p run: the pore pressure a nodal field, the excess pore pressure, Darcy flux and
    effective stress cell fields, one dataset per step that ParaView warps and colours; the nodal pore
    pressure's mean equals the response's area mean (computed by integration, not from the nodes)."""
    from conftest import fields_as_read
    out = tmp_path / "w"
    run_py(ROOT / "demos" / "undrained_biaxial.py", "--out", out, "--mesh", 1, 2, "--particles", 60, "--steps", 2,
           "--time-step", 2, "--rtol", 3e-2, "--no-reference", "--no-micro", timeout=600)
    ms, pv = fields_as_read(out / "fields.xdmf", "excess_pore_pressure")
    assert pv["reader_type"] == "vtkUnstructuredGrid" == pv["warped_type"] and pv["times"] == [0.0, 1.0, 2.0]
    assert set(pv["point_arrays"]) == {"displacement", "pore_pressure"}
    assert {"excess_pore_pressure", "darcy_flux", "stress", "porosity"} <= set(pv["cell_arrays"])
    t, point, cell = ms["steps"][-1]
    resp = read_csv(out / "response.csv")
    assert abs(point["pore_pressure"].mean() - resp["pore_pressure"][-1]) < 1e-3 * abs(resp["excess_pore_pressure"][-1])
    excess = cell["excess_pore_pressure"][0]
    assert abs(resp["excess_pore_pressure"][-1]) > 1e3 and cell["darcy_flux"][0].shape[1] == 3
    assert np.allclose(pv["range"], [excess.min(), excess.max()], rtol=1e-9, atol=1e-9)


def test_two_ranks_give_the_serial_saturated_response(tmp_path, cache):
    """The undrained demo with RVEs (1 x 2 elements, 18 RVEs of 60 discs, 2 steps) on 1 and 2 MPI ranks: the
    same response, pore pressure included, through the first step to 1e-8 (after it the DEM grows the other
    partition's round-off, as in the other scenes)."""
    rows = []
    for n in (1, 2):
        run_py(ROOT / "demos" / "undrained_biaxial.py", "--out", tmp_path / f"r{n}", "--mesh", 1, 2, "--particles", 60,
               "--steps", 2, "--time-step", 2, "--rtol", 3e-2, "--no-reference", "--no-micro", "--checkpoint-every", 0,
               mpi=n, timeout=600)
        rows.append(read_csv(tmp_path / f"r{n}" / "response.csv"))
    a, b = rows
    for col in ("axial_strain", "lateral_strain", "q", "p", "pore_pressure", "excess_pore_pressure", "iterations"):
        assert np.allclose(a[col][:2], b[col][:2], rtol=1e-8, atol=1e-9), col
    assert abs(a["excess_pore_pressure"][1]) > 1e3
