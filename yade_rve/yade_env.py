"""Import YADE into the running (Debian) Python interpreter.

YADE 2023.02a ships its Python package outside ``sys.path``; this module
adds it once and re-exports the objects the RVE code needs.  Only modules
of :mod:`yade_rve` that really drive a scene import this module, so the
package (and its exchange format) stays importable without YADE.
"""
import os
import sys

YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"
os.environ.setdefault("OMP_NUM_THREADS", "1")
if os.path.isdir(YADE_PY) and YADE_PY not in sys.path:
    sys.path.insert(1, YADE_PY)

import yade  # noqa: E402,F401
from yade import O, utils  # noqa: E402,F401
from yade import pack  # noqa: E402,F401
from yade.minieigenHP import Matrix3, Vector3  # noqa: E402,F401
from yade.wrapper import (  # noqa: E402,F401
    Bo1_Sphere_Aabb, FrictMat, ForceResetter, InsertionSortCollider,
    InteractionLoop, Ig2_Sphere_Sphere_ScGeom, Ip2_FrictMat_FrictMat_FrictPhys,
    Law2_ScGeom_FrictPhys_CundallStrack, NewtonIntegrator, PeriTriaxController,
)
