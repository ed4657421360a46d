"""Meshes from Gmsh: read a ``.msh`` file (or a model built with the gmsh API) with its physical groups.

Supported cells: 3- and 6-node triangles, 4- and 9-node quadrilaterals (2D), 8-node hexahedra (3D).  The
physical groups of dimension tdim - 1 name the boundaries (``TaggedFacets``) that a scene's conditions use.
A problem with the mesh (unreadable, an unsupported cell, a missing physical group, an inverted cell, cells of
lower degree than the scene's elements) raises :class:`MeshError` with a message naming it, before any RVE is loaded.
"""
import numpy as np
from mpi4py import MPI

from coupling.conditions import TaggedFacets

SUPPORTED = {("triangle", 1), ("triangle", 2), ("quadrilateral", 1), ("quadrilateral", 2), ("hexahedron", 1)}


class MeshError(ValueError):
    """The mesh cannot be used (the message says why)."""


def _names(gmsh, dim):
    """{physical name: tag} of the model's physical groups of dimension ``dim``."""
    return {gmsh.model.getPhysicalName(d, t): t for d, t in gmsh.model.getPhysicalGroups(dim)}


def model_mesh(gmsh, comm, gdim, required=(), degree=1, regions=False):
    """(mesh, {boundary name: TaggedFacets}) of the current gmsh model (built on rank 0), partitioned over
    ``comm``; ``required``: the boundary names the scene needs (MeshError if one is missing); ``degree``: the
    geometry degree its elements need (that of the displacement element, which the updated mesh follows at
    every node: MeshError if the cells' is lower).  ``regions``: also return {region name: this rank's local
    cell indices} of the physical groups of the mesh's own dimension (e.g. a zone of other RVEs)."""
    from dolfinx.io import gmshio
    names = zones = None
    if comm.rank == 0:
        tdim = max(d for d, _ in gmsh.model.getEntities())
        names = (tdim, _names(gmsh, tdim - 1))
        zones = _names(gmsh, tdim)
    tdim, names = comm.bcast(names, root=0)
    zones = comm.bcast(zones, root=0)
    missing = [n for n in required if n not in names]
    if missing:
        raise MeshError(f"no physical group {', '.join(map(repr, missing))} of dimension {tdim - 1} "
                        f"(the mesh has {sorted(names) or 'none'})")
    msh, cell_tags, facet_tags = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=gdim)
    cell = (msh.topology.cell_type.name, msh.geometry.cmap.degree)
    if cell not in SUPPORTED:
        raise MeshError(f"cells of type {cell[0]} of degree {cell[1]} are not supported "
                        f"({', '.join(f'{c} degree {d}' for c, d in sorted(SUPPORTED))})")
    if cell[1] < degree:
        raise MeshError(f"its cells are of degree {cell[1]} ({cell[0]}), but the scene's elements are of degree "
                        f"{degree} (six-node triangles, nine-node quadrilaterals), and the mesh must follow their "
                        f"displacement at every node: make it second-order (gmsh -2 -order 2 FILE.geo, or gmsh "
                        f"FILE.msh -order 2 -save)")
    check_orientation(msh)
    faces = {n: TaggedFacets(facet_tags.indices[facet_tags.values == t]) for n, t in names.items()}
    if regions:
        return msh, faces, {n: cell_tags.indices[cell_tags.values == t] for n, t in zones.items()}
    return msh, faces


def read_msh(path, comm, gdim, required=(), degree=1):
    """(mesh, {boundary name: TaggedFacets}) of the Gmsh file ``path`` (read on rank 0); MeshError if it
    cannot be used (see model_mesh)."""
    import os
    err = None
    if comm.rank == 0 and not os.path.isfile(path):
        err = f"{path}: no such file"
    err = comm.bcast(err, root=0)
    if err:
        raise MeshError(err)
    import gmsh
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        if comm.rank == 0:
            try:
                gmsh.open(str(path))
            except Exception as e:  # gmsh raises a bare Exception
                err = f"{path}: gmsh cannot read it ({e})"
        err = comm.bcast(err, root=0)
        if err:
            raise MeshError(err)
        return model_mesh(gmsh, comm, gdim, required, degree)
    finally:
        gmsh.finalize()


def check_orientation(msh):
    """MeshError if a cell is degenerate or inverted: the Jacobian determinant of the geometry map at each
    cell's first corner must be non-zero and of one sign over the whole mesh."""
    x = msh.geometry.x
    dofmap = msh.geometry.dofmap
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local
    corners = {"triangle": (0, 1, 2), "quadrilateral": (0, 1, 2), "hexahedron": (0, 1, 2, 4)}
    idx = corners[msh.topology.cell_type.name]
    dets = np.empty(n)
    for c in range(n):
        p = x[dofmap.links(c)[list(idx)], :tdim]
        dets[c] = np.linalg.det(np.array([p[k] - p[0] for k in range(1, tdim + 1)]))
    scale = msh.comm.allreduce(float(np.abs(dets).max()) if n else 0.0, op=MPI.MAX)
    pos, neg = (msh.comm.allreduce(int(np.sum(sel)), op=MPI.SUM)
                for sel in (dets > 1e-12 * scale, dets < -1e-12 * scale))
    total = msh.comm.allreduce(n, op=MPI.SUM)
    if pos + neg < total:
        raise MeshError(f"{total - pos - neg} cell(s) are degenerate (zero Jacobian)")
    if pos and neg:
        raise MeshError(f"{min(pos, neg)} cell(s) are inverted (their orientation is opposite to the other "
                        f"{max(pos, neg)})")
