"""Boundary conditions of a load step: named boundaries, Dirichlet increments, platens, pressures.

Boundaries are named by marker functions of the (dim, n) coordinates; a name starting ``point:`` selects
vertices only (e.g. a point fixed against rigid motion).  Dirichlet conditions prescribe the *increment*
of a displacement component in each load step (m per full step, times a profile); a fraction of a step
(a cut, a turning point) scales every increment alike.  Units SI.
"""
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem, mesh as dmesh


@dataclass
class Dirichlet:
    """Displacement component ``component`` on boundary ``where`` moves by ``per_step`` (m) each full step,
    times ``profile(x)`` (a function of the (3, n) coordinates, default 1) if given.  ``per_step`` may be
    changed between steps (e.g. reversed)."""
    where: str
    component: int
    per_step: float = 0.0
    profile: object = None


@dataclass
class Platen:
    """A rigid platen: displacement component ``component`` stays uniform along boundary ``where``.

    Imposed by a penalty on its derivative along the boundary, ``stiffness`` (N/m) times the
    boundary's length in Pa: default 1e4 x the initial mean tangent modulus.  The penalty forces sum to
    zero, so the boundary's resultant force is unchanged; a load on it is shared as a rigid platen would.
    """
    where: str
    component: int
    stiffness: float = None


@dataclass
class Pressure:
    """Normal pressure (Pa, compression positive) on boundary ``where``, on the current configuration."""
    where: str
    value: float


@dataclass
class TaggedFacets:
    """A boundary given by its facets (local indices), e.g. a physical group of a mesh file; its vertices are
    those of the facets."""
    facets: np.ndarray


class Boundaries:
    """The named boundaries of a mesh: their facets and vertices, dofs and facet measures.

    ``markers`` {name: marker(x), a tuple of markers (the union of their facets: a facet must lie wholly on
    one of them, so that a boundary of two opposite edges does not take in the facet that joins them), or
    TaggedFacets}."""

    def __init__(self, msh, markers):
        self.msh = msh
        tdim, fdim = msh.topology.dim, msh.topology.dim - 1
        msh.topology.create_connectivity(fdim, tdim)
        msh.topology.create_connectivity(0, tdim)
        msh.topology.create_connectivity(fdim, 0)
        f2v = msh.topology.connectivity(fdim, 0)
        self.facets, self.vertices = {}, {}
        for name, m in markers.items():
            if isinstance(m, TaggedFacets):
                facets = np.unique(np.asarray(m.facets, dtype=np.int32))
                self.facets[name] = facets
                self.vertices[name] = np.unique(np.concatenate([f2v.links(f) for f in facets])
                                                if len(facets) else np.zeros(0, np.int32)).astype(np.int32)
            else:  # a marker, or a tuple of markers: the union of their facets (and vertices)
                parts = m if isinstance(m, tuple) else (m,)
                self.facets[name] = np.unique(np.concatenate(
                    [dmesh.locate_entities_boundary(msh, fdim, p) for p in parts])).astype(np.int32)
                self.vertices[name] = np.unique(np.concatenate(
                    [dmesh.locate_entities_boundary(msh, 0, p) for p in parts])).astype(np.int32)

    def dofs(self, where, sub):
        """Dofs of (sub)space ``sub`` on boundary ``where`` (a name starting "point:" selects vertices only)."""
        if where.startswith("point:"):
            return fem.locate_dofs_topological(sub, 0, self.vertices[where])
        return fem.locate_dofs_topological(sub, self.msh.topology.dim - 1, self.facets[where])

    def measure(self, names):
        """(ds, {name: subdomain id}): a facet measure over the named (non-overlapping) boundaries."""
        tag_of, idx, val = {}, [], []
        for i, name in enumerate(dict.fromkeys(names), start=1):
            tag_of[name] = i
            idx.append(self.facets[name])
            val.append(np.full(len(self.facets[name]), i, dtype=np.int32))
        if not idx:
            idx, val = [np.zeros(0, np.int32)], [np.zeros(0, np.int32)]
        idx, val = np.concatenate(idx), np.concatenate(val)
        order = np.argsort(idx)
        tags = dmesh.meshtags(self.msh, self.msh.topology.dim - 1, idx[order].astype(np.int32), val[order])
        return ufl.Measure("ds", domain=self.msh, subdomain_data=tags), tag_of


class DirichletIncrements:
    """dolfinx Dirichlet conditions on the step increments of space V, one function on the collapsed
    subspace per condition (a Constant would not do for serendipity elements, whose edge dofs are moments)."""

    def __init__(self, V, boundaries, specs):
        self.specs, self.values, self.bcs = list(specs), [], []
        for bc in self.specs:
            sub = V.sub(bc.component)
            collapsed, _ = sub.collapse()
            g = fem.Function(collapsed)
            dofs = boundaries.dofs(bc.where, (sub, collapsed))
            self.values.append(g)
            self.bcs.append(fem.dirichletbc(g, dofs, sub))

    def set(self, fraction):
        """Set every Dirichlet increment to ``fraction`` of its per-step value (times its profile)."""
        for bc, g in zip(self.specs, self.values):
            value = bc.per_step * fraction
            if bc.profile is None:
                g.interpolate(lambda x: np.full(x.shape[1], value))
            else:
                g.interpolate(lambda x: value * np.asarray(bc.profile(x), dtype=float))

    def drive(self, fraction):
        """The Dirichlet increments of a (sub)step, as a vector (for scaling the predictor)."""
        return np.array([bc.per_step * fraction for bc in self.specs])
