"""yade-batch job: one RVE evaluation in a fresh YADE process (the design's file-based path).

Run by ``yade-batch TABLE yade_rve/batch_job.py``; each table line gives
``state`` (converged .xml.bz2), ``trial`` (where to save the trial state),
``result`` (.npz with stress, tangent, info and micro state), the increment
``dh00 ... dh22`` (d(du)/dx padded to 3 x 3 with zeros, see :mod:`yade_rve.exchange`), ``rate``
(strain per DEM step), ``relax`` (unbalanced-force tolerance or None), ``tail`` (RVE.begin) and ``mode``:
``evaluate``; ``continue``, a continued evaluation of the step whose first increment is ``fh00 ... fh22``
(RVE.apply); or ``state`` for the stress and Eq. 5 tangent of ``state`` itself (no DEM
step, no trial file; info zero).
Outputs are written atomically, so a crashed job leaves no partial result.  The job imports ``yade_rve``:
this checkout on ``PYTHONPATH`` (the batch farm sets it) or the package installed.
"""

import numpy as np
from yade import utils

from yade_rve.exchange import batch_job_parameters

utils.readParamsFromTable(**batch_job_parameters(), noTableOk=True)
from yade.params import table

from yade_rve.rve import RVE
from yade_rve import homogenise
from yade_rve.file_io import atomic_path
from yade_rve.exchange import STEP_INFO_KEYS, MICRO_KEYS

rve = RVE(table.state, strain_per_step=table.rate, relax_tol=table.relax, tail=table.tail)
if table.mode == "state":
    stress, tangent = rve.converged_response()
    info = dict.fromkeys(STEP_INFO_KEYS, 0.0)
    micro = homogenise.micro_state(dim=rve.dim)
else:
    dH, first = (np.array([[getattr(table, f"{c}{i}{j}") for j in range(3)] for i in range(3)])[: rve.dim, : rve.dim]
                 for c in ("dh", "fh"))
    if table.mode == "continue":
        stress, tangent, info = rve.apply(dH, continued=True, first=first)
    else:
        stress, tangent, info = rve.apply(dH)
    micro = rve.commit()  # the trial becomes this process's converged state, saved as the trial file
    rve.save(table.trial)
with atomic_path(table.result) as tmp:
    with open(tmp, "wb") as f:
        np.savez(f, stress=stress, tangent=tangent, info=np.array([info[k] for k in STEP_INFO_KEYS]),
                 micro=np.array([micro[k] for k in MICRO_KEYS]))
