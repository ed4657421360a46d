"""Cyclic simple shear (issue 8): stress-controlled reversals, constant-volume mean-stress decay, the stress-controlled
single element against the pure-DEM cyclic test of the same RVE, the liquefaction flag of a hand-made history, and
the cyclic control's solves on the elastic double against its material-point response."""
import json

import numpy as np
import pytest

from conftest import ROOT, run_py
from yade_rve.file_io import read_csv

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
def test_constant_volume_run_turns_on_the_amplitude_and_mean_stress_falls(tmp_path, cache):
    out = tmp_path / "cv"
    run_py(DEMO, "--out", out, "--mesh", 2, 2, "--constant-volume", "--strain-amplitude", 0.02, "--cycles", 2,
           "--strain-per-step", 4e-3, "--no-micro", timeout=900)
    r = read_csv(out / "response.csv")
    turns = np.where(np.diff(r["reversals"]) > 0)[0] + 1
    assert len(turns) == 4
    assert np.allclose(np.abs(r["shear_strain"][turns]), 0.02, atol=1e-9)   # exactly on the amplitude
    p_turn = r["p"][turns]
    # cycle by cycle, the mean stress at the same turning point is lower (contractive loose packing)
    assert p_turn[2] < p_turn[0] and p_turn[3] < p_turn[1] and r["p"][-1] < 0.9 * r["p"][0], p_turn
    # (the top's vertical strain is its Dirichlet condition's, nothing to check; the liquefied flag is checked on a
    # hand-made history below instead of its rule being restated on this run's columns, whose p stays above 5 %)


@pytest.mark.slow
def test_single_element_stress_controlled_cyclic_agrees_with_pure_dem(tmp_path, cache):
    """Stress-controlled, one cycle to +-20 kPa on one element: its top is free vertically under the normal pressure
    (a rigid platen), so the FEM has to find the vertical displacement at which the RVEs carry that pressure, the
    cycle's dilatancy.  Against the pure-DEM test of the same RVE, whose servo holds syy instead: the shear stress at
    equal accumulated shear strain and the vertical strain must agree as closely as two pure-DEM runs agree that
    differ only in the DEM rate (1e-5 and 9e-6 per step), plus 1 % of the amplitude or of the reference's
    vertical-strain range.  (Measured: shear stress RMS 3.2 % against 3.6 % between the pure-DEM runs; vertical
    strain RMS 6e-5 against 2.5e-4, range 1.6e-3.  The top held instead, 7.9e-4 off.  The normal stress is not
    compared: the FEM's is the pressure at convergence, the reference's its servo's.)"""
    from coupling.comparisons.simple_shear import cyclic_deviations, path_length
    from coupling.rve_files import prepared_rve
    out = tmp_path / "se"
    run_py(DEMO, "--out", out, "--single-element", "--amplitude", 2e4, "--cycles", 1, "--strain-per-step", 2e-3,
           "--no-micro", timeout=900)
    ms, ref = read_csv(out / "response.csv"), read_csv(out / "reference.csv")
    alt_dir = tmp_path / "alt"
    run_py("-m", "yade_rve", "reference", "--rve", prepared_rve(100, 1e5, 1, loose=True), "--test",
           "cyclic-simple-shear", "--amplitude", 2e4, "--cycles", 1, "--strain-per-step", 9e-6, "--out", alt_dir)
    alt = read_csv(alt_dir / "response.csv")
    alt = dict(shear_strain=alt["shear_strain"], shear_stress=alt["sxy"], normal_stress=alt["syy"],
               reversals=2 * alt["cycle"], vertical_strain=alt["axial_strain"])
    dev, yard = cyclic_deviations(ms, ref, 2e4), cyclic_deviations(alt, ref, 2e4)
    assert dev["turning_points"] == 2 and ms["reversals"][-1] == 2, dev
    assert dev["tau_rms"] <= 1.5 * yard["tau_rms"] + 0.01, (dev, yard)

    def vertical_rms(run):  # the vertical strain against the reference's at equal accumulated shear strain
        lam, lam_ref = path_length(run["shear_strain"]), path_length(ref["shear_strain"])
        keep = lam <= lam_ref[-1] + 1e-12
        gap = run["vertical_strain"][keep] - np.interp(lam[keep], lam_ref, ref["axial_strain"])
        return float(np.sqrt(np.mean(gap ** 2)))
    dilatancy = float(np.ptp(ref["axial_strain"]))
    assert dilatancy > 1e-3  # the cycle dilates the packing measurably
    assert vertical_rms(ms) <= 1.5 * vertical_rms(alt) + 0.01 * dilatancy, (vertical_rms(ms), vertical_rms(alt))


def test_liquefied_flag_is_set_by_the_first_step_below_five_percent_and_kept():
    """The flag of a hand-made mean-stress history (p0 = 100 kPa): 5 kPa exactly is not below 5 %, 4.9 kPa is,
    and the flag stays set when p recovers; a resumed run finds the same step from its rows."""
    from coupling.scenes.simple_shear import SimpleShearSpecimen
    spec = SimpleShearSpecimen(constant_volume=True, amplitude=0.02)
    history = [1e5, 6e4, 5e3, 4.9e3, 2e4, 1e3]
    rows, lines = [], []
    for k, p in enumerate(history):
        row = dict(step=k, shear_strain=0.001 * k, shear_stress=0.0, normal_stress=-1e5, p=p)
        spec.accepted(None, row, None)
        rows.append(row)
        lines.append(spec.summary(row))  # the run's progress line of the step
    assert [row["liquefied"] for row in rows] == [0, 0, 0, 1, 1, 1]
    assert ["liquefied since step 3" in line for line in lines] == [False, False, False, True, True, True], lines
    resumed = SimpleShearSpecimen(constant_volume=True, amplitude=0.02)
    resumed.restore(rows[:5], None)
    assert resumed.liquefied_at == 3


