import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = "/usr/bin/python3"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
ENV = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT), OMPI_ALLOW_RUN_AS_ROOT="1",
           OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


def run_py(*args, timeout=900, cwd=ROOT, check=True, mpi=0):
    """Run Debian's Python (optionally under mpirun -n mpi) and return its output; fail on error."""
    cmd = ([shutil_which("mpirun"), "-n", str(mpi), "--oversubscribe"] if mpi else []) + [PY, *map(str, args)]
    p = subprocess.run(cmd, cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                       timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stdout[-4000:]}")
    return p.stdout


def shutil_which(name):
    import shutil
    return shutil.which(name) or name


@pytest.fixture(scope="session")
def cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    os.environ["FEMXDEM_CACHE"] = str(d)
    ENV["FEMXDEM_CACHE"] = str(d)
    return d


@pytest.fixture(scope="session")
def small_rve(cache):
    """A prepared 60-disc dense RVE (through the coupling's own cache)."""
    from coupling.rve_files import prepared_rve
    return prepared_rve(60, 1e5, seed=2)


def paraview_fields(path):
    """(cell field names, point field names, time values) of an XDMF file as ParaView's reader sees them."""
    code = ("from paraview.simple import *\n"
            f"r = XDMFReader(FileNames=[{str(path)!r}]); r.UpdatePipeline()\n"
            "print('FIELDS', sorted(r.CellData.keys()), sorted(r.PointData.keys()), list(r.TimestepValues))")
    p = subprocess.run(["pvpython", "-c", code], capture_output=True, text=True, timeout=300, env=ENV)
    line = [l for l in p.stdout.splitlines() if l.startswith("FIELDS")][-1]
    return eval(line[7:].replace("] [", "], [").join(["(", ")"]))
