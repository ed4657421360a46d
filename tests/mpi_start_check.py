"""Run under ``mpirun -n 2``: the start of a demo when its ranks reach option checking at different times.

``late``: rank 1 checks the options a second after rank 0, which meanwhile starts filling ``--out`` (as
``coupling.run`` does); every rank must go on.  ``raise``: after the checks, rank 1 alone raises; the job
must end with an error, not wait for rank 1 in a collective.
"""
import argparse
import os
import sys
import time

from mpi4py import MPI

from coupling import options

case, out = sys.argv[1], sys.argv[2]
comm = MPI.COMM_WORLD
parser = options.add_common_options(argparse.ArgumentParser(), steps=1, strain=None, mesh=[1, 1], particles=60)
args = parser.parse_args(["--out", out])
if comm.rank == 1:
    time.sleep(1.0)
options.validate(args)
if comm.rank == 0:
    os.makedirs(os.path.join(out, "logs"), exist_ok=True)
    open(os.path.join(out, "logs", "started"), "w").close()
if case == "raise" and comm.rank == 1:
    raise RuntimeError("rank 1 fails alone")
comm.barrier()
print(f"rank {comm.rank} started with {args.workers} workers", flush=True)
