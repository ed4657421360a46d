"""The triaxial test (3D): a W x D x H box of hexahedra with sphere RVEs, axial compression along z under a
lateral confining pressure; the original authors' rough-ended test (``triaxialRough.py``) and the single
brick between smooth platens checked against the pure-DEM triaxial test of its RVE.

Platens: ``rough`` (the authors'): every displacement component prescribed on the bottom (fixed) and the
top (pushed down, no lateral motion).  Smooth: only the vertical displacement prescribed on both, the
bottom's corner at the origin fixed horizontally and its corner (W, 0, 0) in y (no rigid motion; the shears
stay free, as in the pure-DEM test).  The four sides carry the pressure (Pa, compression positive) on the
current configuration.  Strains are engineering, tension positive: axial = H / H0 - 1, lateral = the mean
of W / W0 - 1 and D / D0 - 1 (between the mean positions of opposite faces), volumetric = V / V0 - 1.
Boundary stresses from resultant forces: szz = the top's vertical reaction (the residual's work on its
vertical dofs, so the side pressure's share on the top's edge nodes is not counted) / its current area; with
smooth platens sxx and syy the internal force on the sides x = W and y = D over their areas, with rough
platens the applied confining stress -pressure (the sides' nodes on the platens carry the platens' shear
reactions too); p = -(sxx + syy + szz) / 3, q = sqrt(3 J2) of diag(sxx, syy, szz) (= |szz - sxx| when sxx = syy), Pa.
"""
from dataclasses import dataclass

import numpy as np
from dolfinx import mesh as dmesh

from coupling import voigt
from coupling.conditions import Dirichlet, Pressure
from coupling.specimen import Specimen, grid_nodes, lagrange2_grid


def box_mesh(comm, width, depth, height, nx, ny, nz, degree=1):
    """nx x ny x nz hexahedra on [0, W] x [0, D] x [0, H] (m); ``degree`` 2: 27-node geometry, for quadratic
    displacements (20-node serendipity), which the mesh then follows at its edge, face and centre nodes."""
    if degree == 2:
        return lagrange2_grid(comm, [grid_nodes(length, n, 2) for length, n in
                                     ((width, nx), (depth, ny), (height, nz))])
    return dmesh.create_box(comm, [np.zeros(3), np.array([width, depth, height])], [nx, ny, nz],
                            dmesh.CellType.hexahedron)


def box_faces(width, depth, height):
    """Markers of the six faces of the box: x0, x1, y0, y1, bottom (z = 0), top (z = H)."""
    tol = 1e-9 * max(width, depth, height)
    return {"x0": lambda x: np.isclose(x[0], 0.0, atol=tol), "x1": lambda x: np.isclose(x[0], width, atol=tol),
            "y0": lambda x: np.isclose(x[1], 0.0, atol=tol), "y1": lambda x: np.isclose(x[1], depth, atol=tol),
            "bottom": lambda x: np.isclose(x[2], 0.0, atol=tol), "top": lambda x: np.isclose(x[2], height, atol=tol)}


@dataclass
class TriaxialSpecimen(Specimen):
    """A W x D x H box (m) of nx x ny x nz hexahedra (8-node, 2 x 2 x 2 Gauss points; or 20-node serendipity
    with ``element`` ("S", 2)) compressed by ``strain_per_step`` of its height per load step."""
    width: float = 0.05
    depth: float = 0.05
    height: float = 0.10
    nx: int = 1
    ny: int = 1
    nz: int = 2
    pressure: float = 1.0e5
    strain_per_step: float = 1e-3
    rough: bool = True
    element: tuple = ("CG", 1)
    qdegree: int = 2
    dim = 3

    def mesh(self, comm):
        return box_mesh(comm, self.width, self.depth, self.height, self.nx, self.ny, self.nz, self.geometry_degree)

    def boundaries(self):
        tol = 1e-9 * max(self.width, self.depth, self.height)
        faces = box_faces(self.width, self.depth, self.height)
        return dict(faces, **{
            "point:origin": lambda x: np.isclose(x[0], 0, atol=tol) & np.isclose(x[1], 0, atol=tol)
            & np.isclose(x[2], 0, atol=tol),
            "point:x_corner": lambda x: np.isclose(x[0], self.width, atol=tol) & np.isclose(x[1], 0, atol=tol)
            & np.isclose(x[2], 0, atol=tol)})

    def dirichlet(self):
        push = -self.strain_per_step * self.height
        if self.rough:
            return ([Dirichlet("bottom", c, 0.0) for c in range(3)]
                    + [Dirichlet("top", 0, 0.0), Dirichlet("top", 1, 0.0), Dirichlet("top", 2, push)])
        return [Dirichlet("bottom", 2, 0.0), Dirichlet("top", 2, push), Dirichlet("point:origin", 0, 0.0),
                Dirichlet("point:origin", 1, 0.0), Dirichlet("point:x_corner", 1, 0.0)]

    def loads(self):
        return [Pressure(side, self.pressure) for side in ("x0", "x1", "y0", "y1")]

    def response(self, solver):
        """Global response of the converged state as a dict (strains, boundary stresses, p, q)."""
        h = solver.boundary_mean("top", 2) - solver.boundary_mean("bottom", 2)
        w = solver.boundary_mean("x1", 0) - solver.boundary_mean("x0", 0)
        d = solver.boundary_mean("y1", 1) - solver.boundary_mean("y0", 1)
        # the top's reaction (the residual's work on its vertical dofs): without the vertical share of the side
        # pressure on the top's edge nodes, which the internal force there also carries once the sides bulge
        szz = solver.boundary_reaction("top", 2) / solver.boundary_length("top")
        if self.rough:
            sxx = syy = -self.pressure
        else:
            sxx = solver.boundary_force("x1", 0) / solver.boundary_length("x1")
            syy = solver.boundary_force("y1", 1) / solver.boundary_length("y1")
        p, q = voigt.p_q(np.array([sxx, syy, szz, 0.0, 0.0, 0.0]), 3)
        return dict(axial_strain=h / self.height - 1, lateral_strain=0.5 * (w / self.width + d / self.depth) - 1,
                    volumetric_strain=solver.area() / (self.width * self.depth * self.height) - 1,
                    sxx=sxx, syy=syy, szz=szz, p=float(p[0]), q=float(q[0]))
