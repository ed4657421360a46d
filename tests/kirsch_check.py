"""Kirsch's plate with a circular hole: an inhomogeneous elastic closed-form check of the FEM side, serial or
under mpirun.

Usage: kirsch_check.py [H_HOLE [QDEGREE]]  (element size at the hole / hole radius, default 0.05; quadrature
degree, default 2: three Gauss points per triangle)

A quarter (x, y >= 0) of an infinite plane-strain plate with a hole of radius A (m) under the far-field
stress sigma_xx = S (Pa, tension positive), cut at x = L and y = L: six-node triangles from gmsh graded towards
the hole, quadratic (CG 2) displacements, the elastic test double without pre-stress, one load step.
Symmetry ux = 0 on x = 0 and uy = 0 on y = 0, the hole free, and on x = L and y = L both displacement
components prescribed to Kirsch's exact (plane strain) ones: the cut plate has the infinite plate's solution,
so the FE stresses converge to the closed form with no finite-size effect.  S / E = 1e-5: the solver's
geometric nonlinearity (updated Lagrangian) changes the stresses by that order relative to S.

Errors, in units of the peak 3S, against the closed form at the same points:
* ``hoop``: sigma_theta of the Gauss points in the ring a <= r <= a (1 + RING);
* ``edge``: sigma_theta of C eps(u_h) (interpolated into discontinuous quadratics) at 91 points of the hole's
  edge (theta = 0, 1, ..., 90 deg) against S (1 - 2 cos 2 theta); ``edge_peak``: its value at 90 deg (3S);
* ``axis``: sigma_xx of the Gauss points within AXIS_DEG of the y axis (there Kirsch's sigma_xx(x, y) is within
  ``axis_line.band_effect`` of the line formula sigma_xx(0, y) = S (1 + a^2/(2y^2) + 3a^4/(2y^4)));
* ``field``: every stress component at every Gauss point (max and rms);
``left_force``: the reaction (N/m) on x = 0 and -int_a^L sigma_xx(0, y) dy; ``disp_err``: max |u_h - u| over
max |u| at the dofs; ``ten_percent``: the errors against 1.1 x Kirsch.  Gauss points at their reference
(unmoved) coordinates.  Prints (rank 0) one JSON line ``RESULT {...}``, with the edge values and every Gauss
point's (original cell, point, sxx, syy, sxy) for comparing partitions.
"""
import json
import sys

import numpy as np

from mpi4py import MPI

from coupling.conditions import Dirichlet
from coupling.farms.elastic import ElasticFarm
from coupling.newton import NewtonOptions
from coupling.solver import MultiscaleSolver

comm = MPI.COMM_WORLD
H_HOLE = float(sys.argv[1]) if len(sys.argv) > 1 else 0.05
QDEGREE = int(sys.argv[2]) if len(sys.argv) > 2 else 2
A, L = 0.01, 0.08            # m: hole radius, plate size
E, NU = 1e7, 0.3             # Pa
S = 1e-5 * E                 # Pa, far-field sigma_xx
MU, KAPPA = E / (2 * (1 + NU)), 3 - 4 * NU  # plane strain
RING, AXIS_DEG = 0.1, 5.0
EDGE = 1e-4                  # the edge's stresses are taken at r = a (1 + EDGE), inside the six-node cells
TIGHT = NewtonOptions(rtol=1e-11, utol=1e-9, max_iter=40)


def kirsch_polar(r, t):
    """Kirsch's (sigma_rr, sigma_tt, sigma_rt) (Pa) at polar (r (m), theta from the x axis)."""
    q2, q4, c, s = (A / r) ** 2, (A / r) ** 4, np.cos(2 * t), np.sin(2 * t)
    srr = S / 2 * (1 - q2) + S / 2 * (1 - 4 * q2 + 3 * q4) * c
    stt = S / 2 * (1 + q2) - S / 2 * (1 + 3 * q4) * c
    srt = -S / 2 * (1 + 2 * q2 - 3 * q4) * s
    return srr, stt, srt


