"""YADE side of the FEM x DEM coupling: one periodic 2D disc RVE per Gauss point.

Nothing here imports dolfinx.  Modules that drive YADE import
:mod:`yade_rve.yade_env`; :mod:`yade_rve.exchange` (the data crossing the
process boundary) needs only numpy.
"""
