"""Cavity inflation (issue 9): the quarter-annulus mesh, the Lame solution, a short multiscale run."""
import numpy as np
import pytest
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from conftest import ROOT, check_one_dataset_per_step, run_py

R_IN, R_OUT = 0.015, 0.15


def area(msh):
    from dolfinx import fem
    return fem.assemble_scalar(fem.form(fem.Constant(msh, PETSc.ScalarType(1.0)) * ufl.dx(domain=msh)))


def test_mesh_radii_area_element_type_and_tags():
    from dolfinx import mesh as dmesh
    from coupling.scenes.cavity import CavitySpecimen, quarter_annulus
    exact = np.pi / 4 * (R_OUT ** 2 - R_IN ** 2)
    errors = {}
    for n in (8, 16):
        msh = quarter_annulus(MPI.COMM_WORLD, R_IN, R_OUT, nr=n, nt=n)
        assert msh.topology.cell_type == dmesh.CellType.quadrilateral
        assert msh.geometry.cmap.degree == 2 and msh.geometry.dofmap.links(0).size == 9  # nine-node cells
        r = np.hypot(*msh.geometry.x[:, :2].T)
        assert abs(r.min() - R_IN) < 1e-12 * R_OUT and abs(r.max() - R_OUT) < 1e-12 * R_OUT
        errors[n] = abs(area(msh) / exact - 1)
    # nodes on the circles: the quadratic arcs converge at fourth order; 1e-6 from 16 elements around
    assert errors[16] < 1e-6, errors
    assert errors[8] / errors[16] > 12, errors
    spec = CavitySpecimen(nr=6, nt=5)
    msh = spec.mesh(MPI.COMM_WORLD)
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    counts = {name: len(dmesh.locate_entities_boundary(msh, tdim - 1, m)) for name, m in spec.boundaries().items()}
    assert counts == {"inner": 5, "outer": 5, "left": 6, "bottom": 6}
    # graded towards the cavity: radial sizes grow outwards, first ring thinnest
    from coupling.scenes.cavity import ring_radii
    for grading in (None, 5.0):
        radii = ring_radii(R_IN, R_OUT, 6, grading)
        sizes = np.diff(radii)
        assert abs(radii[0] - R_IN) < 1e-15 and abs(radii[-1] - R_OUT) < 1e-15 and np.all(np.diff(sizes) > 0)
    assert np.isclose(np.diff(ring_radii(R_IN, R_OUT, 6, 5.0))[-1] / np.diff(ring_radii(R_IN, R_OUT, 6, 5.0))[0], 5)


