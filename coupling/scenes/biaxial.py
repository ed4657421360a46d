"""The biaxial test (paper Figs. 3 to 6): the specimen (its comparison with the pure-DEM biaxial test of the
same RVE: :mod:`coupling.comparisons.biaxial`).

A W x H rectangle (default 50 x 100 mm) of NX x NY quadrilaterals; smooth rigid platens: the bottom's
vertical displacement is fixed and the top's prescribed (compression), the bottom node nearest the centre
is fixed horizontally; the sides carry the confining pressure.  Strains are engineering, tension positive
(compression negative): axial = H/H0 - 1, lateral = W/W0 - 1, volumetric = A/A0 - 1.  Boundary stresses
come from the resultant forces: syy = top vertical force / current width, sxx = right horizontal force /
current height (Pa).
"""
from dataclasses import dataclass

import numpy as np

from coupling.conditions import Dirichlet, Pressure
from coupling.specimen import RectangleSpecimen, rectangle_edges


@dataclass
class BiaxialSpecimen(RectangleSpecimen):
    strain_per_step: float = 1e-3  # axial compression per load step (positive number)

    def boundaries(self):
        tol = 1e-9 * max(self.width, self.height)
        centre = self.width * np.round(self.nx / 2) / self.nx  # the bottom node nearest the centre
        return dict(rectangle_edges(self.width, self.height), **{
            "point:bottom_centre": lambda x: np.isclose(x[1], 0.0, atol=tol) & np.isclose(x[0], centre, atol=tol)})

    def dirichlet(self):
        return [Dirichlet("bottom", 1, 0.0), Dirichlet("point:bottom_centre", 0, 0.0),
                Dirichlet("top", 1, -self.strain_per_step * self.height)]

    def loads(self):
        return [Pressure("left", self.pressure), Pressure("right", self.pressure)]

    def response(self, solver):
        """Global response of the converged state as a dict (strains, boundary stresses, p, q)."""
        h = solver.boundary_mean("top", 1) - solver.boundary_mean("bottom", 1)
        w = solver.boundary_mean("right", 0) - solver.boundary_mean("left", 0)
        syy = solver.boundary_force("top", 1) / w
        sxx = solver.boundary_force("right", 0) / h
        p = -(sxx + syy) / 2
        return dict(axial_strain=h / self.height - 1, lateral_strain=w / self.width - 1,
                    volumetric_strain=solver.area() / (self.width * self.height) - 1,
                    sxx=sxx, syy=syy, p=p, q=abs(sxx - syy))
