"""dolfinx side of the FEM x DEM coupling (never imports YADE).

Modules: ``quadrature`` (quadrature-space fields and Gauss-point ids),
``solver`` (Newton loop with step cutting, boundary conditions), ``farms``
(RVE farms behind the exchange), ``specimen`` (the biaxial specimen),
``run`` (options, progress and outputs of a run), ``rve_files`` (prepared
RVEs and pure-DEM references made by the YADE side in subprocesses).
"""