@pytest.mark.parametrize("element,qdegree", [(("S", 2), 2), (("CG", 2), 4)])
def test_elastic_solver_reproduces_lame(element, qdegree):
    from coupling.scenes.cavity import CavitySpecimen
    from coupling.comparisons.cavity import lame_radial_displacement
    from coupling.farms.elastic import ElasticFarm
    from coupling.solver import MultiscaleSolver
    young, nu, u_c = 1e7, 0.3, 1e-4
    spec = CavitySpecimen(nr=8, nt=8, inflation=u_c, steps=1, element=element, qdegree=qdegree)
    solver = MultiscaleSolver(spec.mesh(MPI.COMM_WORLD), spec.boundaries(), lambda g: ElasticFarm(g, young, nu),
                              spec.dirichlet(), spec.loads(), element=spec.element, qdegree=spec.qdegree,
                              log=lambda *a, **k: None)
    x0 = solver.msh.geometry.x[:, :2].copy()
    rep = solver.step()
    # geometrically nonlinear (first Piola stress, follower pressure) with the small-strain tangent: a few
    # iterations, each contracting the error by about the strain (~1e-2)
    assert rep.iterations <= 3 and rep.residual < 1e-3
    d = solver.configuration.nodal_values(solver.u)
    r = np.hypot(*x0.T)
    ur = np.sum(d * x0, axis=1) / r
    exact = lame_radial_displacement(r, R_IN, R_OUT, u_c, spec.pressure, young, nu)
    err = np.max(np.abs(ur - exact)) / np.max(np.abs(exact))
    hoop = np.max(np.abs(d[:, 1] * x0[:, 0] - d[:, 0] * x0[:, 1]) / r) / np.max(np.abs(exact))
    assert err < 0.01 and hoop < 0.01, (err, hoop)
    # the cavity pressure from virtual work equals the Lame radial stress at the cavity
    lam, mu = young * nu / ((1 + nu) * (1 - 2 * nu)), young / (2 * (1 + nu))
    h = 1e-7
    dudr = (lame_radial_displacement(R_IN + h, R_IN, R_OUT, u_c, spec.pressure, young, nu) -
            lame_radial_displacement(R_IN - h, R_IN, R_OUT, u_c, spec.pressure, young, nu)) / (2 * h)
    srr = (lam + 2 * mu) * dudr + lam * u_c / R_IN
    resp = spec.response(solver)
    assert abs(resp["cavity_pressure"] - (-srr)) < 0.02 * abs(srr), (resp, srr)
    # the localisation indicator, the largest ring ratio of max / median deviatoric increment: 1 for the Lame
    # solution, whose increments depend on the radius alone (Gauss points grouped otherwise, e.g. by their other
    # reference coordinate, mix radii: 1.16 and 1.24 here); a step with the same increments but one Gauss
    # point's tripled: 3, the flag set from that step; a diffuse step after it: 1 again, the flag kept
    first_ring = np.flatnonzero(solver.q.gps[:, 0] // spec.nt == 0)
    inc = solver.acc_dev.copy()
    tripled = inc.copy()
    tripled[first_ring[0]] *= 3
    rows = []
    for k, acc in enumerate((inc, inc + tripled, 2 * inc + tripled), start=1):
        rows.append(dict(step=k, inflation=0.0, differential_pressure=0.0))
        spec.accepted(solver, rows[-1], acc)
        rows[-1]["line"] = spec.summary(rows[-1])
    assert np.allclose([r["localisation_ratio"] for r in rows], [1, 3, 1], rtol=0, atol=1e-3), rows
    assert [r["localised"] for r in rows] == [0, 1, 1], rows
    assert ["localised since step 2" in r["line"] for r in rows] == [False, True, True], rows
    solver.close()


@pytest.mark.slow
def test_short_multiscale_cavity_run(tmp_path, cache):
    from yade_rve.file_io import read_csv
    out = tmp_path / "cavity"
    run_py(ROOT / "demos" / "cavity_inflation.py", "--out", out, "--mesh", 2, 2, "--particles", 60,
           "--steps", 3, "--inflation", 0.0006, timeout=900)
    r = read_csv(out / "response.csv")
    ratio = r["localisation_ratio"]
    assert ratio[0] == 1.0 and np.all(np.isfinite(ratio)) and np.all(ratio >= 1.0)
    # (the localisation flag is checked against hand-made fields in test_elastic_solver_reproduces_lame)
    # starts at the outer pressure (differential zero) and rises as the cavity is pushed out
    assert abs(r["differential_pressure"][0]) < 0.02 * 1e5
    assert np.all(np.diff(r["differential_pressure"]) > 0) and r["differential_pressure"][-1] > 0.05e5
    assert np.allclose(r["inflation"], np.arange(4) * 0.0002, atol=2e-6)
    check_one_dataset_per_step(out / "fields.xdmf", "quad9", 4, [0.0, 1.0, 2.0, 3.0])  # nine-node cells


@pytest.mark.parametrize("opts,name", [(["--inflation", "0"], "--inflation"), (["--grading", "-2"], "--grading"),
                                       (["--mesh", "3", "0"], "--mesh"), (["--steps", "0"], "--steps")])
def test_bad_cavity_options_exit_2_naming_the_input(tmp_path, opts, name):
    import subprocess
    from conftest import ENV, PY
    p = subprocess.run([PY, str(ROOT / "demos" / "cavity_inflation.py"), "--out", str(tmp_path / "o"), *opts],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 2 and name in p.stderr and not (tmp_path / "o").exists(), p.stderr


@pytest.mark.slow
def test_two_ranks_give_the_serial_cavity_response(tmp_path, cache):
    """Nine-node geometry with serendipity dofs, partitioned over 2 MPI ranks: the serial response."""
    from yade_rve.file_io import read_csv
    opts = ("--mesh", 2, 2, "--particles", 60, "--steps", 2, "--inflation", 0.0004, "--workers", 1, "--no-micro")
    for name, mpi in (("serial", 0), ("ranks2", 2)):
        run_py(ROOT / "demos" / "cavity_inflation.py", "--out", tmp_path / name, *opts, mpi=mpi, timeout=900)
    a, b = read_csv(tmp_path / "serial" / "response.csv"), read_csv(tmp_path / "ranks2" / "response.csv")
    assert list(a["iterations"]) == list(b["iterations"])
    # The partitioned solve differs from the serial one at round-off (cavity pressure 1e-15 at step 0), and
    # the DEM multiplies such differences by about 1e3 per load step (measured 1.4e-11 after step 1 and
    # 1.1e-8 after step 2; 9e-12 and 5.1e-9 with the previous version's RVE code): the 1e-8 holds
    # through step 1, step 2 is held to 1e-6.
    for col in ("cavity_pressure", "differential_pressure", "void_ratio", "coordination"):
        assert np.allclose(a[col][:2], b[col][:2], rtol=1e-8, atol=1e-12), col
        assert np.allclose(a[col], b[col], rtol=1e-6, atol=1e-12), col
    # the ring ratio divides small strain increments (one step minus the last): round-off of the partitioned
    # gradients shows there at 1e-8 (measured 1.7e-8), so it is held to 1e-6
    assert np.allclose(a["localisation_ratio"], b["localisation_ratio"], rtol=1e-6)
