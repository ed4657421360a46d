"""Terzaghi consolidation on the u-p solver (elastic test double), for tests/test_porous.py; run with Debian's
Python, optionally under mpirun.  Prints one RESULT json on rank 0: errors at three times and the profiles."""
import json
import sys

from mpi4py import MPI

from coupling.scenes.consolidation import Column, run_column

from coupling.comparisons.consolidation import errors


def main(cells, dT):
    c = Column()
    times = [c.time_of(T) for T in (0.1, 0.3, 0.6)]
    res, _ = run_column(c, cells, c.time_of(dT), times)
    if MPI.COMM_WORLD.rank == 0:
        err = errors(c, res)
        print("RESULT " + json.dumps(dict(errors=[err[t] for t in times],
                                          profiles=[res[t][1].tolist() for t in times],
                                          settlements=[res[t][2] for t in times])))


if __name__ == "__main__":
    main(int(sys.argv[1]), float(sys.argv[2]))
