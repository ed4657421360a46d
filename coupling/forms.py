"""The mechanics problem's variational forms on the last converged configuration (updated Lagrangian).

Residual R(v) = int P : grad v dX - sum of pressure loads + platen penalties, with P the step's first Piola
stress of the RVEs' Cauchy stress (:mod:`coupling.quadrature`) and the pressures acting on the current
surface (Nanson: n da = J F^-T N dA, F = I + grad du); Jacobian: the RVEs' tangent on the engineering
strains (:mod:`coupling.voigt`), the platens' penalty and the follower pressures' load stiffness.
"""
import time
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
import dolfinx.fem.petsc  # noqa: F401 (fem.petsc)
from mpi4py import MPI
from petsc4py import PETSc

from coupling.voigt import strain_voigt


@dataclass
class MechanicsForms:
    residual: object        # compiled R(v)
    jacobian: object        # compiled dR/du (with the material tangent)
    internal: object        # compiled int P : grad v (reactions, force scale)
    external: object = None  # compiled loads (force scale), None without loads
    residual_ufl: object = None  # the residual's UFL form (for measures restricted to some cells)


def mechanics_forms(q, du, boundaries, loads, platens, modulus, length_of, extra=None):
    """Compiled forms of the problem on quadrature map ``q`` for the increment ``du`` (a function of V).

    ``extra``: a UFL form added to the residual (e.g. the pore pressure's, :mod:`coupling.porous`), its
    derivative in ``du`` to the Jacobian.

    ``boundaries``: :class:`coupling.conditions.Boundaries`; ``loads``: Pressure conditions; ``platens``:
    Platen conditions, whose default stiffness is 1e4 x ``modulus`` (Pa) x the boundary's length
    ``length_of(name)`` (m)."""
    V, msh = du.function_space, du.function_space.mesh
    v, w = ufl.TestFunction(V), ufl.TrialFunction(V)
    ds, tag_of = boundaries.measure([ld.where for ld in loads] + [pl.where for pl in platens])
    n = ufl.FacetNormal(msh)
    F = ufl.Identity(msh.geometry.dim) + ufl.grad(du)
    nanson = ufl.det(F) * ufl.dot(ufl.inv(F).T, n)  # current normal x current / reference facet size
    ext = 0
    for ld in loads:  # follower pressures, on the current surface
        ext += ufl.inner(-ld.value * nanson, v) * ds(tag_of[ld.where])
    # rigid platens: penalty on the derivative of the increment along the boundary (2D: the tangent n x e_z)
    tangent_dir = ufl.as_vector([n[1], -n[0]])
    penalty = 0
    for pl in platens:
        k = pl.stiffness if pl.stiffness is not None else 1e4 * modulus
        k_form = fem.Constant(msh, PETSc.ScalarType(k * length_of(pl.where)))
        penalty += k_form * ufl.dot(ufl.grad(du[pl.component]), tangent_dir) * \
            ufl.dot(ufl.grad(v[pl.component]), tangent_dir) * ds(tag_of[pl.where])
    stiff = ufl.inner(ufl.dot(q.tangent, strain_voigt(w)), strain_voigt(v)) * q.dx
    if platens:
        stiff += ufl.derivative(penalty, du, w)
    if loads:  # the follower pressures' load stiffness
        stiff -= ufl.derivative(ext, du, w)
    internal = ufl.inner(q.piola, ufl.grad(v)) * q.dx
    f_int = fem.form(internal)
    residual = internal
    if extra is not None:
        residual += extra
        stiff += ufl.derivative(extra, du, w)
    if platens:
        residual += penalty
    if loads:
        residual -= ext
    return MechanicsForms(residual=fem.form(residual) if (loads or platens or extra is not None) else f_int,
                          jacobian=fem.form(stiff),
                          internal=f_int, external=fem.form(ext) if loads else None, residual_ufl=residual)


class LinearizedProblem:
    """The assembled residual vector b and Jacobian matrix of ``forms`` with the Dirichlet conditions ``bcs``
    (on the increment), solved by MUMPS LU; assembly and solve seconds are added to ``timing``."""

    def __init__(self, forms, bcs, configuration, timing):
        self.forms, self.bcs, self.configuration, self.timing = forms, bcs, configuration, timing
        self.comm = configuration.comm
        self.A = fem.petsc.create_matrix(forms.jacobian)
        self.b = fem.petsc.create_vector(forms.residual)
        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setOperators(self.A)
        self.ksp.setType("preonly")
        self.ksp.getPC().setType("lu")
        self.ksp.getPC().setFactorSolverType("mumps")
        V = configuration.V
        self._owned = V.dofmap.index_map.size_local * V.dofmap.index_map_bs

    def residual(self, du):
        """Assemble -R(du) into b (Dirichlet rows: the prescribed increment's shortfall); return ||b|| relative
        to the force scale (the larger norm of the internal and the external force vectors)."""
        t0 = time.perf_counter()
        with self.b.localForm() as loc:
            loc.set(0.0)
        fem.petsc.assemble_vector(self.b, self.forms.residual)
        fem.petsc.apply_lifting(self.b, [self.forms.jacobian], bcs=[self.bcs], x0=[du.vector], scale=-1.0)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.b.scale(-1.0)
        fem.petsc.set_bc(self.b, self.bcs, x0=du.vector, scale=1.0)
        res = self.b.norm() / self._force_scale()
        self.timing["assemble_seconds"] += time.perf_counter() - t0
        return res

    def _force_scale(self):
        s = self.configuration.assembled(self.forms.internal).norm()
        if self.forms.external is not None:
            s = max(s, self.configuration.assembled(self.forms.external).norm())
        return max(s, 1e-30)

    def solve(self, ddu):
        """Solve J ddu = b (Jacobian assembled now); return a copy of ddu's vector (for Aitken)."""
        t0 = time.perf_counter()
        self.A.zeroEntries()
        fem.petsc.assemble_matrix(self.A, self.forms.jacobian, bcs=self.bcs)
        self.A.assemble()
        t1 = time.perf_counter()
        self.ksp.solve(self.b, ddu.vector)
        self.timing["solve_seconds"] += time.perf_counter() - t1
        self.timing["assemble_seconds"] += t1 - t0
        ddu.x.scatter_forward()
        return ddu.vector.copy()

    def norm(self, array):
        """Euclidean norm over all ranks of a dof array (owned entries), from the array itself (PETSc's cached
        Vec norms do not see changes made through dolfinx's numpy view of the same memory)."""
        n = self._owned
        return float(np.sqrt(self.comm.allreduce(float(np.dot(array[:n], array[:n])), op=MPI.SUM)))
