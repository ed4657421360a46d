"""Import YADE into the running (Debian) Python interpreter.

YADE 2023.02a ships its Python package outside ``sys.path``; this module
adds it once and re-exports the objects the RVE code needs.  Only modules
of :mod:`yade_rve` that really drive a scene import this module, so the
package (and its exchange format) stays importable without YADE.

Start-up cost: ``yade.runtime`` imports IPython (about 0.3 s, a third of
``import yade``) only to read its version number.  No process here runs an
interactive shell, so while YADE is imported a placeholder module carrying
the installed IPython's version stands in for it and is removed right after:
a later ``import IPython`` gets the real one.

Temporary folder: ``import yade`` creates a folder ``/tmp/yade-XXXXXX`` for its temporary files and
only YADE's own launcher removes it.  Here the process that imported YADE removes it when it exits
(:func:`remove_temp_folder`; the persistent worker, which ends with ``os._exit``, calls it itself), so
that runs do not leave one empty folder per YADE process behind.
"""
import atexit
import importlib.util
import os
import shutil
import sys
import types

YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"
os.environ.setdefault("OMP_NUM_THREADS", "1")
if os.path.isdir(YADE_PY) and YADE_PY not in sys.path:
    sys.path.insert(1, YADE_PY)


def _ipython_version():
    """The installed IPython's version, from its .dist-info folder name (importlib.metadata costs 20 ms), or None."""
    spec = importlib.util.find_spec("IPython")
    if spec is None or not spec.origin:
        return None
    site = os.path.dirname(os.path.dirname(spec.origin))
    for name in os.listdir(site):
        if name.lower().startswith("ipython-") and name.endswith((".dist-info", ".egg-info")):
            return name[len("ipython-"):].rsplit(".", 1)[0].split("-")[0]  # ipython-8.5.0[-py3.11].dist-info
    return None


def _ipython_placeholder():
    """A module named IPython with the installed IPython's version (what yade.runtime reads), or None."""
    if "IPython" in sys.modules:
        return None
    version = _ipython_version()
    if version is None:
        return None  # YADE then imports the real thing as usual
    module = types.ModuleType("IPython", "placeholder while YADE starts (see yade_rve.yade_env)")
    module.__version__ = version
    return module


_placeholder = _ipython_placeholder()
if _placeholder is not None:
    sys.modules["IPython"] = _placeholder
try:
    import yade  # noqa: E402,F401
finally:
    if _placeholder is not None and sys.modules.get("IPython") is _placeholder:
        del sys.modules["IPython"]
from yade import O, utils  # noqa: E402,F401
from yade.minieigenHP import Matrix3, Vector3  # noqa: E402,F401
from yade.wrapper import (  # noqa: E402,F401
    Bo1_Sphere_Aabb, FrictMat, ForceResetter, InsertionSortCollider,
    InteractionLoop, Ig2_Sphere_Sphere_ScGeom, Ip2_FrictMat_FrictMat_FrictPhys,
    Law2_ScGeom_FrictPhys_CundallStrack, NewtonIntegrator, PeriTriaxController,
)


def _temp_folder():
    """The folder YADE made for its temporary files at import (``/tmp/yade-XXXXXX``), or None."""
    folder = os.path.dirname(O.tmpFilename())
    return folder if os.path.basename(folder).startswith("yade-") else None


TEMP_FOLDER = _temp_folder()
_OWNER = os.getpid()


def remove_temp_folder(last_of_chain=False):
    """Remove YADE's temporary folder (see the module doc): at the exit of the process that imported YADE, or
    when ``last_of_chain`` (the last of a chain of forks that share the folder, e.g. a persistent worker
    told to quit)."""
    if TEMP_FOLDER and (last_of_chain or os.getpid() == _OWNER):
        shutil.rmtree(TEMP_FOLDER, ignore_errors=True)


atexit.register(remove_temp_folder)
