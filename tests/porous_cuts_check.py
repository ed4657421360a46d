"""Terzaghi's column (coupling.scenes.consolidation, elastic test double) with every load step cut once, for
tests/test_newton.py: the cut run (time step dt, each step failing at full size and solved as two halves) and
the uncut run of time step dt / 2 integrate the same sub-steps, so their pore pressures and times must agree.
Prints one RESULT json: per run the pore pressures on the axis and the solver's time after each step."""
import json
import sys

import numpy as np
from mpi4py import MPI

from coupling.conditions import Dirichlet, Pressure
from coupling.scenes.consolidation import Column
from coupling.farms.elastic import ElasticFarm
from coupling.newton import NewtonLoop, NewtonOptions
from coupling.porous import PoreFluid, PoroSolver
from coupling.specimen import rectangle_edges, rectangle_mesh


class CutEveryFullStep(NewtonLoop):
    """The Newton loop with the first, full-size attempt of every load step failing (as a step the RVEs cannot
    take would): the real cut path (revert, halving) then solves it as sub-steps."""

    def solve(self, fraction):
        if fraction > 0.75:
            self.system.start(fraction)
            return False, 0, (np.inf, np.inf), float("nan")
        return super().solve(fraction)


def column_run(dt, steps, cut):
    c = Column()
    msh = rectangle_mesh(MPI.COMM_WORLD, c.width, c.height, 1, 8, degree=2)
    fluid = PoreFluid(pore_pressure=0.0, bulk_modulus=c.bulk_modulus, permeability=c.kappa, time_step=dt,
                      drained=("top",), kozeny_carman=False, porosity=c.porosity)
    bcs = [Dirichlet("left", 0, 0.0), Dirichlet("right", 0, 0.0), Dirichlet("bottom", 1, 0.0)]
    solver = PoroSolver(msh, rectangle_edges(c.width, c.height), lambda gps: ElasticFarm(gps, c.young, c.poisson),
                        bcs, [Pressure("top", c.load)], element=("S", 2), qdegree=2,
                        options=NewtonOptions(rtol=1e-10, predictor=False), log=lambda *a, **k: None, fluid=fluid)
    if cut:
        solver.newton = CutEveryFullStep(solver, solver.options, solver.log)
    pressures, times, cuts = [], [], []
    for _ in range(steps):
        report = solver.step(1.0)
        pressures.append(solver.p.x.array[: solver._owned_p].tolist())
        times.append(solver.time)
        cuts.append(report.cuts)
    solver.close()
    return dict(pressures=pressures, times=times, cuts=cuts, p0=c.p0, dt=dt)


if __name__ == "__main__":
    dt = Column().time_of(float(sys.argv[1]))
    steps = int(sys.argv[2])
    result = dict(uncut=column_run(dt / 2, 2 * steps, False), cut=column_run(dt, steps, True))
    print("RESULT " + json.dumps(result))
