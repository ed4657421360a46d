"""dolfinx side of the FEM x DEM coupling (never imports YADE).

Modules, by concern (docs/architecture.md shows one load step through them):

* the problem: ``voigt`` (component order, the dimension in one place), ``quadrature`` (quadrature-space
  fields and Gauss-point ids), ``conditions`` (boundaries, Dirichlet increments, platens, pressures),
  ``forms`` (residual and Jacobian), ``configuration`` (measures and mesh motion), ``newton`` (the
  Newton loop with Aitken relaxation and step cutting), ``solver`` (the multiscale system it drives);
* the RVEs behind the exchange: ``farms`` (interface and registry), ``persistent_farm``,
  ``batch_farm``, ``elastic_farm`` (test double), ``processes``, ``rve_files`` (prepared RVEs and
  pure-DEM references made by the YADE side in subprocesses);
* the scenes: ``specimen`` (the interface), ``biaxial``, ``simple_shear``, ``cavity``;
* a run: ``options`` (CLI), ``run`` (the step loop, resume), ``outputs``, ``checkpoint``.
"""
import os

# hwloc's OpenGL plugin (loaded by Open MPI's start-up) connects to every X display :0, :1, ... it finds; an
# X server that stops meanwhile (a render's Xvfb, here or in a run beside it) kills the process ("X connection
# to :1 broken").  The topology does not need it.
os.environ.setdefault("HWLOC_COMPONENTS", "-gl")

if "OMPI_COMM_WORLD_SIZE" not in os.environ:
    # Not started by mpirun: a single process on one machine.  Keep Open MPI off the network,
    # or its singleton start-up forks an orted daemon and a TCP transport that listen on all
    # interfaces.  (Under mpirun, the launcher's own settings apply.)
    os.environ.setdefault("OMPI_MCA_ess_singleton_isolated", "1")
    os.environ.setdefault("OMPI_MCA_btl", "self,vader")
