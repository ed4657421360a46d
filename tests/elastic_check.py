"""FEM-side check run serially or under mpirun: the Newton loop on a linear elastic quadrature material.

Usage: elastic_check.py [FAMILY DEGREE QDEGREE] (default CG 1 2: Q1 with 2x2 Gauss points).
Prints (rank 0) a JSON line: iterations of one load step, max |du - du_UFL|, the
Gauss-point identities with their physical coordinates, and the top reaction.
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import ufl  # noqa: E402
from dolfinx import fem  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402,F401
from mpi4py import MPI  # noqa: E402

from coupling.farms import ElasticFarm  # noqa: E402
from coupling.quadrature import strain_voigt  # noqa: E402
from coupling.solver import MultiscaleSolver, NewtonOptions  # noqa: E402
from coupling.specimen import BiaxialSpecimen  # noqa: E402

comm = MPI.COMM_WORLD
family, degree, qdegree = (sys.argv[1], int(sys.argv[2]), int(sys.argv[3])) if len(sys.argv) > 3 else ("CG", 1, 2)
spec = BiaxialSpecimen(nx=4, ny=6, pressure=2e4, strain_per_step=1e-3)
solver = MultiscaleSolver(spec.mesh(comm), spec.boundaries(), lambda gps: ElasticFarm(gps, 1e7, 0.3),
                          spec.dirichlet(), spec.loads(), element=(family, degree), qdegree=qdegree,
                          options=NewtonOptions(), log=lambda *a, **k: None)
# the same problem written in UFL, solved on the same (initial) mesh
solver.set_dirichlet(1.0)
C = ufl.as_matrix(solver.farm.C.tolist())
V = solver.V
u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
n = ufl.FacetNormal(solver.msh)
ds, tag_of = solver.boundary_measure(["left", "right"])
L = sum(ufl.inner(-spec.pressure * n, v) * ds(tag_of[w]) for w in ("left", "right"))
ref = fem.petsc.LinearProblem(ufl.inner(ufl.dot(C, strain_voigt(u)), strain_voigt(v)) * solver.q.dx, L,
                              bcs=solver.bcs, petsc_options={"ksp_type": "preonly", "pc_type": "lu",
                                                             "pc_factor_mat_solver_type": "mumps"}).solve()
# physical coordinates of the owned Gauss points, to identify them across rank counts
xg = fem.Expression(ufl.SpatialCoordinate(solver.msh), solver.q.points).eval(solver.q.cells).reshape(-1, 2)
rep = solver.step()
n_own = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
err = comm.allreduce(float(np.abs(solver.du.x.array[:n_own] - ref.x.array[:n_own]).max()), op=MPI.MAX)
scale = comm.allreduce(float(np.abs(ref.x.array[:n_own]).max()), op=MPI.MAX)
gps = comm.gather(np.column_stack([solver.q.gps, xg]).tolist(), root=0)
top = solver.boundary_force("top", 1)
solver.close()
if comm.rank == 0:
    print("RESULT " + json.dumps(dict(iterations=rep.iterations, err=err, scale=scale, top=top, nq=solver.q.nq,
                                      gps=[g for part in gps for g in part])))
