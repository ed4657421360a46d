"""The strip footing: meshes from gmsh with physical groups, their problems, a small multiscale case."""
import json
import subprocess

import numpy as np
import pytest

from conftest import ENV, PY, ROOT, check_one_dataset_per_step, run_py
from yade_rve.file_io import read_csv

FOOTING = ROOT / "demos" / "footing.py"


def make(kind, path):
    run_py(ROOT / "tests" / "mesh_files_make.py", kind, path)
    return path


@pytest.mark.parametrize("kind,words", [("authors", ["no physical group", "'bottom'"]),
                                        ("inverted", ["inverted"]), ("cubic", ["not supported", "degree 3"]),
                                        ("linear", ["degree 1", "six-node", "-order 2"]),
                                        ("missing", ["no such file"])])
def test_bad_meshes_exit_2_naming_the_problem(tmp_path, kind, words):
    """The original authors' footing.msh (no physical groups), a mesh with one inverted triangle, 10-node
    triangles, 3-node triangles under the footing's six-node elements (the mesh would move at its vertices
    only), a missing file: exit 2 with a message naming the problem, before any YADE process starts."""
    path = {"authors": "/usr/share/doc/yade/examples/FEMxDEM/footing.msh",
            "missing": str(tmp_path / "none.msh")}.get(kind)
    if path is None:
        path = str(make(kind, tmp_path / f"{kind}.msh"))
    p = subprocess.run([PY, str(FOOTING), "--out", str(tmp_path / "o"), "--mesh-file", path], capture_output=True,
                       text=True, env=ENV, timeout=120)
    assert p.returncode == 2 and "--mesh-file" in p.stderr, p.stderr
    for w in words:
        assert w in p.stderr, (w, p.stderr)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_small_footing_from_a_mesh_file_on_1_and_2_ranks(tmp_path, cache):
    """A coarse six-node-triangle mesh read from a .msh file, 60-disc RVEs at the 20 kPa surcharge, 3 steps of
    0.5 mm: the initial bearing pressure is the surcharge (the isotropic state in equilibrium), it rises with
    settlement, the fields open in ParaView, and 2 MPI ranks give the serial first step."""
    msh = make("footing", tmp_path / "footing.msh")
    rows, logs = [], []
    for n in (1, 2):
        logs.append(run_py(FOOTING, "--out", tmp_path / f"r{n}", "--mesh-file", msh, "--particles", 60, "--steps", 3,
                           "--no-micro", "--checkpoint-every", 0, mpi=n))
        rows.append(read_csv(tmp_path / f"r{n}" / "response.csv"))
    import re
    n_cells = int(re.search(r"strip footing: (\d+) six-node triangle elements", logs[0]).group(1))
    a, b = rows
    assert abs(a["bearing_pressure"][0] / 2e4 - 1) < 0.01, a["bearing_pressure"][0]
    assert np.all(np.diff(a["bearing_pressure"]) > 0) and a["bearing_pressure"][-1] > 1.5 * 2e4
    assert np.allclose(a["settlement"], [0, 5e-4, 1e-3, 1.5e-3], atol=1e-12)
    # the first step to 1e-8; after it the RVEs at the footing's edge shear by about 1 % per step, and the DEM
    # grows the other partition's round-off (1e-15) into differences of the order of the Newton tolerance
    # (measured: 4e-4 and 1 % of the bearing pressure in steps 2 and 3, rtol 3e-2)
    for col in ("settlement", "bearing_pressure", "horizontal_force", "iterations", "void_ratio"):
        assert np.allclose(a[col][:2], b[col][:2], rtol=1e-8, atol=1e-9), col
    assert np.allclose(a["bearing_pressure"], b["bearing_pressure"], rtol=3e-2)
    check_one_dataset_per_step(tmp_path / "r1" / "fields.xdmf", "triangle6", n_cells, [0.0, 1.0, 2.0, 3.0])
    bearing = json.load(open(tmp_path / "r1" / "bearing.json"))
    assert 20 < bearing["phi_peak_deg"] < 50 and bearing["prandtl_peak"] > bearing["prandtl_last"] > 2e4
