"""Run by pvpython: open an XDMF file as a user would, warp it by displacement, colour by a cell field.

Usage: pvpython paraview_check.py FILE FIELD.  Prints one JSON line ``RESULT {...}``: the reader's output
type and block count, the cell and point arrays of the warped output at the last time, the number of cells,
the colour range of FIELD on the warped output (the test compares them with the data), and the warped
output's size (area in 2D, volume in 3D) as ParaView's cells interpolate their nodes (quadrilaterals and
hexahedra, linear or quadratic: 3-point Gauss rule per direction on VTK's own shape functions; None for
other cells), which tells a wrong node order of curved cells from a right one.
"""
import json
import sys

import numpy as np

from paraview.simple import WarpByVector, XDMFReader, servermanager



def size(grid):
    """Sum over the cells of |det J| integrated on VTK's parametric cell [0, 1]^d (None unless every cell is a
    quadrilateral or hexahedron, of any order)."""
    g, w = np.polynomial.legendre.leggauss(3)
    g, w = (g + 1) / 2, w / 2
    total = 0.0
    for i in range(grid.GetNumberOfCells()):
        cell = grid.GetCell(i)
        if "Quad" not in cell.GetClassName() and "Hexahedron" not in cell.GetClassName():
            return None
        d, n = cell.GetCellDimension(), cell.GetNumberOfPoints()
        x = np.array([cell.GetPoints().GetPoint(k) for k in range(n)])[:, :d]
        for idx in np.ndindex(*([3] * d)):
            derivs = [0.0] * (d * n)
            cell.InterpolateDerivs([g[j] for j in idx] + [0.0] * (3 - d), derivs)
            total += np.prod([w[j] for j in idx]) * abs(np.linalg.det(np.reshape(derivs, (d, n)) @ x))
    return total


path, field = sys.argv[1], sys.argv[2]
reader = XDMFReader(FileNames=[path])
times = list(reader.TimestepValues)
reader.UpdatePipeline(times[-1])
data = servermanager.Fetch(reader)
warp = WarpByVector(Input=reader, Vectors=["POINTS", "displacement"])
warp.UpdatePipeline(times[-1])
warped = servermanager.Fetch(warp)
info = warp.GetDataInformation()
rng = warp.CellData[field].GetRange()
cell = [warp.CellData.GetArray(i).Name for i in range(len(warp.CellData))]
point = [warp.PointData.GetArray(i).Name for i in range(len(warp.PointData))]
bounds = info.GetBounds()
print("RESULT " + json.dumps(dict(reader_type=data.GetClassName(), warped_type=warped.GetClassName(),
                                  times=times, cells=info.GetNumberOfCells(), cell_arrays=cell, point_arrays=point,
                                  range=list(rng), bounds=list(bounds), size=size(warped))))
