"""fields.xdmf + fields.h5: one dataset per time step holding every field, on the mesh written once.

dolfinx's XDMFFile writes one temporal collection per function, which ParaView shows as overlapping
blocks (colouring by one field draws the others over it; Warp By Vector drops the cell fields).  Here the
file holds a single temporal collection; each time step is one grid with the (initial) mesh, the nodal
``displacement`` (3 components, z = 0 in 2D, for Warp By Vector) and every cell field, so that ParaView's
XDMF reader gives one dataset and meshio's TimeSeriesReader reads every field.  The mesh is stored once in
``/Mesh`` and referenced by every step; curved (nine-node, 27-node) cells keep their geometry.

Parallel: every rank sends its owned cells and its nodes (by their input index, rank-independent) to
rank 0, which alone writes (h5py, no MPI-HDF5 needed; the data are one value per cell and node).  After each
step the datasets are flushed and the .xdmf is rewritten atomically, so a killed run leaves a readable file.
"""
import os

import numpy as np

from yade_rve.file_io import atomic_write_text

from coupling.specimen import H27_NODES

# dolfinx's node order -> VTK/XDMF order, and the XDMF topology name, by (cell name, nodes per cell)
CELLS = {("quadrilateral", 4): ("Quadrilateral", [0, 1, 3, 2]),
         ("quadrilateral", 9): ("Quadrilateral_9", [0, 1, 3, 2, 4, 6, 7, 5, 8]),
         ("triangle", 3): ("Triangle", [0, 1, 2]),
         ("triangle", 6): ("Triangle_6", [0, 1, 2, 5, 3, 4]),
         ("hexahedron", 8): ("Hexahedron", [0, 1, 3, 2, 4, 5, 7, 6])}
# VTK's node positions of a 27-node hexahedron (vtkTriQuadraticHexahedron's parametric coordinates x 2, which
# ParaView's Hexahedron_27 uses): vertices, edges, faces x = 0, x = 1, y = 0, y = 1, z = 0, z = 1, centre
_VTK_H27 = ((0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0), (0, 0, 2), (2, 0, 2), (2, 2, 2), (0, 2, 2),
            (1, 0, 0), (2, 1, 0), (1, 2, 0), (0, 1, 0), (1, 0, 2), (2, 1, 2), (1, 2, 2), (0, 1, 2),
            (0, 0, 1), (2, 0, 1), (2, 2, 1), (0, 2, 1),
            (0, 1, 1), (2, 1, 1), (1, 0, 1), (1, 2, 1), (1, 1, 0), (1, 1, 2), (1, 1, 1))
CELLS[("hexahedron", 27)] = ("Hexahedron_27", [H27_NODES.index(p) for p in _VTK_H27])
TYPES = {1: "Scalar", 3: "Vector", 9: "Tensor"}


