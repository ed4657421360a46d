"""Terzaghi's one-dimensional consolidation: the u-p solver's check against the series solution.

A column of height H (m) in plane strain, its sides smooth (ux = 0) and its bottom fixed and impermeable; the
top drained (p = 0) and loaded suddenly by ``load`` (Pa, compression) at t = 0 and held.  The material is the
linear elastic test double (no RVEs), so the oedometric modulus M = E (1 - nu) / ((1 + nu) (1 - 2 nu)) and the
exact answer is Terzaghi's: p(z, t) = sum 2 p0 / m sin(m z / H) exp(-m^2 T), m = pi (2k + 1) / 2, with z the
depth below the top, T = c_v t / H^2, c_v = kappa / (1/M + S), S = n / K_f, and the undrained initial pressure
p0 = load / (1 + M S); the settlement s(t) = (load H - int_0^H p dz) / M.
"""
import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Column:
    height: float = 1.0        # m
    width: float = 0.1         # m
    load: float = 1.0e3        # Pa
    young: float = 1.0e7       # Pa
    poisson: float = 0.3
    kappa: float = 1.0e-8      # m^2/(Pa s), constant
    porosity: float = 0.3
    bulk_modulus: float = 2.2e9  # Pa

    @property
    def modulus(self):
        """Oedometric (constrained) modulus M (Pa)."""
        e, nu = self.young, self.poisson
        return e * (1 - nu) / ((1 + nu) * (1 - 2 * nu))

    @property
    def storage(self):
        return self.porosity / self.bulk_modulus

    @property
    def cv(self):
        """Consolidation coefficient (m^2/s)."""
        return self.kappa / (1 / self.modulus + self.storage)

    @property
    def p0(self):
        return self.load / (1 + self.modulus * self.storage)

    def time_of(self, T):
        """Time (s) of the time factor T."""
        return T * self.height ** 2 / self.cv

    def pressure(self, depth, t, terms=200):
        """Terzaghi's excess pore pressure (Pa) at ``depth`` below the top (m) and time t (s)."""
        depth = np.asarray(depth, dtype=float)
        T = self.cv * t / self.height ** 2
        m = math.pi * (2 * np.arange(terms) + 1) / 2
        return (2 * self.p0 / m * np.sin(np.outer(depth / self.height, m)) * np.exp(-m ** 2 * T)).sum(axis=1)

    def settlement(self, t, terms=200):
        """Settlement of the top (m, down positive) at time t (s), the instantaneous undrained part included."""
        T = self.cv * t / self.height ** 2
        m = math.pi * (2 * np.arange(terms) + 1) / 2
        mean_p = float((2 * self.p0 / m ** 2 * np.exp(-m ** 2 * T)).sum())  # (1/H) int p dz
        return (self.load - mean_p) * self.height / self.modulus


def run_column(column, cells, dt, times, comm=None, log=None):
    """Consolidate ``column`` on 1 x ``cells`` eight-node quadrilaterals (pore pressure Q1) with time step ``dt``
    (s) up to the largest of ``times``; return {t: (depths (m), p (Pa) at the axis' pressure nodes, settlement
    (m))} at the steps nearest each of ``times``, and the steps' (t, settlement) history."""
    from mpi4py import MPI
    from coupling.conditions import Dirichlet, Pressure
    from coupling.farms.elastic import ElasticFarm
    from coupling.newton import NewtonOptions
    from coupling.porous import PoreFluid, PoroSolver
    from coupling.specimen import rectangle_edges, rectangle_mesh
    comm = comm or MPI.COMM_WORLD
    msh = rectangle_mesh(comm, column.width, column.height, 1, cells, degree=2)
    fluid = PoreFluid(pore_pressure=0.0, bulk_modulus=column.bulk_modulus, permeability=column.kappa,
                      time_step=dt, drained=("top",), kozeny_carman=False, porosity=column.porosity)
    bcs = [Dirichlet("left", 0, 0.0), Dirichlet("right", 0, 0.0), Dirichlet("bottom", 1, 0.0)]
    solver = PoroSolver(msh, rectangle_edges(column.width, column.height),
                        lambda gps: ElasticFarm(gps, column.young, column.poisson), bcs, [Pressure("top", column.load)],
                        element=("S", 2), qdegree=2, options=NewtonOptions(rtol=1e-9, predictor=False),
                        log=log or (lambda *a, **k: None), fluid=fluid)
    xq = solver.Q.tabulate_dof_coordinates()[: solver._owned_p]
    axis = np.isclose(xq[:, 0], 0.0)
    wanted = sorted(times)
    out, history = {}, []
    steps = int(round(max(wanted) / dt))
    for k in range(1, steps + 1):
        solver.step(1.0)
        t = k * dt
        settlement = column.height - solver.boundary_mean("top", 1)
        history.append((t, settlement))
        for tw in wanted:
            if tw not in out and abs(t - tw) < dt / 2 + 1e-12:
                depth = comm.gather(column.height - xq[axis, 1], root=0)
                p = comm.gather(solver.p.x.array[: solver._owned_p][axis], root=0)
                if comm.rank == 0:
                    d, pp = np.concatenate(depth), np.concatenate(p)
                    order = np.argsort(d)
                    out[tw] = (d[order], pp[order], settlement)
                else:
                    out[tw] = None
    solver.close()
    return out, history
