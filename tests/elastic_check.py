"""FEM-side checks with the objective elastic test double, run serially or under mpirun.

Usage: elastic_check.py CHECK [FAMILY DEGREE QDEGREE]  (default CG 1 2: Q1 with 2x2 Gauss points)

* ``biaxial``: 3 steps of the homogeneous biaxial test (smooth platens, follower side pressure): the
  measured lateral strain and top force, and the Cauchy stress at every Gauss point (sxx = -p, syy, sxy = 0),
  against the closed form (below);
* ``rotation``: a pre-stressed block turned rigidly by 30 degrees in 10 steps (bottom edge prescribed,
  the other edges under their pressures, which turn with them): Cauchy stress, displacement, residuals;
* ``triaxial``: 3 steps of the homogeneous 3D triaxial test (a 2 x 2 x 3 box of hexahedra, smooth platens,
  follower pressure on the four sides): lateral strain, axial stress and the Cauchy stress at every Gauss
  point against the closed form ex = ey = -nu ez (Hencky), sxx = syy = -p, szz = -p + E ez, no shear;
* ``follow``: the eight-node (2D) and 20-node (3D) specimens' meshes moved by a quadratic displacement that
  bulges one side (u_x = a x y (H - y) / H^2; 3D: u_z = a z x (W - x) / W^2): the moved mesh's area (volume)
  against the closed form W H (1 + a / 6);
* ``cuts``: one step of 60 % compression, whose first iterate (max|dH| = 0.6) must fail and cut the step:
  the accumulated deviatoric strain against the sum over the two sub-steps;
* ``traction``: the retaining wall's mesh with nine-node (Lagrange) displacements under the elastic double's
  uniform pre-stress -p I, before any step: the x-force of the backfill on the wall (Measures.boundary_traction,
  the residual of the cells along the wall on its dofs) is the closed form p x the wall's length, while the
  whole reaction on the wall's dofs also holds the base cell's share at the foot (p x a sixth of its facet
  there; the demo's eight-node serendipity vertices take no share of a uniform traction: Basix's edge dofs are
  moments);
* ``undrained``: 3 steps of the saturated biaxial specimen (u-p solver, eight-node quadrilaterals, Q1 pore
  pressure, impermeable all round) on a 2 x 3 mesh: lateral strain, pore pressure (area mean and every
  pressure dof) and every Gauss point's effective stress against the undrained closed form of the
  homogeneous sample (:func:`undrained_closed_form`), whose skeleton and fluid stiffness are alike.

Closed form: the test double, pre-stressed to -p I, gives sigma = -p I + C log(U) along a coaxial path,
so with the side pressure p on the current faces the Hencky strains satisfy (lam + 2 mu) ex + lam ey = 0,
with ey = log(h / H), and syy = -p + lam ex + (lam + 2 mu) ey.
Prints (rank 0) one JSON line ``RESULT {...}`` of measured and expected values; the test asserts.
"""
import json
import sys

import numpy as np

from mpi4py import MPI

from coupling.farms.elastic import ElasticFarm
from coupling.conditions import Dirichlet, Pressure
from coupling.newton import NewtonOptions
from coupling.solver import MultiscaleSolver
from coupling.scenes.biaxial import BiaxialSpecimen
from coupling.specimen import rectangle_edges, rectangle_mesh

comm = MPI.COMM_WORLD
check = sys.argv[1]
family, degree, qdegree = (sys.argv[2], int(sys.argv[3]), int(sys.argv[4])) if len(sys.argv) > 4 else ("CG", 1, 2)
E, NU = 1e7, 0.3
LAM, MU = E * NU / ((1 + NU) * (1 - 2 * NU)), E / (2 * (1 + NU))
TIGHT = NewtonOptions(rtol=1e-11, utol=1e-9, max_iter=40)


def lateral_closed_form(ey, p):
    """Hencky lateral strain and Cauchy axial stress (Pa) of the homogeneous biaxial state with axial Hencky
    strain ey, from the isotropic pre-stress -p held by the side pressure p."""
    ex = -LAM * ey / (LAM + 2 * MU)
    return ex, -p + LAM * ex + (LAM + 2 * MU) * ey


def gauss_point_error(solver, exact):
    """Largest |stress - exact| (Pa) over every Gauss point (all ranks) and Voigt component of the converged
    Cauchy stress that the material holds: the homogeneous closed form ``exact`` (Voigt) is a pointwise
    statement that the boundary forces alone (resultants) do not make."""
    local = np.abs(solver.stress_conv - np.asarray(exact)).max(initial=0.0)
    return comm.allreduce(float(local), op=MPI.MAX)


