"""The smooth retaining wall (demos/retaining_wall.py): a small case against Rankine's coefficients with the
RVE's own friction angle, and its bad inputs."""
import json
import subprocess

import pytest

from conftest import PY, ROOT, ENV, run_py
from coupling.scenes.retaining_wall import graded_rows
from coupling.comparisons.retaining_wall import rankine
from yade_rve.file_io import read_csv


def test_rankine_and_graded_rows():
    ka, kp = rankine(0.5235987755982988)  # 30 deg: 1/3 and 3
    assert abs(ka - 1 / 3) < 1e-12 and abs(kp - 3) < 1e-12
    import numpy as np
    y = graded_rows(np.linspace(0, 0.2, 5), 0.2, 0.03, 4)
    assert np.allclose(y, [0, 0.03, 0.03 + 0.17 / 3, 0.03 + 0.34 / 3, 0.2])


def test_the_backfills_force_on_the_wall_is_its_traction_alone():
    """Under a uniform stress -p I (the elastic double's pre-stress, the retaining wall's mesh, nine-node
    displacements) the backfill's x-force on the wall is p x its length (closed form, to 1e-9), and the whole
    reaction on the wall's dofs is p x (its length + a sixth of the base's facet below the foot: that cell
    pulls on the foot's node too).  The earth pressure was the whole reaction
    once, K then a third of Rankine's (benchmarks/README.md)."""
    from test_coupling import elastic
    r = elastic("traction")
    assert abs(r["traction"] - r["exact"]) < 1e-9 * abs(r["exact"]), r
    assert abs(r["reaction"] - r["exact"] * (1 + r["base_facet"] / 6 / r["length"])) < 1e-9 * abs(r["exact"]), r


def test_small_wall_active_and_passive_against_rankine(tmp_path, cache):
    """4 x 2 elements of 100-disc RVEs at a 20 kPa surcharge, the wall moved 1 mm (0.6 % of its height) each
    way: active K falls to Rankine's K_a and passive K rises towards K_p, both bracketed by the coefficients of
    the RVE's peak and last friction angles (to 20 %).  (K at rest is not checked: it is the prepared RVE's own
    stress ratio, true by construction.)"""
    out = tmp_path / "wall"
    run_py(ROOT / "demos" / "retaining_wall.py", "--out", out, "--mesh", 4, 2, "--steps", 6, "--no-micro", timeout=600)
    r = json.load(open(out / "earth_pressure.json"))
    ka_lo, ka_hi = r["rankine_peak"]["Ka"], r["rankine_last"]["Ka"]
    kp_lo, kp_hi = r["rankine_last"]["Kp"], r["rankine_peak"]["Kp"]
    assert 0.8 * ka_lo < r["active"]["K_min"] < 1.2 * ka_hi, r
    assert 0.8 * kp_lo < r["passive"]["K_max"] < 1.2 * kp_hi, r
    active, passive = read_csv(out / "active" / "response.csv"), read_csv(out / "passive" / "response.csv")
    assert abs(active["wall_displacement"][-1] - 6 * 1.7e-4) < 1e-9 < -passive["wall_displacement"][-1]
    assert (out / "response.png").stat().st_size > 10000 and (out / "active" / "fields.xdmf").exists()


@pytest.mark.parametrize("opts,name", [(["--wall-per-step", "0"], "--wall-per-step"), (["--mesh", "4", "1"], "--mesh"),
                                       (["--resume"], "--resume"), (["--mode", "sideways"], "--mode")])
def test_bad_wall_options_exit_2(tmp_path, opts, name):
    p = subprocess.run([PY, ROOT / "demos" / "retaining_wall.py", "--out", tmp_path / "o", *opts], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and name in p.stderr and not (tmp_path / "o" / "active").exists(), p.stderr
