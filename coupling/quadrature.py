"""Quadrature-point fields: all dolfinx plumbing between the FEM and a Gauss-point material.

A :class:`QuadratureMap` owns the quadrature spaces of stress (Voigt, see
:mod:`coupling.voigt`; Pa, Cauchy), of the step's first Piola stress (dim x dim,
Pa, on the last converged configuration: the residual's), and of the tangent
(Voigt size squared, engineering shear), the compiled expression of the displacement gradient at the
Gauss points, and the stable Gauss-point identities ``(original cell index,
point index)``.  A material (an RVE farm) sees only numpy arrays in the order of
``gps``.
"""
import basix
import numpy as np
import ufl
from dolfinx import fem

from coupling import voigt


class QuadratureMap:
    """Stress and tangent in quadrature spaces of ``degree`` on the mesh of space V."""

    def __init__(self, V, degree):
        msh = V.mesh
        self.mesh, self.degree = msh, degree
        cell = msh.ufl_cell()
        self.dim = d = msh.topology.dim
        self.size = n = voigt.size(d)

        def space(shape):
            element = (ufl.VectorElement("Quadrature", cell, degree=degree, dim=shape[0], quad_scheme="default")
                       if len(shape) == 1 else
                       ufl.TensorElement("Quadrature", cell, degree=degree, shape=shape, quad_scheme="default"))
            return fem.FunctionSpace(msh, element)
        self.S, self.T, self.P = space((n,)), space((n, n)), space((d, d))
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
        """d w / d x at the owned Gauss points, (n, dim, dim) with [i, j] = dw_i/dx_j."""
        self._field.x.array[:] = w.x.array
        return self._grad.eval(self.cells).reshape(-1, self.dim, self.dim)

    def coordinates(self):
        """Current coordinates (m) of the owned Gauss points, (n, gdim)."""
        x = fem.Expression(ufl.SpatialCoordinate(self.mesh), self.points)
        return x.eval(self.cells).reshape(-1, self.mesh.geometry.dim)

    def volumes(self):
        """Current volume of each owned Gauss point, (n,): its quadrature weight x |det J| of the mesh as it is now
        (m^2 per unit thickness in 2D, m^3 in 3D); they sum to the owned cells' area (volume)."""
        if not hasattr(self, "_det_j"):
            self._det_j = fem.Expression(abs(ufl.JacobianDeterminant(self.mesh)), self.points)
        return self._det_j.eval(self.cells).reshape(-1) * np.tile(self.weights, self.n_own)

    def set(self, stress, tangent, dH=None):
        """Store (n, size) Cauchy stress, (n, size, size) tangent and the first Piola stress of the increment
        ``dH`` (n, dim, dim; None: zero, P = sigma) in the quadrature functions (ghosts updated)."""
        P = voigt.to_tensor(stress, self.dim) if dH is None else voigt.first_piola(stress, dH)
        self.stress.x.array[: self.n * self.size] = np.asarray(stress).ravel()
        self.tangent.x.array[: self.n * self.size ** 2] = np.asarray(tangent).ravel()
        self.piola.x.array[: self.n * self.dim ** 2] = P.ravel()
        for f in (self.stress, self.tangent, self.piola):
            f.x.scatter_forward()

    def cell_mean(self, values):
        """Mean over each owned cell's Gauss points, weighted by the quadrature weights: (n, ...) -> (n_own, ...)."""
        v = np.asarray(values).reshape((self.n_own, self.nq) + np.shape(values)[1:])
        w = self.weights / self.weights.sum()
        return np.tensordot(w, v, axes=([0], [1]))
