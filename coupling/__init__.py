"""dolfinx side of the FEM x DEM coupling (never imports YADE).

Modules: ``quadrature`` (quadrature-space fields and Gauss-point ids),
``solver`` (Newton loop with step cutting, boundary conditions), ``farms``
(RVE farms behind the exchange), ``specimen`` (the biaxial specimen),
``run`` (options, progress and outputs of a run), ``checkpoint``,
``compare`` (pure-DEM comparison), ``rve_files`` (prepared RVEs and
pure-DEM references made by the YADE side in subprocesses).
"""
import os

if "OMPI_COMM_WORLD_SIZE" not in os.environ:
    # Not started by mpirun: a single process on one machine.  Keep Open MPI off the network,
    # or its singleton start-up forks an orted daemon and a TCP transport that listen on all
    # interfaces.  (Under mpirun, the launcher's own settings apply.)
    os.environ.setdefault("OMPI_MCA_ess_singleton_isolated", "1")
    os.environ.setdefault("OMPI_MCA_btl", "self,vader")