class FieldSeries:
    """The time series of fields on mesh ``msh`` (its current geometry taken as the initial one) in ``path``."""

    def __init__(self, msh, path):
        self.comm, self.path = msh.comm, os.path.abspath(path)
        self.h5_path = self.path[: -len(".xdmf")] + ".h5" if self.path.endswith(".xdmf") else self.path + ".h5"
        tdim = msh.topology.dim
        self.n_own = msh.topology.index_map(tdim).size_local
        self.cell_ids = np.asarray(msh.topology.original_cell_index[: self.n_own], dtype=np.int64)
        self.node_ids = np.asarray(msh.geometry.input_global_indices, dtype=np.int64)
        gdm = msh.geometry.dofmap
        nodes = np.array([gdm.links(c) for c in range(self.n_own)], dtype=np.int64).reshape(self.n_own, -1)
        name, perm = CELLS[(msh.topology.cell_type.name, nodes.shape[1])]
        self.topology_type, self.per, self.gdim = name, nodes.shape[1], msh.geometry.dim
        cells = self.node_ids[nodes][:, perm]
        x = msh.geometry.x[:, : self.gdim]
        parts = self.comm.gather((self.cell_ids, cells, self.node_ids, x), root=0)
        self.steps, self.h5 = [], None
        if self.comm.rank == 0:
            import h5py
            self.n_cells = sum(len(p[0]) for p in parts)
            self.n_nodes = int(max(p[2].max(initial=-1) for p in parts)) + 1
            topology = np.zeros((self.n_cells, cells.shape[1]), dtype=np.int64)
            geometry = np.zeros((self.n_nodes, self.gdim))
            for ids, c, nid, xx in parts:
                topology[ids] = c
                geometry[nid] = xx
            os.makedirs(os.path.dirname(self.path), exist_ok=True)
            self.h5 = h5py.File(self.h5_path, "w")
            self.h5["/Mesh/topology"] = topology
            self.h5["/Mesh/geometry"] = geometry
            self.h5.flush()

    def write(self, t, node_values, cell_values):
        """Write time ``t``: ``node_values`` {name: (local geometry nodes, k)} and ``cell_values`` {name: (owned
        cells[, k])}; a (n, 4) cell field is a 2D tensor [xx, xy, yx, yy], written as 3 x 3.  Collective."""
        parts = self.comm.gather(({n: np.asarray(v) for n, v in node_values.items()},
                                  {n: np.asarray(v) for n, v in cell_values.items()}, self.cell_ids, self.node_ids),
                                 root=0)
        if self.comm.rank != 0:
            return
        k = len(self.steps)
        attributes = []
        for name in node_values:
            data = self._assemble([(p[0][name], p[3]) for p in parts], self.n_nodes)
            attributes.append(self._dataset(k, name, _padded(data), "Node"))
        for name in cell_values:
            data = self._assemble([(p[1][name], p[2]) for p in parts], self.n_cells)
            attributes.append(self._dataset(k, name, _padded(data), "Cell"))
        self.h5.flush()
        self.steps.append((float(t), attributes))
        atomic_write_text(self.path, self._xml())

    @staticmethod
    def _assemble(pieces, n):
        first = np.asarray(pieces[0][0])
        out = np.zeros((n,) + first.shape[1:])
        for values, ids in pieces:
            out[ids] = np.asarray(values).reshape((len(ids),) + first.shape[1:])
        return out

    def _dataset(self, k, name, data, centre):
        where = f"/Step/{k}/{name}"
        if where in self.h5:
            del self.h5[where]
        self.h5[where] = data
        dims = " ".join(map(str, data.shape))
        kind = TYPES[data.shape[1] if data.ndim > 1 else 1]
        return (f'<Attribute Name="{name}" AttributeType="{kind}" Center="{centre}">'
                f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="8" Format="HDF">'
                f'{os.path.basename(self.h5_path)}:{where}</DataItem></Attribute>')

    def _xml(self):
        h5 = os.path.basename(self.h5_path)
        per = self.per
        mesh = (f'<Topology TopologyType="{self.topology_type}" NumberOfElements="{self.n_cells}" '
                f'NodesPerElement="{per}"><DataItem Dimensions="{self.n_cells} {per}" NumberType="Int" '
                f'Precision="8" Format="HDF">{h5}:/Mesh/topology</DataItem></Topology>'
                f'<Geometry GeometryType="{"XY" if self.gdim == 2 else "XYZ"}"><DataItem Dimensions="{self.n_nodes} '
                f'{self.gdim}" NumberType="Float" Precision="8" Format="HDF">{h5}:/Mesh/geometry</DataItem></Geometry>')
        grids = "\n".join(f'    <Grid Name="step {i}" GridType="Uniform">{mesh}<Time Value="{t!r}"/>'
                          + "".join(att) + "</Grid>" for i, (t, att) in enumerate(self.steps))
        return ('<?xml version="1.0"?>\n<Xdmf Version="3.0">\n <Domain>\n'
                '  <Grid Name="fields" GridType="Collection" CollectionType="Temporal">\n'
                f"{grids}\n  </Grid>\n </Domain>\n</Xdmf>\n")

    def close(self):
        if self.h5 is not None:
            self.h5.close()
            self.h5 = None


def _padded(data):
    """Point vectors to 3 components (z = 0), 2D tensors (n, 4) to 3 x 3 (n, 9); scalars as they are."""
    if data.ndim == 1 or data.shape[1] in (1, 3, 9):
        return data
    if data.shape[1] == 2:
        return np.column_stack([data, np.zeros(len(data))])
    if data.shape[1] == 4:
        out = np.zeros((len(data), 9))
        out[:, [0, 1, 3, 4]] = data
        return out
    raise ValueError(f"no XDMF attribute type for {data.shape[1]} components")
