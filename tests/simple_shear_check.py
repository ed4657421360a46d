"""The simple-shear box's walls on the elastic test double, for tests/test_cyclic.py-style checks: a 3 x 2 mesh
under a top pressure the unstressed double must settle under (1 % vertical strain), then sheared in steps,
through the specimen's own control (coupling.scenes.simple_shear).  Prints one RESULT json: per step, the largest
distance of a side node's horizontal displacement from the straight wall through its hinge and its top corner,
the corners' horizontal displacement against the top platen's, both relative to the top's displacement, and
how far the sides' prescribed share of the top's increment at the top corners is from 1 (the top's own).
(A smooth rigid wall would also move a node sliding along it sideways; the sides' condition on u_x alone keeps
the walls straight to first order in the step: the wall gap.)"""
import json

import numpy as np
from mpi4py import MPI

from coupling.farms.elastic import ElasticFarm
from coupling.newton import NewtonOptions
from coupling.scenes.simple_shear import SimpleShearSpecimen
from coupling.solver import MultiscaleSolver

comm = MPI.COMM_WORLD
spec = SimpleShearSpecimen(nx=3, ny=2, pressure=1e5, shear_per_step=4e-3, amplitude=1e9)
solver = MultiscaleSolver(spec.mesh(comm), spec.boundaries(), lambda gps: ElasticFarm(gps, 1e7, 0.3), spec.dirichlet(),
                          spec.loads(), options=NewtonOptions(rtol=1e-10, utol=1e-10, max_iter=30),
                          log=lambda *a, **k: None, platens=spec.platens())
x0 = solver.msh.geometry.x.copy()
spec.accepted(solver, dict(step=0, **spec.response(solver)), solver.acc_dev)
gaps, corner_gaps, settlement, corner_profile = [], [], [], []
for k in range(1, 6):
    fraction, check = spec.control(solver)
    # the sides' share of the top's increment at the top corners as they are now (1: the same value as the top's)
    xc = solver.msh.geometry.x
    at_top = np.isclose(x0[:, 1], spec.height, atol=1e-9)
    at_side = np.isclose(x0[:, 0], 0.0, atol=1e-9) | np.isclose(x0[:, 0], spec.width, atol=1e-9)
    share = spec._wall_profile(xc[at_top & at_side].T)
    corner_profile.append(comm.allreduce(float(np.abs(share - 1.0).max(initial=0.0)), op=MPI.MAX))
    solver.step(fraction, check)
    spec.accepted(solver, dict(step=k, **spec.response(solver)), solver.acc_dev)
    u = solver.msh.geometry.x - x0
    x = solver.msh.geometry.x
    tol = 1e-9
    top = np.isclose(x0[:, 1], spec.height, atol=tol)
    gap, cgap = 0.0, 0.0
    for side in (0.0, spec.width):
        on = np.isclose(x0[:, 0], side, atol=tol)
        corner = on & top
        ux_c, y_c = (comm.allreduce(float(v[corner].sum()), op=MPI.SUM) / comm.allreduce(int(corner.sum()), op=MPI.SUM)
                     for v in (u[:, 0], x[:, 1]))
        ux_top = comm.allreduce(float(u[top, 0].sum()), op=MPI.SUM) / comm.allreduce(int(top.sum()), op=MPI.SUM)
        line = ux_c * x[on, 1] / y_c
        gap = max(gap, comm.allreduce(float(np.abs(u[on, 0] - line).max(initial=0.0)), op=MPI.MAX) / abs(ux_top))
        cgap = max(cgap, abs(ux_c - ux_top) / abs(ux_top))
    gaps.append(gap)
    corner_gaps.append(cgap)
    settlement.append(-spec.response(solver)["vertical_strain"])
solver.close()
if comm.rank == 0:
    print("RESULT " + json.dumps(dict(wall_gaps=gaps, corner_gaps=corner_gaps, settlement=settlement,
                                      corner_profile=corner_profile)))
