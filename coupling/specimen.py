"""Specimens: what a demo's boundary-value problem is, for :func:`coupling.run.run`.

:class:`Specimen` is the interface (mesh, boundaries, conditions, global
response, load control per step, when to stop, which Gauss points get micro
output); :class:`BiaxialSpecimen` is the one shared by the single-element
check and the biaxial demo (paper Figs. 3 and 4).

A W x H rectangle (default 50 x 100 mm) of NX x NY quadrilaterals; smooth
rigid platens: the bottom's vertical displacement is fixed and the top's
prescribed (compression), the bottom node nearest the centre is fixed
horizontally; the sides carry the confining pressure.  Strains are
engineering, tension positive (compression negative): axial = H/H0 - 1,
lateral = W/W0 - 1, volumetric = A/A0 - 1.  Boundary stresses come from the
resultant forces: syy = top vertical force / current width, sxx = right
horizontal force / current height (Pa).
"""
from dataclasses import dataclass

import numpy as np
from dolfinx import mesh as dmesh

from .solver import Dirichlet, Pressure


def rectangle_mesh(comm, width, height, nx, ny):
    """nx x ny quadrilaterals on [0, width] x [0, height] (m)."""
    return dmesh.create_rectangle(comm, [np.array([0.0, 0.0]), np.array([width, height])], [nx, ny],
                                  dmesh.CellType.quadrilateral)


def rectangle_edges(width, height):
    """Markers of the four edges of [0, width] x [0, height]: left, right, bottom, top."""
    tol = 1e-9 * max(width, height)
    return {"left": lambda x: np.isclose(x[0], 0.0, atol=tol), "right": lambda x: np.isclose(x[0], width, atol=tol),
            "bottom": lambda x: np.isclose(x[1], 0.0, atol=tol), "top": lambda x: np.isclose(x[1], height, atol=tol)}


class Specimen:
    """Defaults of the specimen interface: a fixed number of equal load steps, Q1 elements."""
    element = ("CG", 1)
    qdegree = 2
    fixed_steps = True  # the run has --steps load steps (else: until finished() says so)

    def platens(self):
        return []

    def control(self, solver):
        """(fraction of the prescribed increments for the next load step, check callable or None)."""
        return 1.0, None

    def accepted(self, solver, row, acc_dev):
        """Called with each converged step's response row (may add control columns to it)."""

    def restore(self, rows, acc_dev):
        """Rebuild the control state from the response rows (and the accumulated deviatoric strain of the
        Gauss points) of a resumed run."""

    def finished(self, k, steps):
        return k >= steps

    def progress(self, k, steps):
        return k / steps

    def summary(self, row):
        """One line of progress from a response row."""
        return f"axial strain {row['axial_strain']:.4f}, q/p {row['q'] / row['p']:.3f}"

    def micro_points(self, xy, deviatoric, void_ratio):
        """{role: row index} of the Gauss points for micro output (Fig. 6: least and most sheared, most
        dilated), from their coordinates (n, 2), accumulated deviatoric strain and void ratio."""
        return {"least_sheared": int(np.argmin(deviatoric)), "most_sheared": int(np.argmax(deviatoric)),
                "most_dilated": int(np.argmax(void_ratio))}


@dataclass
class BiaxialSpecimen(Specimen):
    width: float = 0.05
    height: float = 0.10
    nx: int = 1
    ny: int = 2
    pressure: float = 1.0e5
    strain_per_step: float = 1e-3  # axial compression per load step (positive number)

    def mesh(self, comm):
        return rectangle_mesh(comm, self.width, self.height, self.nx, self.ny)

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