def gathered(a):
    parts = comm.gather(np.asarray(a), root=0)
    return np.concatenate(parts).tolist() if comm.rank == 0 else None


def biaxial():
    spec = BiaxialSpecimen(nx=4, ny=6, pressure=2e4, strain_per_step=1e-3)
    solver = MultiscaleSolver(spec.mesh(comm), spec.boundaries(),
                              lambda gps: ElasticFarm(gps, E, NU, (-2e4, -2e4, 0.0)),
                              spec.dirichlet(), spec.loads(), element=(family, degree), qdegree=qdegree,
                              options=TIGHT, log=lambda *a, **k: None)
    rows = []
    for _ in range(3):
        rep = solver.step()
        r = spec.response(solver)
        ex, syy = lateral_closed_form(np.log(1 + r["axial_strain"]), spec.pressure)
        rows.append(dict(iterations=rep.iterations, residual=rep.residual, axial=r["axial_strain"],
                         lateral=r["lateral_strain"], lateral_exact=np.expm1(ex),
                         top=solver.boundary_force("top", 1), top_exact=syy * spec.width * np.exp(ex),
                         syy_exact=syy, gp_stress_err=gauss_point_error(solver, [-spec.pressure, syy, 0.0])))
    gps = gathered(np.column_stack([solver.q.gps, solver.q.coordinates()]))
    solver.close()
    return dict(rows=rows, nq=solver.q.nq, gps=gps)


def rotation():
    """Pre-stress diag(-p1, -p2) held by pressures p1 on the sides and p2 on the top; bottom turned rigidly."""
    W, H, p1, p2, steps, total = 0.05, 0.1, 2e5, 1e5, 10, np.radians(30.0)
    th = total / steps
    c, s = np.cos(th), np.sin(th)
    edges = rectangle_edges(W, H)
    bcs = [Dirichlet("bottom", 0, 1.0, profile=lambda x: (c - 1) * x[0] - s * x[1]),
           Dirichlet("bottom", 1, 1.0, profile=lambda x: s * x[0] + (c - 1) * x[1])]
    loads = [Pressure("left", p1), Pressure("right", p1), Pressure("top", p2)]
    solver = MultiscaleSolver(rectangle_mesh(comm, W, H, 2, 3), edges,
                              lambda gps: ElasticFarm(gps, E, NU, (-p1, -p2, 0.0)), bcs, loads,
                              element=(family, degree), qdegree=qdegree, options=TIGHT, log=lambda *a, **k: None)
    x0 = solver.msh.geometry.x[:, :2].copy()
    residuals = []
    for _ in range(steps):
        residuals.append(solver.step().residual)
    R = np.array([[np.cos(total), -np.sin(total)], [np.sin(total), np.cos(total)]])
    expected = R @ np.diag([-p1, -p2]) @ R.T
    sig = solver.stress_conv
    stress_err = np.abs(np.column_stack([sig[:, 0] - expected[0, 0], sig[:, 1] - expected[1, 1],
                                         sig[:, 2] - expected[0, 1]])).max(initial=0.0) / p1
    moved = solver.msh.geometry.x[:, :2]
    disp_err = np.abs(moved - x0 @ R.T).max(initial=0.0) / H
    # the bottom's reaction: the force the rotated pre-stress exerts on the turned bottom edge
    n_bottom = R @ np.array([0.0, -1.0])
    force = np.array([solver.boundary_force("bottom", i) for i in (0, 1)])
    force_exact = expected @ n_bottom * W
    solver.close()
    return dict(residuals=residuals, stress_err=comm.allreduce(stress_err, op=MPI.MAX),
                disp_err=comm.allreduce(disp_err, op=MPI.MAX), bottom_force=force.tolist(),
                bottom_force_exact=force_exact.tolist())


