"""Saturated granular media: the u-p (Biot) problem on the multiscale solver, with the RVEs' effective stress.

Unknowns per load (time) step: the displacement increment du (the mechanics' space, e.g. eight-node
serendipity) and the pore-pressure increment dp (continuous P1/Q1: one order lower, the Taylor-Hood-like
pair that is stable in the undrained limit, as the authors' Q8/Q4).  Pore pressure p is positive in
compression; the total stress is sigma' - p I (tension positive, sigma' the RVEs' effective stress).  On the
configuration at the start of the step (updated Lagrangian), with F = I + grad du, J = det F:

    momentum:  int P' : grad v  -  int p J F^-T : grad v  =  loads                    (N/m)
    fluid:     int q [ S dp + (J - 1) ]  +  dt int kappa grad p . grad q  =  0        (m^2 per unit thickness)

backward Euler in time (step ``dt``, s), storage S = n / K_f (1/Pa), Darcy conductivity kappa = k / mu
(m^2 / (Pa s)); Kozeny-Carman: kappa = kappa0 n^3 / (1 - n)^2 with n = e / (1 + e) the porosity of each
Gauss point's RVE (2D: of the discs' section), updated after every step; kappa0 = d^2 / (180 mu) is the
authors' prefactor (d = 1 mm, mu = 8.9e-4 Pa s).  Boundaries are impermeable unless named drained (p held
at its initial value there).  The system is solved monolithically: one Newton loop (coupling.newton) on
(du, dp), each iteration one evaluation of the RVEs, the Jacobian with the RVE tangent, MUMPS on the block
matrix.  Convergence: the larger of the force residual (relative to the force scale) and the fluid
residual (relative to the largest of its three terms).
"""
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
import dolfinx.fem.petsc  # noqa: F401 (fem.petsc)
from dolfinx.cpp.la.petsc import get_local_vectors, scatter_local_vectors
from mpi4py import MPI
from petsc4py import PETSc

from coupling.solver import MultiscaleSolver

KOZENY_CARMAN_PREFACTOR = 1e-3 ** 2 / (180 * 8.9e-4)  # m^2/(Pa s): d = 1 mm, water's viscosity (the authors')


@dataclass
class PoreFluid:
    """The pore fluid and its boundary conditions (SI; pressures compression positive)."""
    pore_pressure: float = 1e5           # Pa, initial (and held on drained boundaries)
    bulk_modulus: float = 2.2e9          # Pa, K_f
    permeability: float = KOZENY_CARMAN_PREFACTOR  # m^2/(Pa s): kappa0 (Kozeny-Carman) or kappa (constant)
    time_step: float = 0.1               # s
    drained: tuple = ()                  # boundary names where p is held at pore_pressure
    kozeny_carman: bool = True           # kappa from each RVE's porosity; False: kappa = permeability
    porosity: float = None               # fixed porosity for S and kappa (a material without micro state)

    def problems(self, boundaries):
        """Messages naming what is wrong (empty when nothing is): non-positive moduli, permeability or time
        step, a drained boundary that the problem does not have."""
        out = [f"{option} must be positive, got {getattr(self, name)}"
               for name, option in (("bulk_modulus", "--fluid-modulus"), ("time_step", "--time-step"))
               if not getattr(self, name) > 0]
        if not self.permeability > 0:
            out.append(f"--permeability must be positive, got {self.permeability}")
        if self.pore_pressure < 0:
            out.append(f"--pore-pressure must be >= 0, got {self.pore_pressure}")
        out += [f"--drained {name}: no such boundary (the problem has {', '.join(sorted(boundaries))})"
                for name in self.drained if name not in boundaries]
        return out


def porosity(void_ratio):
    """n = e / (1 + e)."""
    e = np.asarray(void_ratio, dtype=float)
    return e / (1 + e)


def conductivity(fluid, n):
    """Darcy conductivity k / mu (m^2 / (Pa s)) at porosities ``n``."""
    n = np.asarray(n, dtype=float)
    if not fluid.kozeny_carman:
        return np.full(n.shape, fluid.permeability)
    return fluid.permeability * n ** 3 / (1 - n) ** 2


