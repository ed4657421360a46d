"""The current configuration: its measures (reaction forces, mean boundary positions, area, lengths, virtual
work) and its motion (updated Lagrangian: the mesh is moved by each converged increment).

Forces are per unit thickness in 2D (N/m), lengths in m; every measure is summed over MPI ranks.
"""
import numpy as np
import ufl
from dolfinx import fem
import dolfinx.fem.petsc  # noqa: F401 (fem.petsc)
from mpi4py import MPI
from petsc4py import PETSc


class Configuration:
    """Measures and motion of mesh ``msh`` with displacement space V and named ``boundaries``."""

    def __init__(self, V, boundaries):
        self.V, self.msh, self.comm, self.boundaries = V, V.mesh, V.mesh.comm, boundaries
        self._measures = {}
        self._vnode = None
        self._node_dofs = self._geometry_to_dofs()

    def _owned(self):
        return self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs

    def assembled(self, form):
        """The vector of linear form ``form`` with ghost contributions summed (a new PETSc Vec)."""
        vec = fem.petsc.assemble_vector(form)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return vec

    def boundary_force(self, f_int, where, component):
        """Resultant of the internal force vector of form ``f_int`` in ``component`` over the nodes of boundary
        ``where``: on a Dirichlet boundary the reaction, on a loaded one the load at convergence."""
        vec = self.assembled(f_int)
        dofs = self.boundaries.dofs(where, self.V.sub(component))
        n_owned = self._owned()
        with vec.localForm() as loc:
            a = loc.array_r
            total = a[dofs[dofs < n_owned]].sum()
        return self.comm.allreduce(float(total), op=MPI.SUM)

    def virtual_work(self, residual, v):
        """The form ``residual`` (internal minus external virtual work) for the field ``v`` of V: on Dirichlet
        boundaries, the work of the reactions on v."""
        vec = self.assembled(residual)
        n_owned = self._owned()
        with vec.localForm() as loc:
            work = float(np.dot(loc.array_r[:n_owned], v.x.array[:n_owned]))
        return self.comm.allreduce(work, op=MPI.SUM)

    def boundary_mean(self, where, component):
        """Mean coordinate (m) of the vertices of boundary ``where`` in ``component``."""
        x = self.msh.geometry.x
        verts = self.boundaries.vertices[where]
        n_own = self.msh.topology.index_map(0).size_local
        own = verts[verts < n_own]
        vnode = self._vertex_nodes()  # vertex -> geometry node, through the cells
        s = self.comm.allreduce(float(x[vnode[own], component].sum()), op=MPI.SUM)
        n = self.comm.allreduce(len(own), op=MPI.SUM)
        return s / max(n, 1)

    def _vertex_nodes(self):
        if self._vnode is None:
            tdim = self.msh.topology.dim
            c2v = self.msh.topology.connectivity(tdim, 0)
            gdm = self.msh.geometry.dofmap
            imap = self.msh.topology.index_map(0)
            vnode = np.zeros(imap.size_local + imap.num_ghosts, dtype=np.int64)
            for c in range(c2v.num_nodes):
                vs = c2v.links(c)
                vnode[vs] = gdm.links(c)[: len(vs)]
            self._vnode = vnode
        return self._vnode

    def _measure_of(self, key, make):
        """Current value of the integral of 1 over ``make(one)`` (compiled once per key, summed over ranks)."""
        if key not in self._measures:
            self._measures[key] = fem.form(make(fem.Constant(self.msh, PETSc.ScalarType(1.0))))
        return self.comm.allreduce(fem.assemble_scalar(self._measures[key]), op=MPI.SUM)

    def area(self):
        """Current area (m^2; volume in 3D) of the domain."""
        return self._measure_of("area", lambda one: one * ufl.dx(domain=self.msh))

    def boundary_length(self, where):
        """Current length (m; area in 3D) of boundary ``where``."""
        def make(one):
            ds, tag_of = self.boundaries.measure([where])
            return one * ds(tag_of[where])
        return self._measure_of(("length", where), make)

    def _geometry_to_dofs(self):
        """For each geometry node, its block dof in the Lagrange space of the geometry's degree.

        The mesh is moved through this space: the increment (of any element, e.g. serendipity, whose
        dofs need not be point values) is interpolated into it, then read at the geometry nodes, so
        curved (degree-2) geometry moves with its edge and interior nodes too."""
        degree = self.msh.geometry.cmap.degree
        Vg = fem.VectorFunctionSpace(self.msh, ("CG", degree))
        gdm = self.msh.geometry.dofmap
        node_dof = np.full(self.msh.geometry.x.shape[0], -1, dtype=np.int64)
        imap = self.msh.topology.index_map(self.msh.topology.dim)
        for c in range(imap.size_local + imap.num_ghosts):
            node_dof[gdm.links(c)] = Vg.dofmap.cell_dofs(c)
        self._move = fem.Function(Vg)
        return node_dof

    def nodal_values(self, w):
        """The values of field ``w`` of V at the geometry nodes, (nodes, dim) (NaN where a node has none)."""
        self._move.interpolate(w)
        self._move.x.scatter_forward()
        d = self._move.x.array.reshape(-1, self.msh.topology.dim)
        out = np.full((len(self._node_dofs), d.shape[1]), np.nan)
        ok = self._node_dofs >= 0
        out[ok] = d[self._node_dofs[ok]]
        return out

    def move(self, du):
        """Move the mesh by the increment ``du`` (a function of V)."""
        d = self.nodal_values(du)
        ok = self._node_dofs >= 0
        self.msh.geometry.x[ok, : d.shape[1]] += d[ok]


