"""A run through the public API (coupling.api.solve) with observers, for tests/test_api.py: the single-element
biaxial test of 40-disc RVEs, 3 steps.  Prints one RESULT json: the rows, what the observers saw."""
import json
import sys

from coupling.api import Farm, Observer, Outputs, RVEs, solve
from coupling.scenes.biaxial import BiaxialSpecimen
from coupling.newton import NewtonOptions


class Counts(Observer):
    """Counts the evaluations and keeps each step's row and report."""

    def __init__(self):
        self.evaluations, self.continued, self.steps = 0, 0, []

    def evaluation(self, solver, increments, stress, tangent, info, continued):
        self.evaluations += 1
        self.continued += int(continued)

    def step(self, row, report, solver):
        self.steps.append(dict(step=row["step"], iterations=report.iterations, q=row["q"]))


counts = Counts()
rows = solve(BiaxialSpecimen(nx=1, ny=1, strain_per_step=2e-3), 3,
             rves=RVEs(particles=40, seed=7), farm=Farm(dem_strain_rate=3e-5),
             newton=NewtonOptions(rtol=1e-2, continuation="on"),
             outputs=Outputs(folder=sys.argv[1], overwrite=True, micro=False), title="API check",
             observers=[counts])
print("RESULT " + json.dumps(dict(rows=rows, evaluations=counts.evaluations, continued=counts.continued,
                                  steps=counts.steps), default=float))