class PoroSolver(MultiscaleSolver):
    """The multiscale problem of :class:`coupling.solver.MultiscaleSolver` with the pore fluid ``fluid``
    (:class:`PoreFluid`): the same RVE farms, Newton loop, measures and outputs, plus the pore pressure."""

    def __init__(self, *args, fluid=None, **kwargs):
        self.fluid = fluid or PoreFluid()
        self.time = 0.0  # s, the time integrated by the accepted (sub)steps
        super().__init__(*args, **kwargs)
        self._block_problem()

    # -- the pore pressure's part of the forms (called by MultiscaleSolver.__init__) -----------------
    def extra_residual(self):
        msh, q = self.V.mesh, self.q
        self.Q = fem.FunctionSpace(msh, ("CG", 1))
        self.p = fem.Function(self.Q, name="pore_pressure")      # converged, Pa
        self.p.x.array[:] = self.fluid.pore_pressure
        self.dp, self.ddp = fem.Function(self.Q, name="pore_pressure_increment"), fem.Function(self.Q)
        self.dp_prev = self.dp_prev2 = None  # the last two converged pore-pressure increments (the predictor)
        scalar = fem.FunctionSpace(msh, ufl.FiniteElement("Quadrature", msh.ufl_cell(), degree=q.degree,
                                                          quad_scheme="default"))
        self.storage, self.kappa = fem.Function(scalar), fem.Function(scalar)
        self.dt = fem.Constant(msh, PETSc.ScalarType(self.fluid.time_step))
        n0 = np.full(q.n, self.fluid.porosity if self.fluid.porosity is not None else 0.0)
        self._set_porosity(n0)
        v = ufl.TestFunction(self.V)
        F = ufl.Identity(msh.geometry.dim) + ufl.grad(self.du)
        self._J = ufl.det(F)
        p_total = self.p + self.dp
        self._pore_term = -p_total * self._J * ufl.inner(ufl.inv(F).T, ufl.grad(v)) * q.dx
        return self._pore_term

    def _set_porosity(self, n):
        """Storage n / K_f and conductivity of the Gauss points at porosities ``n`` (owned, (q.n,))."""
        n = np.asarray(n, dtype=float)
        self.porosity_gp = n
        for f, values in ((self.storage, n / self.fluid.bulk_modulus), (self.kappa, conductivity(self.fluid, n))):
            f.x.array[: self.q.n] = values
            f.x.scatter_forward()

    def _block_problem(self):
        """Compile the fluid's forms and the block Jacobian; set up the block vectors and the solver."""
        q, dx = ufl.TestFunction(self.Q), self.q.dx
        w, r = ufl.TrialFunction(self.V), ufl.TrialFunction(self.Q)
        p_total = self.p + self.dp
        fluid = (q * (self.storage * self.dp + (self._J - 1)) * dx
                 + self.dt * self.kappa * ufl.inner(ufl.grad(p_total), ufl.grad(q)) * dx)
        self._fluid_terms = [fem.form(q * self.storage * self.dp * dx), fem.form(q * (self._J - 1) * dx),
                             fem.form(self.dt * self.kappa * ufl.inner(ufl.grad(p_total), ufl.grad(q)) * dx)]
        self.a_block = [[self.forms.jacobian, fem.form(ufl.derivative(self._pore_term, self.dp, r))],
                        [fem.form(ufl.derivative(fluid, self.du, w)), fem.form(ufl.derivative(fluid, self.dp, r))]]
        self.L_block = [self.forms.residual, fem.form(fluid)]
        msh = self.V.mesh
        fdim = msh.topology.dim - 1
        zero = fem.Function(self.Q)
        self.p_bcs = [fem.dirichletbc(zero, fem.locate_dofs_topological(self.Q, fdim, self.boundaries.facets[name]))
                      for name in self.fluid.drained]
        self.A = fem.petsc.create_matrix_block(self.a_block)
        self.b = fem.petsc.create_vector_block(self.L_block)
        self.x = self.b.duplicate()
        self.dx_vec = self.b.duplicate()
        self.maps = [(self.V.dofmap.index_map, self.V.dofmap.index_map_bs), (self.Q.dofmap.index_map, 1)]
        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setType("preonly")
        self.ksp.getPC().setType("lu")
        self.ksp.getPC().setFactorSolverType("mumps")
        self._owned_p = self.Q.dofmap.index_map.size_local
        self._area = self.area()

    def _bcs(self):
        return self.dirichlet.bcs + self.p_bcs

    def _norm(self, a):
        return float(np.sqrt(self.comm.allreduce(float(np.dot(a, a)), op=MPI.SUM)))

    # -- the system the Newton loop drives ---------------------------------------------------------
    def start(self, fraction):
        """The (sub)step's share of the load and of the time step: a step cut to ``fraction`` integrates the flow
        over fraction x time_step."""
        super().start(fraction)
        self.dp.x.array[:] = 0.0
        self.dt.value = self.fluid.time_step * fraction
        self._dt_trial = self.fluid.time_step * fraction

    def predict(self, fraction):
        """The mechanics' predictor, with the pore-pressure increments weighted alike."""
        ok = super().predict(fraction)
        w1, w2 = self.predict_weights
        if ok and self.dp_prev is not None:
            self.dp.x.array[:] = w1 * self.dp_prev + (w2 * self.dp_prev2 if w2 and self.dp_prev2 is not None else 0.0)
        return ok

    def residual(self):
        """Assemble -R(du, dp) (Dirichlet rows: the prescribed increments' shortfall); the larger of the force
        and the fluid residual, each relative to its scale."""
        nu = self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs
        # (the block vector's local arrays: each block's owned values, then its ghosts)
        scatter_local_vectors(self.x, [self.du.x.array, self.dp.x.array], self.maps)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with self.b.localForm() as loc:
            loc.set(0.0)
        fem.petsc.assemble_vector_block(self.b, self.L_block, self.a_block, bcs=self._bcs(), x0=self.x, scale=-1.0)
        self.b.scale(-1.0)
        bu, bp = get_local_vectors(self.b, self.maps)
        force = self.linear._force_scale()
        flow = max(max(self.configuration.assembled(f).norm() for f in self._fluid_terms), 1e-12 * self._area)
        self.residuals = (self._norm(bu[:nu]) / force, self._norm(bp[: self._owned_p]) / flow)
        return max(self.residuals)

    def solve_correction(self):
        """The Newton correction of (du, dp); returned per field (copies of ddu's and ddp's vectors); the Newton
        loop relaxes both by one Aitken factor from them (coupling.newton.aitken)."""
        self.A.zeroEntries()
        fem.petsc.assemble_matrix_block(self.A, self.a_block, bcs=self._bcs())
        self.A.assemble()
        self.ksp.setOperators(self.A)
        self.ksp.solve(self.b, self.dx_vec)
        du, dp = get_local_vectors(self.dx_vec, self.maps)  # owned values, then ghosts
        self.ddu.x.array[:] = du
        self.ddp.x.array[:] = dp
        self.ddu.x.scatter_forward()
        self.ddp.x.scatter_forward()
        return self.ddu.vector.copy(), self.ddp.vector.copy()

    def correction_size(self, omega, fraction):
        """The displacement correction's size (the mechanics', :meth:`MultiscaleSolver.correction_size`) for the
        per-field factors ``omega`` = (displacement's, pore pressure's)."""
        return super().correction_size(omega[0], fraction)

    def apply_correction(self, omega, fraction):
        """du += omega[0] ddu, dp += omega[1] ddp; the displacement correction's size."""
        self.dp.x.array[:] += omega[1] * self.ddp.x.array
        return super().apply_correction(omega[0], fraction)

    def converged(self, fraction):
        super().converged(fraction)
        self.dp_prev2, self.dp_prev = self.dp_prev, self.dp.x.array.copy()

    def accept(self):
        """The step's pore pressure becomes the converged one and its time step is added to ``time`` (s); then the
        mechanics' accept (RVEs committed, mesh moved); the storage and conductivity follow the RVEs' new
        porosity."""
        self.time += self._dt_trial
        self.p.x.array[:] += self.dp.x.array
        self.dp.x.array[:] = 0.0
        super().accept()

    def set_micro(self, micro):
        super().set_micro(micro)
        if self.fluid.porosity is None and micro is not None:
            self._set_porosity(porosity(micro["void_ratio"]))

    # -- measures, checkpoints, fields ---------------------------------------------------------------
    def mean_pore_pressure(self):
        """Area-weighted mean pore pressure (Pa) of the converged state."""
        if not hasattr(self, "_p_mean"):
            self._p_mean = fem.form(self.p * ufl.dx(domain=self.V.mesh))
        return self.comm.allreduce(fem.assemble_scalar(self._p_mean), op=MPI.SUM) / self.area()

    def checkpoint_arrays(self):
        out = dict(pore_pressure=self.p.x.array, time=np.array(self.time))
        for name in ("dp_prev", "dp_prev2"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out

    def restore_arrays(self, data):
        self.p.x.array[:] = data["pore_pressure"]
        self.time = float(data["time"]) if "time" in data else float("nan")  # (a checkpoint before time was kept)
        self.dp_prev, self.dp_prev2 = data.get("dp_prev"), data.get("dp_prev2")

    def extra_fields(self):
        """The pore pressure (nodal, Pa), the cells' mean excess pore pressure over the initial one (Pa), the Darcy
        flux (cell mean, m/s: -kappa grad p) and the Gauss points' porosity (cell mean)."""
        if not hasattr(self, "_grad_p"):
            self._grad_p = fem.Expression(ufl.grad(self.p), self.q.points)
            self._p_gp = fem.Expression(self.p, self.q.points)
            degree = self.V.mesh.geometry.cmap.degree
            self._p_nodes = fem.Function(fem.FunctionSpace(self.V.mesh, ("CG", degree)))
        cells = self.q.cells
        grad = self._grad_p.eval(cells).reshape(self.q.n, -1)
        kappa = self.kappa.x.array[: self.q.n]
        self._p_nodes.interpolate(self.p)
        self._p_nodes.x.scatter_forward()
        dofs = self.configuration._node_dofs
        nodal = np.full(len(dofs), np.nan)
        nodal[dofs >= 0] = self._p_nodes.x.array[dofs[dofs >= 0]]
        p_cell = self.q.cell_mean(self._p_gp.eval(cells).reshape(-1))
        # (one name, one centre: ParaView's XDMF reader crashes on a nodal and a cell field of the same name)
        return {"node_pore_pressure": nodal, "excess_pore_pressure": p_cell - self.fluid.pore_pressure,
                "darcy_flux": self.q.cell_mean(-kappa[:, None] * grad), "porosity": self.q.cell_mean(self.porosity_gp)}