def cuts():
    """60 % compression in one step, no side pressure: the first iterate fails, the step is cut once."""
    spec = BiaxialSpecimen(nx=2, ny=2, pressure=0.0, strain_per_step=0.6)
    solver = MultiscaleSolver(spec.mesh(comm), spec.boundaries(), lambda gps: ElasticFarm(gps, E, NU),
                              spec.dirichlet(), [], element=(family, degree), qdegree=qdegree,
                              options=TIGHT, log=print if comm.rank == 0 else (lambda *a, **k: None))
    rep = solver.step()
    r = spec.response(solver)
    # closed form of the two sub-steps (heights 0.7 H and 0.4 H), small-strain deviatoric increments
    h = np.array([1.0, 0.7, 0.4])
    w = np.exp(-LAM / (LAM + 2 * MU) * np.log(h))
    expected = np.sum(np.abs((w[1:] / w[:-1] - 1) - (h[1:] / h[:-1] - 1)))
    acc = solver.acc_dev
    out = dict(cuts=rep.cuts, axial=r["axial_strain"], lateral=r["lateral_strain"], lateral_exact=w[-1] - 1,
               acc_dev_min=comm.allreduce(float(acc.min()), op=MPI.MIN),
               acc_dev_max=comm.allreduce(float(acc.max()), op=MPI.MAX), acc_dev_expected=float(expected),
               evaluations=solver.timing["iterations"])
    solver.close()
    return out


def undrained_closed_form(ey, p_total, p0, storage):
    """The homogeneous undrained biaxial state after each step of the axial Hencky strains ``ey`` (cumulative,
    one per step) from the effective pre-stress -(p_total - p0) I at pore pressure p0 (Pa), fluid storage
    ``storage`` = n / K_f (1/Pa): [(lateral Hencky strain ex, pore pressure p), ...].

    Each step k is one backward-Euler step of the fluid without flow (uniform p), S (p_k - p_(k-1)) + J_k - 1 = 0
    with J_k the step's area ratio, and the total lateral stress holds the side pressure on the current faces,
    sxx' - p = -p_total, with the double's sxx' = -(p_total - p0) + (lam + 2 mu) ex + lam ey: one scalar
    equation for ex per step (solved here by bisection, no FEM)."""
    from scipy.optimize import brentq
    out, ex_prev, ey_prev, p = [], 0.0, 0.0, p0
    for e in ey:
        def lateral(ex):
            area = np.exp(ex - ex_prev + e - ey_prev)
            return (LAM + 2 * MU) * ex + LAM * e - (p - (area - 1) / storage - p0)
        ex = brentq(lateral, -1.0 * abs(e) - 1e-3, 1.0 * abs(e) + 1e-3, xtol=1e-15, rtol=1e-15)
        p -= (np.exp(ex - ex_prev + e - ey_prev) - 1) / storage
        out.append((ex, p))
        ex_prev, ey_prev = ex, e
    return out


def undrained():
    from coupling.porous import PoreFluid
    from coupling.scenes.undrained import SaturatedBiaxialSpecimen
    p_total, p0, n, k_f = 2e5, 1e5, 0.3, 3e6  # K_f / n = 1e7 Pa, between lam and lam + 2 mu of the skeleton
    fluid = PoreFluid(pore_pressure=p0, bulk_modulus=k_f, permeability=1e-8, time_step=1.0, kozeny_carman=False,
                      porosity=n)
    spec = SaturatedBiaxialSpecimen(nx=2, ny=3, pressure=p_total, strain_per_step=1e-3, fluid=fluid)
    solver_class, extra = spec.solver
    s0 = -(p_total - p0)
    solver = solver_class(spec.mesh(comm), spec.boundaries(), lambda gps: ElasticFarm(gps, E, NU, (s0, s0, 0.0)),
                          spec.dirichlet(), spec.loads(), element=spec.element, qdegree=spec.qdegree,
                          options=NewtonOptions(rtol=1e-11, utol=1e-9, max_iter=40, predictor=False),
                          log=lambda *a, **k: None, **extra)
    measured = []
    for _ in range(3):
        rep = solver.step()
        r = spec.response(solver)
        pw = solver.p.x.array[: solver._owned_p]
        measured.append((rep, r, comm.allreduce(float(pw.max(initial=-np.inf)), op=MPI.MAX),
                         comm.allreduce(float(pw.min(initial=np.inf)), op=MPI.MIN),
                         solver.stress_conv.copy()))
    exact = undrained_closed_form([np.log(1 + r["axial_strain"]) for _, r, *_ in measured], p_total, p0, n / k_f)
    rows = []
    for (rep, r, p_max, p_min, stress), (ex, p) in zip(measured, exact):
        ey = np.log(1 + r["axial_strain"])
        sxx, syy = s0 + (LAM + 2 * MU) * ex + LAM * ey, s0 + LAM * ex + (LAM + 2 * MU) * ey
        gp = comm.allreduce(float(np.abs(stress - np.array([sxx, syy, 0.0])).max(initial=0.0)), op=MPI.MAX)
        rows.append(dict(iterations=rep.iterations, residual=rep.residual, axial=r["axial_strain"],
                         lateral=r["lateral_strain"], lateral_exact=float(np.expm1(ex)),
                         drained_lateral=float(np.expm1(-LAM * ey / (LAM + 2 * MU))),
                         pore_pressure=r["pore_pressure"], pore_pressure_max=p_max, pore_pressure_min=p_min,
                         pore_pressure_exact=float(p), gp_stress_err=gp))
    solver.close()
    return dict(rows=rows)


