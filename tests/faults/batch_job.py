"""The yade-batch RVE job with faults injected (see tests.faults): run by yade-batch in its place."""
import os

ROOT = os.environ.get("YADE_RVE_ROOT")

from yade import utils

from yade_rve.exchange import batch_job_parameters

utils.readParamsFromTable(**batch_job_parameters(), noTableOk=True)
from yade.params import table

import faults

gp = tuple(int(x) for x in os.path.basename(table.state).split(".")[0].split("_")[1:3])
fault = faults.injected(gp)
faults.fire(fault)
job = os.path.join(ROOT, "yade_rve", "batch_job.py")
exec(compile(open(job).read(), job, "exec"), globals())  # as YADE runs a script (its labels need the builtins)
if fault == "garble":
    with open(table.result, "wb") as f:
        f.write(b"garbage")
elif fault == "nan":
    import numpy as np
    with np.load(table.result) as z:
        data = dict(z)
    data["stress"] = data["stress"] * float("nan")
    with open(table.result, "wb") as f:
        np.savez(f, **data)
