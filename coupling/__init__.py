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
import sys


def _under_debian_python():
    """Make a command of this checkout work whatever ``python3`` ran it.

    Debian's python3-dolfinx is seen only by Debian's /usr/bin/python3, not by a pyenv ``python3`` first on
    PATH.  Under such an interpreter a script of this checkout (``python3 demos/biaxial.py ...``) is run again,
    with the same arguments, by ``scripts/py`` (Debian's Python, this checkout importable); anything else (or
    a second failure) gets an ImportError that says what to do, before any work is done."""
    import importlib.util
    if importlib.util.find_spec("dolfinx") is not None:
        return
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    py = os.path.join(here, "scripts", "py")
    main = getattr(sys.modules.get("__main__"), "__file__", None)
    main = os.path.abspath(main) if main else ""
    if main.startswith(here + os.sep) and os.environ.get("FEMXDEM_RERUN") != "1" and os.access(py, os.X_OK):
        os.environ["FEMXDEM_RERUN"] = "1"  # once: scripts/py failing too ends in the error below
        print(f"{sys.executable} does not see Debian's python3-dolfinx; running this command again with {py}",
              file=sys.stderr, flush=True)
        os.execv(py, [py, main, *sys.argv[1:]])
    raise ImportError(f"dolfinx is not importable by {sys.executable}: install the Debian packages with "
                      f"{os.path.join(here, 'scripts', 'setup.sh')} and run the project's commands with {py} "
                      "(Debian's /usr/bin/python3; a pyenv python3 sees none of them)")


_under_debian_python()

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

# the libraries' INFO chatter (dolfinx's compiler commands) to the run's log, not the terminal
from coupling.progress import install_library_log  # noqa: E402

install_library_log()