def kirsch_stress(x, y):
    """Kirsch's Cartesian (sigma_xx, sigma_yy, sigma_xy) (Pa) at (x, y) (m)."""
    r, t = np.hypot(x, y), np.arctan2(y, x)
    srr, stt, srt = kirsch_polar(r, t)
    c, s = np.cos(t), np.sin(t)
    return (srr * c * c + stt * s * s - 2 * srt * s * c, srr * s * s + stt * c * c + 2 * srt * s * c,
            (srr - stt) * s * c + srt * (c * c - s * s))


def kirsch_displacement(x, y):
    """Kirsch's plane-strain displacement (ux, uy) (m) at (x, y) (m), zero normal to the symmetry axes."""
    r, t = np.hypot(x, y), np.arctan2(y, x)
    q = A * A / r
    ur = S / (8 * MU) * (r * (KAPPA - 1) + 2 * q + 2 * (r + (KAPPA + 1) * q - q ** 2 / r) * np.cos(2 * t))
    ut = -S / (4 * MU) * (r + (KAPPA - 1) * q + q ** 2 / r) * np.sin(2 * t)
    return ur * np.cos(t) - ut * np.sin(t), ur * np.sin(t) + ut * np.cos(t)


def closed_form_consistency():
    """Largest |C eps(u) - sigma| / S of the closed forms at a few points (central differences of u)."""
    lam = E * NU / ((1 + NU) * (1 - 2 * NU))
    pts = np.array([(1.05 * A, 0.1 * A), (0.3 * A, 1.2 * A), (2 * A, 2 * A), (5 * A, 0.5 * A), (0.2 * A, 6 * A)])
    h, worst = 1e-6 * A, 0.0
    for x, y in pts:
        dx = (np.array(kirsch_displacement(x + h, y)) - np.array(kirsch_displacement(x - h, y))) / (2 * h)
        dy = (np.array(kirsch_displacement(x, y + h)) - np.array(kirsch_displacement(x, y - h))) / (2 * h)
        exx, eyy, gxy = dx[0], dy[1], dx[1] + dy[0]
        fe = np.array([lam * (exx + eyy) + 2 * MU * exx, lam * (exx + eyy) + 2 * MU * eyy, MU * gxy])
        worst = max(worst, float(np.abs(fe - np.array(kirsch_stress(x, y))).max() / S))
    return worst


def plate_model(gmsh, h_hole, h_far):
    """The quarter plate in the gmsh model (rank 0): six-node triangles graded from h_hole (m) at the hole to
    h_far (m); physical groups hole, bottom, right, top, left (curves) and plate."""
    geo = gmsh.model.geo
    c = geo.addPoint(0, 0, 0)
    p = [geo.addPoint(A, 0, 0), geo.addPoint(L, 0, 0), geo.addPoint(L, L, 0), geo.addPoint(0, L, 0),
         geo.addPoint(0, A, 0)]
    curves = {"bottom": geo.addLine(p[0], p[1]), "right": geo.addLine(p[1], p[2]), "top": geo.addLine(p[2], p[3]),
              "left": geo.addLine(p[3], p[4]), "hole": geo.addCircleArc(p[4], c, p[0])}
    surface = geo.addPlaneSurface([geo.addCurveLoop(list(curves.values()))])
    geo.synchronize()
    for name, curve in curves.items():
        gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, [curve]), name)
    gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, [surface]), "plate")
    field = gmsh.model.mesh.field
    dist = field.add("Distance")
    field.setNumbers(dist, "CurvesList", [curves["hole"]])
    field.setNumber(dist, "NumPointsPerCurve", 100)
    grade = field.add("Threshold")
    field.setNumber(grade, "InField", dist)
    field.setNumber(grade, "SizeMin", h_hole)
    field.setNumber(grade, "SizeMax", h_far)
    field.setNumber(grade, "DistMin", 0.0)
    field.setNumber(grade, "DistMax", 4 * A)
    field.setAsBackgroundMesh(grade)
    for opt in ("Mesh.MeshSizeExtendFromBoundary", "Mesh.MeshSizeFromPoints", "Mesh.MeshSizeFromCurvature"):
        gmsh.option.setNumber(opt, 0)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(2)


