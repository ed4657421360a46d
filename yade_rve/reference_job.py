"""yade-batch job of ``python -m yade_rve references``: prepare one RVE and run one pure-DEM test.

Table columns (all optional): particles, pressure (Pa), seed, loose (0/1), test ('biaxial' or
'simple-shear'), strain (axial or shear strain to reach), rate (strain per DEM step).  The
results go to ``$FEMXDEM_REFERENCES_OUT/line_<table line>/`` (rve.xml.bz2, rve.json, response.csv).  It imports ``yade_rve`` through ``PYTHONPATH``, which
``python -m yade_rve references`` sets.
"""
import os

from yade import utils

utils.readParamsFromTable(particles=400, pressure=1e5, seed=1, loose=0, test="biaxial", strain=0.05, rate=1e-5,
                          noTableOk=True)
from yade.params import table

from yade_rve import packing, reference

line = os.environ.get("YADE_BATCH", "table:0").split(":")[-1]  # set by yade-batch: TABLE:LINE
out = os.path.join(os.environ["FEMXDEM_REFERENCES_OUT"], f"line_{line}")
os.makedirs(out, exist_ok=True)
rve = os.path.join(out, "rve.xml.bz2")
packing.prepare(rve, int(table.particles), float(table.pressure), int(table.seed), bool(table.loose))
if table.test == "biaxial":
    rows = reference.run_biaxial(rve, table.pressure, table.strain, table.rate)
elif table.test == "simple-shear":
    rows = reference.run_simple_shear(rve, table.pressure, table.strain, table.rate)
else:
    raise ValueError(f"unknown test {table.test!r}")
reference.write_csv(rows, os.path.join(out, "response.csv"))
