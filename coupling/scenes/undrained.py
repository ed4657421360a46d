"""The saturated biaxial test (the original authors' undrain.py): the biaxial specimen with a pore fluid.

The biaxial specimen of :mod:`coupling.scenes.biaxial` (smooth platens, the sides under the total confining pressure)
on the u-p solver (:mod:`coupling.porous`): eight-node serendipity quadrilaterals for the displacement, Q1
pore pressure.  Impermeable all round unless ``drained`` boundaries are named: undrained by its boundaries, or
undrained / drained through the permeability and the loading rate.  The RVEs are prepared at the effective
pressure (total confining minus the initial pore pressure).  Response columns: the biaxial ones from the
effective stress (the boundary forces of the RVEs' stress: sxx, syy, p = p' and q), the mean pore pressure
and its excess over the initial one (Pa), the total lateral stress and the time (s).
"""
from dataclasses import dataclass, field

from coupling.porous import PoreFluid, PoroSolver
from coupling.scenes.biaxial import BiaxialSpecimen


@dataclass
class SaturatedBiaxialSpecimen(BiaxialSpecimen):
    fluid: PoreFluid = field(default_factory=PoreFluid)
    element = ("S", 2)
    qdegree: int = 4  # 3 x 3 Gauss points; 2 (2 x 2, the authors') leaves the single element a spurious mode

    @property
    def solver(self):
        return PoroSolver, {"fluid": self.fluid}

    def response(self, solver):
        row = super().response(solver)
        pw = solver.mean_pore_pressure()
        row.update(pore_pressure=pw, excess_pore_pressure=pw - self.fluid.pore_pressure,
                   total_sxx=row["sxx"] - pw, time=solver.time)
        return row

    def highlights(self, rows):
        """The deviator q's and the excess pore pressure's peaks against the axial strain."""
        from coupling.specimen import extremes
        at = lambda r: 100 * r["axial_strain"]  # noqa: E731
        return [extremes(rows, lambda r: r["q"] / 1e3, at, "q (kPa)", "axial strain", "%.1f", "%.2f %%"),
                extremes(rows, lambda r: r["excess_pore_pressure"] / 1e3, at, "excess pore pressure (kPa)",
                         "axial strain", "%.1f", "%.2f %%")]

    def summary(self, row):
        return (f"axial strain {row['axial_strain']:.4f}, q {row['q'] / 1e3:.1f} kPa, p' {row['p'] / 1e3:.1f} kPa, "
                f"excess pore pressure {row['excess_pore_pressure'] / 1e3:+.1f} kPa")