def plate_mesh():
    import gmsh
    from coupling.io import mesh_files
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        if comm.rank == 0:
            plate_model(gmsh, H_HOLE * A, 1.5 * A)
        return mesh_files.model_mesh(gmsh, comm, 2, ("hole", "bottom", "right", "top", "left"), degree=2)
    finally:
        gmsh.finalize()


def edge_hoop(msh, u):
    """sigma_theta (Pa) of C eps(u) on the reference mesh at r = a (1 + EDGE), theta = 0, 1, ..., 90 deg (rank 0;
    a point in several cells takes the cell of lowest original index, as on any partition); the angles (rad)."""
    import ufl
    from dolfinx import fem, geometry
    theta = np.radians(np.arange(91.0))
    r = A * (1 + EDGE)
    pts = np.column_stack([r * np.cos(theta), r * np.sin(theta), np.zeros_like(theta)])
    eps = ufl.sym(ufl.grad(u))
    lam = E * NU / ((1 + NU) * (1 - 2 * NU))
    W = fem.TensorFunctionSpace(msh, ("DG", 2))
    sig = fem.Function(W)
    sig.interpolate(fem.Expression(lam * ufl.tr(eps) * ufl.Identity(2) + 2 * MU * eps,
                                   W.element.interpolation_points()))
    n_own = msh.topology.index_map(2).size_local
    tree = geometry.BoundingBoxTree(msh, 2, np.arange(n_own, dtype=np.int32))
    cells = geometry.compute_colliding_cells(msh, geometry.compute_collisions(tree, pts), pts)
    rows = []
    for i in range(len(pts)):
        links = cells.links(i)
        if len(links):
            orig = msh.topology.original_cell_index[links]
            c = links[np.argmin(orig)]
            s = sig.eval(pts[i], np.array([c], dtype=np.int32)).reshape(2, 2)
            hoop = s[0, 0] * np.sin(theta[i]) ** 2 + s[1, 1] * np.cos(theta[i]) ** 2 - \
                2 * s[0, 1] * np.sin(theta[i]) * np.cos(theta[i])
            rows.append((i, orig.min(), hoop))
    rows = gathered(np.array(rows).reshape(-1, 3))
    if comm.rank != 0:
        return None, theta
    hoop = np.full(len(pts), np.nan)
    for i in np.unique(rows[:, 0]).astype(int):
        mine = rows[rows[:, 0] == i]
        hoop[i] = mine[np.argmin(mine[:, 1]), 2]
    return hoop, theta


def gathered(a):
    parts = comm.gather(np.asarray(a), root=0)
    return np.concatenate(parts) if comm.rank == 0 else None


