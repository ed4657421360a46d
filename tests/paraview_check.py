"""Run by pvpython: open an XDMF file as a user would, warp it by displacement, colour by a cell field.

Usage: pvpython paraview_check.py FILE FIELD.  Prints one JSON line ``RESULT {...}``: the reader's output
type and block count, the cell and point arrays of the warped output at the last time, the number of cells,
and the colour range of FIELD on the warped output (the test compares them with the data).
"""
import json
import sys

from paraview.simple import WarpByVector, XDMFReader, servermanager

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
                                  range=list(rng), bounds=list(bounds))))