def triaxial():
    from coupling.scenes.triaxial import TriaxialSpecimen
    p = 2e4
    spec = TriaxialSpecimen(nx=2, ny=2, nz=3, pressure=p, strain_per_step=1e-3, rough=False,
                            element=(family, degree), qdegree=qdegree)
    solver = MultiscaleSolver(spec.mesh(comm), spec.boundaries(),
                              lambda gps: ElasticFarm(gps, E, NU, (-p, -p, -p, 0.0, 0.0, 0.0)),
                              spec.dirichlet(), spec.loads(), element=spec.element, qdegree=spec.qdegree,
                              options=TIGHT, log=lambda *a, **k: None)
    rows = []
    for _ in range(3):
        rep = solver.step()
        r = spec.response(solver)
        ez = np.log(1 + r["axial_strain"])
        rows.append(dict(iterations=rep.iterations, residual=rep.residual, axial=r["axial_strain"],
                         lateral=r["lateral_strain"], lateral_exact=np.expm1(-NU * ez),
                         szz=r["szz"], szz_exact=-p + E * ez,
                         volumetric=r["volumetric_strain"], volumetric_exact=np.expm1((1 - 2 * NU) * ez),
                         gp_stress_err=gauss_point_error(solver, [-p, -p, -p + E * ez, 0.0, 0.0, 0.0])))
    solver.close()
    return dict(rows=rows, nq=solver.q.nq, n=comm.allreduce(solver.q.n, op=MPI.SUM))


def follow():
    from dolfinx import fem
    from coupling.conditions import Boundaries
    from coupling.current_configuration import Configuration
    from coupling.scenes.retaining_wall import RetainingWallSpecimen
    from coupling.scenes.triaxial import TriaxialSpecimen
    a, out = 0.1, {}
    for name, spec in (("retaining_wall", RetainingWallSpecimen(nx=3, ny=2)),
                       ("triaxial_h20", TriaxialSpecimen(nx=2, ny=1, nz=2, element=("S", 2)))):
        msh = spec.mesh(comm)
        V = fem.VectorFunctionSpace(msh, spec.element)
        configuration = Configuration(V, Boundaries(msh, spec.boundaries()))
        du = fem.Function(V)
        if spec.dim == 2:
            W, H = spec.width, spec.height
            du.interpolate(lambda x: np.stack([a * x[0] * x[1] * (H - x[1]) / H ** 2, 0 * x[0]]))
            size = W * H
        else:
            W = spec.width
            du.interpolate(lambda x: np.stack([0 * x[0], 0 * x[0], a * x[2] * x[0] * (W - x[0]) / W ** 2]))
            size = spec.width * spec.depth * spec.height
        configuration.move(du)
        out[name] = dict(degree=msh.geometry.cmap.degree, measured=configuration.area(), exact=size * (1 + a / 6),
                         unmoved=size)
    return out


def traction():
    from coupling.scenes.retaining_wall import RetainingWallSpecimen, graded_rows
    p = 2e4
    spec = RetainingWallSpecimen(nx=4, ny=2)
    rows = graded_rows(np.linspace(0, spec.height, spec.ny + 1), spec.height, spec.base_height, spec.ny)
    foot = int(np.argmin(np.abs(rows - spec.base_height)))  # the row at the wall's foot
    solver = MultiscaleSolver(spec.mesh(comm), spec.boundaries(), lambda gps: ElasticFarm(gps, E, NU, (-p, -p, 0.0)),
                              spec.dirichlet(), spec.loads(), element=("CG", 2), qdegree=3,
                              options=TIGHT, log=lambda *a, **k: None)
    out = dict(traction=solver.boundary_traction("wall", 0), reaction=solver.boundary_reaction("wall", 0),
               exact=-p * solver.boundary_length("wall"), length=solver.boundary_length("wall"),
               base_facet=float(rows[foot] - rows[foot - 1]))
    solver.close()
    return out


result = {"follow": follow, "traction": traction, "biaxial": biaxial, "rotation": rotation, "cuts": cuts, "triaxial": triaxial,
          "undrained": undrained}[check]()
if comm.rank == 0:
    print("RESULT " + json.dumps(result))
