import os
import subprocess

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = "/usr/bin/python3"
# HWLOC_COMPONENTS: a test script that starts MPI before importing coupling must not probe the X displays that
# render tests' Xvfb servers come and go on (see coupling/__init__.py): measured, "X connection to :1 broken"
# killed a singleton's start-up once in CI
ENV = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests")]), OMPI_ALLOW_RUN_AS_ROOT="1",
           OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", HWLOC_COMPONENTS="-gl")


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


FIELDS = {"stress", "p", "q", "void_ratio", "deviatoric_strain", "particle_rotation", "coordination",
          "fabric_anisotropy"}


def fields_as_read(path, field="deviatoric_strain"):
    """fields.xdmf as meshio and as ParaView (pvpython: open, Warp By Vector, colour by ``field``) read it.

    Returns (meshio: dict of points, cell type, cell count, steps, and per step (time, point fields, cell
    fields)), ParaView: dict from tests/paraview_check.py)."""
    import json
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
        points, cells = reader.read_points_cells()
        steps = [reader.read_data(k) for k in range(reader.num_steps)]
    ms = dict(points=points, cell_type=cells[0].type, cells=len(cells[0].data), steps=steps)
    p = subprocess.run(["pvpython", str(ROOT / "tests" / "paraview_check.py"), str(path), field],
                       capture_output=True, text=True, timeout=300, env=ENV)
    line = [l for l in p.stdout.splitlines() if l.startswith("RESULT ")]
    assert line, p.stdout[-2000:] + p.stderr[-2000:]
    return ms, json.loads(line[-1][7:])


def check_one_dataset_per_step(path, cell_type, n_cells, times):
    """The layout a user opens: one dataset per time step with the displacement and every cell field,
    which ParaView warps and colours (the colour range equal to the data's, read by meshio)."""
    ms, pv = fields_as_read(path)
    assert ms["cell_type"] == cell_type and ms["cells"] == n_cells
    assert [t for t, _, _ in ms["steps"]] == times
    for t, point, cell in ms["steps"]:
        assert set(point) == {"displacement"} and set(cell) == FIELDS, (t, set(point), set(cell))
    assert pv["reader_type"] == "vtkUnstructuredGrid" == pv["warped_type"]  # one dataset, not blocks
    assert set(pv["cell_arrays"]) == FIELDS and pv["point_arrays"] == ["displacement"] and pv["times"] == times
    last = ms["steps"][-1][2]["deviatoric_strain"][0]
    assert np.allclose(pv["range"], [last.min(), last.max()], rtol=1e-12, atol=0) and last.max() > 0
    u = ms["steps"][-1][1]["displacement"]
    warped = ms["points"][:, :2] + u[:, :2]
    assert np.allclose(pv["bounds"][:4], [warped[:, 0].min(), warped[:, 0].max(), warped[:, 1].min(),
                                          warped[:, 1].max()], rtol=1e-9, atol=1e-12)
    return ms
