"""Quadrature-point fields: all dolfinx plumbing between the FEM and a Gauss-point material.

A :class:`QuadratureMap` owns the quadrature spaces of stress (Voigt
[sxx, syy, sxy], Pa, Cauchy), of the step's first Piola stress (2x2, Pa, on the
last converged configuration: the residual's), and of the tangent (3x3,
engineering shear), the compiled expression of the displacement gradient at the
Gauss points, and the stable Gauss-point identities ``(original cell index,
point index)``.  A material (an RVE farm) sees only numpy arrays in the order of
``gps``.
"""
import basix
import numpy as np
import ufl
from dolfinx import fem


def strain_voigt(w):
    """UFL engineering strain [exx, eyy, 2exy] of a vector field w."""
    return ufl.as_vector([w[0].dx(0), w[1].dx(1), w[0].dx(1) + w[1].dx(0)])


def deviatoric_increment(dH):
    """Deviatoric strain increment sqrt((dexx - deyy)^2 + (2 dexy)^2) (= de1 - de3) of (n, 2, 2) gradients."""
    e = 0.5 * (dH + np.swapaxes(dH, 1, 2))
    return np.sqrt((e[:, 0, 0] - e[:, 1, 1]) ** 2 + 4 * e[:, 0, 1] ** 2)


def voigt_to_tensor(stress):
    """(n, 2, 2) symmetric tensors of (n, 3) Voigt stresses [sxx, syy, sxy]."""
    s = np.asarray(stress, dtype=float).reshape(-1, 3)
    return np.stack([np.stack([s[:, 0], s[:, 2]], 1), np.stack([s[:, 2], s[:, 1]], 1)], 1)


def first_piola(stress, dH):
    """First Piola stress P = J sigma F^-T (n, 2, 2) of the Cauchy stress ``stress`` (n, 3 Voigt) reached by
    the increment F = I + dH (n, 2, 2) from the last converged configuration (its reference).

    P integrated on the last converged mesh gives the same nodal forces as sigma on the current mesh."""
    F = np.eye(2) + np.asarray(dH, dtype=float).reshape(-1, 2, 2)
    J = np.linalg.det(F)
    return J[:, None, None] * voigt_to_tensor(stress) @ np.swapaxes(np.linalg.inv(F), 1, 2)


class QuadratureMap:
    """Stress and tangent in quadrature spaces of ``degree`` on the mesh of space V."""

    def __init__(self, V, degree):
        msh = V.mesh
        self.mesh, self.degree = msh, degree
        cell = msh.ufl_cell()
        self.S = fem.FunctionSpace(msh, ufl.VectorElement("Quadrature", cell, degree=degree, dim=3,
                                                          quad_scheme="default"))
        self.T = fem.FunctionSpace(msh, ufl.TensorElement("Quadrature", cell, degree=degree, shape=(3, 3),
                                                          quad_scheme="default"))
        self.P = fem.FunctionSpace(msh, ufl.TensorElement("Quadrature", cell, degree=degree, shape=(2, 2),
                                                          quad_scheme="default"))
        self.stress, self.tangent = fem.Function(self.S, name="stress"), fem.Function(self.T, name="tangent")
        self.piola = fem.Function(self.P, name="piola")
        self.points, self.weights = basix.make_quadrature(
            getattr(basix.CellType, msh.topology.cell_type.name), degree)
        self.nq = self.points.shape[0]
        tdim = msh.topology.dim
        self.n_own = msh.topology.index_map(tdim).size_local
        self.cells = np.arange(self.n_own, dtype=np.int32)
        self.gps = np.column_stack([np.repeat(msh.topology.original_cell_index[: self.n_own], self.nq),
                                    np.tile(np.arange(self.nq), self.n_own)]).astype(np.int64)
        self.dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": degree,
                                                          "quadrature_scheme": "default"})
        self._field = fem.Function(V)
        self._grad = fem.Expression(ufl.grad(self._field), self.points)

    @property
    def n(self):
        """Number of Gauss points owned by this rank."""
        return self.n_own * self.nq

    def gradient(self, w):
        """d w / d x at the owned Gauss points, (n, 2, 2) with [i, j] = dw_i/dx_j."""
        self._field.x.array[:] = w.x.array
        return self._grad.eval(self.cells).reshape(-1, 2, 2)

    def coordinates(self):
        """Current coordinates (m) of the owned Gauss points, (n, 2)."""
        x = fem.Expression(ufl.SpatialCoordinate(self.mesh), self.points)
        return x.eval(self.cells).reshape(-1, 2)

    def set(self, stress, tangent, dH=None):
        """Store (n, 3) Cauchy stress, (n, 3, 3) tangent and the first Piola stress of the increment ``dH``
        (n, 2, 2; None: zero, P = sigma) in the quadrature functions (ghosts updated)."""
        P = voigt_to_tensor(stress) if dH is None else first_piola(stress, dH)
        self.stress.x.array[: self.n * 3] = np.asarray(stress).ravel()
        self.tangent.x.array[: self.n * 9] = np.asarray(tangent).ravel()
        self.piola.x.array[: self.n * 4] = P.ravel()
        for f in (self.stress, self.tangent, self.piola):
            f.x.scatter_forward()

    def cell_mean(self, values):
        """Mean over each owned cell's Gauss points, weighted by the quadrature weights: (n, ...) -> (n_own, ...)."""
        v = np.asarray(values).reshape((self.n_own, self.nq) + np.shape(values)[1:])
        w = self.weights / self.weights.sum()
        return np.tensordot(w, v, axes=([0], [1]))


def cell_function(V0, values, name):
    """A DG0 function on space V0 with one value per owned cell (ghosts updated)."""
    f = fem.Function(V0, name=name)
    bs = V0.dofmap.index_map_bs
    n_own = len(values)
    dofs = V0.dofmap.list.array[:n_own]
    f.x.array[(dofs[:, None] * bs + np.arange(bs)).ravel()] = np.asarray(values, float).reshape(n_own, -1).ravel()
    f.x.scatter_forward()
    return f
