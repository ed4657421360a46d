"""Specimens: what a demo's boundary-value problem is, for :func:`coupling.run.run`.

:class:`Specimen` is the interface (mesh, boundaries, conditions, global
response, load control per step, when to stop, which Gauss points get micro
output), with the rectangle helpers the 2D scenes share.  The scenes:
:mod:`coupling.scenes.biaxial`, :mod:`coupling.scenes.simple_shear`, :mod:`coupling.scenes.cavity`.
"""
from dataclasses import dataclass

import numpy as np
from dolfinx import mesh as dmesh


# DOLFINx's local node order of the degree-2 Lagrange cells, as offsets on a block of 3 x 3 (x 3) nodes:
# the vertices in tensor-product order, then the midpoints of the reference cell's edges (quadrilateral:
# v0v1, v0v2, v1v3, v2v3), then (hexahedron) the centres of its faces, then the cell's centre
Q9_NODES = ((0, 0), (2, 0), (0, 2), (2, 2), (1, 0), (0, 1), (2, 1), (1, 2), (1, 1))
_HEX_VERTICES = [(2 * i, 2 * j, 2 * k) for k in (0, 1) for j in (0, 1) for i in (0, 1)]
_HEX_EDGES = ((0, 1), (0, 2), (0, 4), (1, 3), (1, 5), (2, 3), (2, 6), (3, 7), (4, 5), (4, 6), (5, 7), (6, 7))
_HEX_FACES = ((0, 1, 2, 3), (0, 1, 4, 5), (0, 2, 4, 6), (1, 3, 5, 7), (2, 3, 6, 7), (4, 5, 6, 7))
H27_NODES = tuple(_HEX_VERTICES + [tuple(np.mean([_HEX_VERTICES[v] for v in e], axis=0).astype(int)) for e in
                                   _HEX_EDGES + _HEX_FACES] + [(1, 1, 1)])


def lagrange2_grid(comm, coordinates, mapping=None, order="F"):
    """Degree-2 Lagrange mesh (nine-node quadrilaterals, 27-node hexahedra) of the tensor-product grid
    whose node coordinates along each axis are ``coordinates`` (one array of 2 n + 1 values per axis:
    element boundaries and midpoints), in m, or mapped to m by ``mapping(points) -> points`` (n x dim
    arrays; e.g. polar to Cartesian).  Cells are numbered with the last axis fastest (original cell index),
    nodes with the first axis fastest (``order`` "F") or the last ("C").  Built on rank 0 and distributed."""
    import ufl
    dim = len(coordinates)
    cell = {2: ufl.quadrilateral, 3: ufl.hexahedron}[dim]
    domain = ufl.Mesh(ufl.VectorElement("Q", cell, 2))
    if comm.rank == 0:
        shape = [len(c) for c in coordinates]
        x = np.column_stack([g.ravel(order=order) for g in np.meshgrid(*coordinates, indexing="ij")])
        if mapping is not None:
            x = mapping(x)
        node = lambda idx: int(np.ravel_multi_index(idx, shape, order=order))  # noqa: E731
        offsets = Q9_NODES if dim == 2 else H27_NODES
        cells = np.array([[node(tuple(2 * np.array(c) + o)) for o in offsets]
                          for c in np.ndindex(*[(n - 1) // 2 for n in shape])], dtype=np.int64)
    else:
        x, cells = np.zeros((0, dim)), np.zeros((0, 3 ** dim), dtype=np.int64)
    return dmesh.create_mesh(comm, cells, x, domain)


def grid_nodes(length, n, degree):
    """The degree * n + 1 equally spaced node coordinates on [0, length] (m)."""
    return np.linspace(0.0, length, degree * n + 1)


def rectangle_mesh(comm, width, height, nx, ny, degree=1):
    """nx x ny quadrilaterals on [0, width] x [0, height] (m); ``degree`` 2: nine-node geometry, for
    quadratic displacements (the mesh then follows them at its edge and centre nodes too)."""
    if degree == 2:
        return lagrange2_grid(comm, [grid_nodes(width, nx, 2), grid_nodes(height, ny, 2)])
    return dmesh.create_rectangle(comm, [np.array([0.0, 0.0]), np.array([width, height])], [nx, ny],
                                  dmesh.CellType.quadrilateral)


def rectangle_edges(width, height):
    """Markers of the four edges of [0, width] x [0, height]: left, right, bottom, top."""
    tol = 1e-9 * max(width, height)
    return {"left": lambda x: np.isclose(x[0], 0.0, atol=tol), "right": lambda x: np.isclose(x[0], width, atol=tol),
            "bottom": lambda x: np.isclose(x[1], 0.0, atol=tol), "top": lambda x: np.isclose(x[1], height, atol=tol)}


def extremes(rows, value, at, name, at_name, fmt, at_fmt, largest=True):
    """"NAME peak V at AT_NAME A, last V at A" over the converged steps of ``rows`` (response rows, the initial one
    first), ``value(row)`` and ``at(row)`` formatted by ``fmt`` and ``at_fmt``; the lowest with ``largest``
    False."""
    done = rows[1:] or rows
    values = [value(r) for r in done]
    i = max(range(len(values)), key=lambda j: values[j] if largest else -values[j])
    return (f"{name} {'peak' if largest else 'lowest'} {fmt % values[i]} at {at_name} {at_fmt % at(done[i])}, "
            f"last {fmt % values[-1]} at {at_fmt % at(done[-1])}")


class Specimen:
    """Defaults of the specimen interface: 2D, a fixed number of equal load steps, Q1 elements."""
    dim = 2  # of the mesh and of the RVEs (2: discs, plane strain; 3: spheres)
    element = ("CG", 1)
    qdegree = 2
    fixed_steps = True  # the run has --steps load steps (else: until finished() says so)

    def platens(self):
        return []

    def regions(self):
        """{region name: this rank's local cell indices} of zones whose Gauss points get other RVEs
        (``coupling.api.RVEs.regions``); none here."""
        return {}

    @property
    def geometry_degree(self):
        """Degree of the mesh geometry: that of the displacement element (2 for eight- and nine-node
        quadrilaterals, 20-node hexahedra), so that the updated-Lagrangian mesh follows the displacement."""
        return self.element[1]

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

    def highlights(self, rows):
        """Lines of what the run found, for its final summary (the response rows, the initial one first): here
        the stress ratio q/p's peak, where, and its last value."""
        ratio = lambda r: r["q"] / r["p"]  # noqa: E731
        return [extremes(rows, ratio, lambda r: 100 * r["axial_strain"], "q/p", "axial strain", "%.3f", "%.2f %%")]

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
        return rectangle_mesh(comm, self.width, self.height, self.nx, self.ny, self.geometry_degree)