class Measures:
    """The current state's measures of a problem that has ``configuration`` (a Configuration),
    ``boundaries`` and ``forms`` (``internal`` and ``residual`` compiled forms): what specimens ask for."""

    def boundary_force(self, where, component):
        """Resultant internal force (N/m) in ``component`` over the nodes of boundary ``where``: on a
        Dirichlet boundary the reaction, on a loaded one the load at convergence."""
        return self.configuration.boundary_force(self.forms.internal, where, component)

    def virtual_work(self, v):
        """The residual (internal minus external virtual work, J/m) for the field ``v`` of V: on Dirichlet
        boundaries, the work of the reactions on v."""
        return self.configuration.virtual_work(self.forms.residual, v)

    def boundary_reaction(self, where, component):
        """The residual's work (N/m) on a unit displacement of boundary ``where``'s dofs in ``component``: on a
        Dirichlet boundary its reaction, including the share of any load on nodes it shares with a loaded
        boundary (which the internal force alone, :meth:`boundary_force`, would count as reaction)."""
        return self.virtual_work(self._push(where, component))

    def _push(self, where, component):
        """The unit field on boundary ``where``'s dofs in ``component`` (made once)."""
        pushes = self.__dict__.setdefault("_pushes", {})
        if (where, component) not in pushes:
            from dolfinx import fem
            push = fem.Function(self.V)
            push.x.array[self.boundaries.dofs(where, self.V.sub(component))] = 1.0
            pushes[(where, component)] = push
        return pushes[(where, component)]

    def boundary_traction(self, where, component):
        """The resultant (N/m) in ``component`` of the force that the cells along boundary ``where`` (those with a
        facet on it) exert on its dofs: the residual of those cells alone, worked on a unit displacement of its
        dofs.  On a Dirichlet boundary it is the integral of the traction on it (the consistent nodal forces),
        as :meth:`boundary_reaction` is but for its end nodes: a node it shares with another prescribed
        boundary (a wall's foot on a fixed base) gets no share of the other boundary's cells."""
        cached = self.__dict__.setdefault("_tractions", {})
        if (where, component) not in cached:
            import ufl
            from dolfinx import fem
            msh = self.V.mesh
            tdim = msh.topology.dim
            msh.topology.create_connectivity(tdim - 1, tdim)
            f2c = msh.topology.connectivity(tdim - 1, tdim)
            along = fem.Function(fem.FunctionSpace(msh, ("DG", 0)))
            facets = self.boundaries.facets[where]
            cells = np.unique(np.concatenate([f2c.links(f) for f in facets])) if len(facets) else []
            dofs = [along.function_space.dofmap.cell_dofs(c)[0] for c in cells]  # (a cell's DG0 dof need not be its index)
            along.x.array[dofs] = 1.0
            along.x.scatter_forward()
            # the residual's own test function (one made here may not be the key ufl.replace matches: the form
            # then came back unweighted, the whole reaction)
            v, = self.forms.residual_ufl.arguments()
            weighted = ufl.replace(self.forms.residual_ufl, {v: along * v})
            if along not in weighted.coefficients():
                raise RuntimeError(f"the traction form of boundary {where!r} lost its cell weight")
            cached[(where, component)] = fem.form(weighted)
        return self.configuration.virtual_work(cached[(where, component)], self._push(where, component))

    def boundary_mean(self, where, component):
        """Mean coordinate (m) of the nodes of boundary ``where`` in ``component`` (current configuration)."""
        return self.configuration.boundary_mean(where, component)

    def area(self):
        """Current area of the domain (m^2)."""
        return self.configuration.area()

    def boundary_length(self, where):
        """Current length (m) of boundary ``where``."""
        return self.configuration.boundary_length(where)

    def boundary_measure(self, names):
        """(ds, {name: subdomain id}): a facet measure over the named (non-overlapping) boundaries."""
        return self.boundaries.measure(names)
