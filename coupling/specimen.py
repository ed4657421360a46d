"""Specimens: what a demo's boundary-value problem is, for :func:`coupling.run.run`.

:class:`Specimen` is the interface (mesh, boundaries, conditions, global
response, load control per step, when to stop, which Gauss points get micro
output), with the rectangle helpers the 2D scenes share.  The scenes:
:mod:`coupling.biaxial`, :mod:`coupling.simple_shear`, :mod:`coupling.cavity`.
"""
from dataclasses import dataclass

import numpy as np
from dolfinx import mesh as dmesh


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
    """Defaults of the specimen interface: 2D, a fixed number of equal load steps, Q1 elements."""
    dim = 2  # of the mesh and of the RVEs (2: discs, plane strain; 3: spheres)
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
class RectangleSpecimen(Specimen):
    """A W x H rectangle (m) of nx x ny quadrilaterals under a confining pressure (Pa, compression positive)."""
    width: float = 0.05
    height: float = 0.10
    nx: int = 1
    ny: int = 2
    pressure: float = 1.0e5

    def mesh(self, comm):
        return rectangle_mesh(comm, self.width, self.height, self.nx, self.ny)