def test_cyclic_simple_shear_of_the_elastic_double_finds_the_interior_nodes():
    """Two constant-volume cycles of 2 % in steps of 0.3 % (the control shortens the step that reaches each turn,
    onto the amplitude) on a 3 x 3 mesh of the objective elastic double, pre-stressed to -p I, the side walls
    holding the vertical as well:
    every boundary node follows the homogeneous simple shear, the four interior nodes are free and start each step
    at rest (no predictor), so the solver has to find their equilibrium.  Against the material-point response of
    the same law under F = [[1, dgamma], [0, 1]] per step (scipy's polar decomposition and matrix logarithm, no
    FEM): the interior nodes on the homogeneous field to 1e-12 H, every Gauss point's Cauchy stress and the top's
    shear and normal stress (its reactions over its width) to 1e-9 p; the turns exactly at +-2 %.  (The turns'
    normal stresses differ from the small-strain answer -p by 0.8 %: the rotation of the stress counts.)"""
    from mpi4py import MPI
    from scipy.linalg import logm, polar
    from coupling.conditions import Dirichlet
    from coupling.farms.elastic import ElasticFarm
    from coupling.newton import NewtonOptions
    from coupling.scenes.simple_shear import SimpleShearSpecimen
    from coupling.solver import MultiscaleSolver
    young, nu, p = 1e7, 0.3, 1e5
    spec = SimpleShearSpecimen(nx=3, ny=3, pressure=p, amplitude=0.02, cycles=2, shear_per_step=3e-3,
                               constant_volume=True)
    bcs = spec.dirichlet() + [Dirichlet("sides", 1, 0.0)]
    solver = MultiscaleSolver(spec.mesh(MPI.COMM_SELF), spec.boundaries(),
                              lambda gps: ElasticFarm(gps, young, nu, (-p, -p, 0.0)), bcs, spec.loads(),
                              element=spec.element, qdegree=spec.qdegree, platens=spec.platens(),
                              options=NewtonOptions(rtol=1e-11, utol=1e-9, max_iter=40, predictor=False),
                              log=lambda *a, **k: None)
    x0 = solver.msh.geometry.x[:, :2].copy()
    w, h = spec.width, spec.height
    interior = (x0[:, 0] > 1e-9 * w) & (x0[:, 0] < w * (1 - 1e-9)) & (x0[:, 1] > 1e-9 * h) & (x0[:, 1] < h * (1 - 1e-9))
    assert interior.sum() == 4
    lam, mu = young * nu / ((1 + nu) * (1 - 2 * nu)), young / (2 * (1 + nu))
    stiffness = np.array([[lam + 2 * mu, lam, 0.0], [lam, lam + 2 * mu, 0.0], [0.0, 0.0, mu]])
    sigma = -p * np.eye(2)  # the material point's Cauchy stress
    rows = [dict(step=0, **spec.response(solver))]
    spec.accepted(solver, rows[0], solver.acc_dev)
    k = 0
    while not spec.finished(k, 1000):
        k += 1
        fraction, check = spec.control(solver)
        rep = solver.step(fraction, check)
        row = dict(step=k, **spec.response(solver))
        spec.accepted(solver, row, solver.acc_dev)
        rows.append(row)
        assert rep.cuts == 0 and rep.iterations >= 1 and rep.residual < 1e-10, (k, rep)
        gamma, dgamma = row["shear_strain"], row["shear_strain"] - rows[-2]["shear_strain"]
        rotation, stretch = polar(np.array([[1.0, dgamma], [0.0, 1.0]]))
        e = np.real(logm(stretch))
        ds = stiffness @ np.array([e[0, 0], e[1, 1], 2 * e[0, 1]])
        sigma = rotation @ (sigma + np.array([[ds[0], ds[2]], [ds[2], ds[1]]])) @ rotation.T
        exact = np.array([sigma[0, 0], sigma[1, 1], sigma[0, 1]])
        moved = solver.msh.geometry.x[interior, :2] - x0[interior]
        assert np.abs(moved - np.column_stack([gamma * x0[interior, 1], 0 * moved[:, 1]])).max() < 1e-12 * h, k
        assert np.abs(solver.stress_conv - exact).max() < 1e-9 * p, (k, solver.stress_conv[0], exact)
        assert abs(row["shear_stress"] - exact[2]) < 1e-9 * p and abs(row["normal_stress"] - exact[1]) < 1e-9 * p
        row["exact_syy"] = exact[1]
    solver.close()
    turns = np.where(np.diff([r["reversals"] for r in rows]) > 0)[0] + 1
    assert len(turns) == 4 and k == turns[-1], (turns, k)
    g = np.array([r["shear_strain"] for r in rows])
    assert np.allclose(g[turns], [0.02, -0.02, 0.02, -0.02], rtol=0, atol=1e-12), g[turns]
    assert all(abs(rows[t]["exact_syy"] + p) > 5e-3 * p for t in turns)


@pytest.mark.parametrize("opts,name", [(["--cycles", "0"], "--cycles"), (["--amplitude", "-3e4"], "--amplitude"),
                                       (["--constant-volume", "--strain-amplitude", "0"], "--strain-amplitude"),
                                       (["--mesh", "0", "2"], "--mesh")])
def test_bad_cyclic_options_exit_2_naming_the_input(tmp_path, opts, name):
    import subprocess
    from conftest import ENV, PY
    p = subprocess.run([PY, str(DEMO), "--out", str(tmp_path / "o"), *opts], capture_output=True, text=True,
                       env=ENV, timeout=120)
    assert p.returncode == 2 and name in p.stderr and not (tmp_path / "o").exists(), p.stderr