def run():
    from dolfinx import fem
    msh, faces = plate_mesh()
    ux = lambda x: kirsch_displacement(x[0], x[1])[0]  # noqa: E731
    uy = lambda x: kirsch_displacement(x[0], x[1])[1]  # noqa: E731
    bcs = [Dirichlet("left", 0, 0.0), Dirichlet("bottom", 1, 0.0)]
    bcs += [Dirichlet(edge, i, 1.0, profile=f) for edge in ("right", "top") for i, f in ((0, ux), (1, uy))]
    solver = MultiscaleSolver(msh, faces, lambda gps: ElasticFarm(gps, E, NU), bcs, [], element=("CG", 2),
                              qdegree=QDEGREE, options=TIGHT, log=lambda *a, **k: None)
    exact_u = fem.Function(solver.V)
    exact_u.interpolate(lambda x: np.stack(kirsch_displacement(x[0], x[1])))
    xq = solver.q.coordinates()  # reference (unmoved) Gauss points
    x0 = msh.geometry.x.copy()
    rep = solver.step()
    n_own = solver.V.dofmap.index_map.size_local * 2
    du = np.abs(solver.u.x.array[:n_own] - exact_u.x.array[:n_own]).max(initial=0.0)
    u_scale = np.abs(exact_u.x.array[:n_own]).max(initial=0.0)
    disp_err = comm.allreduce(float(du), op=MPI.MAX) / comm.allreduce(float(u_scale), op=MPI.MAX)
    left_force = solver.boundary_force("left", 0)
    table = gathered(np.column_stack([solver.q.gps, xq, solver.stress_conv]))
    cells = comm.allreduce(solver.q.n_own, op=MPI.SUM)
    solver.close()
    msh.geometry.x[:] = x0  # back to the reference configuration (moved by u ~ 3e-5 a)
    edge, theta = edge_hoop(msh, solver.u)
    if comm.rank != 0:
        return None
    table = table[np.lexsort((table[:, 1], table[:, 0]))]
    x, y, sig = table[:, 2], table[:, 3], table[:, 4:7]
    r, t = np.hypot(x, y), np.arctan2(y, x)
    c, s = np.cos(t), np.sin(t)
    hoop = sig[:, 0] * s * s + sig[:, 1] * c * c - 2 * sig[:, 2] * s * c
    ring, axis = r <= A * (1 + RING), t >= np.radians(90 - AXIS_DEG)
    line = S * (1 + A ** 2 / (2 * y ** 2) + 3 * A ** 4 / (2 * y ** 4))  # Kirsch's sigma_xx(0, y)
    peak = int(np.argmax(sig[:, 0]))
    # the resultant of sigma_xx(0, y) over a < y < L, in closed form; the support pushes the body by -that
    resultant = S * ((L - A) + A * A / 2 * (1 / A - 1 / L) + A ** 4 / 2 * (1 / A ** 3 - 1 / L ** 3))

    def measures(f):
        """Largest errors (units 3S) of the stresses against f x Kirsch."""
        exact = f * np.column_stack(kirsch_stress(x, y))
        return dict(hoop=float(np.abs(hoop - f * kirsch_polar(r, t)[1])[ring].max() / (3 * S)),
                    edge=float(np.abs(edge - f * S * (1 - 2 * np.cos(2 * theta))).max() / (3 * S)),
                    axis=float(np.abs(sig[:, 0] - exact[:, 0])[axis].max() / (3 * S)),
                    field=float(np.abs(sig - exact).max() / (3 * S)),
                    field_rms=float(np.sqrt(np.mean((sig - exact) ** 2)) / (3 * S)))
    exact = np.column_stack(kirsch_stress(x, y))
    return dict(
        ranks=comm.size, cells=cells, nq=solver.q.nq, points=len(table), iterations=rep.iterations,
        residual=rep.residual, S=S, closed_form_consistency=closed_form_consistency(),
        ring_points=int(ring.sum()), axis_points=int(axis.sum()), edge_points=int(np.isfinite(edge).sum()),
        errors=measures(1.0),
        # the axis band against the line formula, and how far the closed form itself is from it in the band
        axis_line=dict(err=float(np.abs(sig[:, 0] - line)[axis].max() / (3 * S)),
                       band_effect=float(np.abs(exact[:, 0] - line)[axis].max() / (3 * S))),
        edge_peak=dict(measured=float(edge[-1]), exact=3 * S),
        peak=dict(sxx=float(sig[peak, 0]), kirsch=float(exact[peak, 0]), r_over_a=float(r[peak] / A),
                  theta_deg=float(np.degrees(t[peak]))),
        left_force=dict(measured=left_force, exact=-resultant),
        disp_err=disp_err,
        ten_percent=measures(1.1),  # the same measures against 1.1 x Kirsch: where a 10 % stress error lands
        edge=edge.tolist(),
        stresses=[[int(a), int(b), float(u), float(v), float(w)] for a, b, u, v, w in table[:, [0, 1, 4, 5, 6]]])


result = run()
if comm.rank == 0:
    print("RESULT " + json.dumps(result))
