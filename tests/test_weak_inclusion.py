"""The weak-inclusion demo (the public API with RVEs per region): the inclusion's Gauss points hold the loose
packing, the others the dense one, on 1 and 2 ranks; a tiny run's response on 2 ranks is the serial one."""
import json

import numpy as np
import pytest

from conftest import ROOT, run_py
from yade_rve.file_io import read_csv


def initial_void_ratio(out):
    """(cell centres (m), the initial void ratio per cell) of a run's fields.xdmf."""
    import meshio
    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as reader:
        points, cells = reader.read_points_cells()
        _, _, cell_data = reader.read_data(0)
    return points[cells[0].data][:, :, :2].mean(axis=1), np.asarray(cell_data["void_ratio"][0], dtype=float)


@pytest.mark.slow
def test_weak_inclusion_holds_loose_rves_and_two_ranks_give_the_serial_run(tmp_path, cache):
    runs = {}
    for ranks in (0, 2):
        out = tmp_path / f"r{ranks}"
        run_py(ROOT / "demos" / "weak_inclusion.py", "--mesh", 2, "--steps", 2, "--out", out, "--no-micro",
               "--workers", 1, mpi=ranks, timeout=900)
        runs[ranks] = out
    config = json.load(open(runs[0] / "config.json"))
    dense, loose = config["rve"], config["rve_regions"]["inclusion"][0]
    e_dense, e_loose = (json.load(open(f[: -len(".xml.bz2")] + ".json"))["void_ratio"] for f in (dense, loose))
    assert e_loose > e_dense + 0.02
    centres, e = initial_void_ratio(runs[0])
    inside = np.hypot(centres[:, 0] - 0.018, centres[:, 1] - 0.040) < 0.007 * 0.7
    outside = np.hypot(centres[:, 0] - 0.018, centres[:, 1] - 0.040) > 0.007 * 1.3
    assert inside.sum() >= 3 and np.allclose(e[inside], e_loose, rtol=1e-9), (e[inside], e_loose)
    assert np.allclose(e[outside], e_dense, rtol=1e-9)
    c2, e2 = initial_void_ratio(runs[2])  # the same cells (the initial mesh's order may differ) hold the same RVEs
    order = [int(np.argmin(np.hypot(*(c2 - c).T))) for c in centres]
    assert np.allclose(e2[order], e, rtol=1e-12)
    a, b = read_csv(runs[0] / "response.csv"), read_csv(runs[2] / "response.csv")
    for col in ("axial_strain", "lateral_strain", "sxx", "syy", "q", "p", "void_ratio"):
        assert np.allclose(a[col], b[col], rtol=1e-7, atol=1e-12), col
