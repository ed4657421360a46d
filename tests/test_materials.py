"""Material parameters and contact laws of the prepared RVEs (yade_rve.materials), and the cache keyed by them."""
import json
import math
import subprocess

import numpy as np
import pytest

from conftest import PY, ROOT, ENV, run_py
from yade_rve import materials
from yade_rve.file_io import read_csv


def test_bad_parameters_are_named():
    for bad, word in [({"frictoin": 0.3}, "frictoin"), ({"young": -1}, "young"), ({"friction": "x"}, "friction"),
                      ({"contact_law": "hertz"}, "hertz"), ({"rolling_friction": 0.1}, "rolling_friction"),
                      ({"contact_law": "cohesive-rolling", "rolling_friction": 0.1}, "rolling_stiffness"),
                      ({"damping": 1.0}, "damping")]:
        with pytest.raises(ValueError, match=word):
            materials.complete(bad, source="m.json")


def test_cache_key_names_every_parameter():
    base = materials.cache_key(400, 1e5, 1, False, 2)
    assert base == materials.cache_key(400, 1e5, 1, False, 2, materials.defaults())
    others = {materials.cache_key(400, 1e5, 1, False, 2, {name: (0.6 if name == "friction" else
                                                                 2.0 * spec[0] if spec[0] else 0.5)})
              for name, spec in materials.PARAMETERS.items() if name not in ("contact_law",) and
              name not in ("rolling_stiffness", "rolling_friction", "normal_cohesion", "shear_cohesion")}
    others |= {materials.cache_key(400, 1e5, 1, False, 2, {"contact_law": "cohesive-rolling", name: 1.0,
                                                            "rolling_stiffness": 1.0})
               for name in ("rolling_friction", "normal_cohesion", "shear_cohesion")}
    others |= {materials.cache_key(*args) for args in [(401, 1e5, 1, False, 2), (400, 2e5, 1, False, 2),
                                                       (400, 1e5, 2, False, 2), (400, 1e5, 1, True, 2),
                                                       (400, 1e5, 1, False, 3)]}
    assert base not in others and len(others) == 7 + 3 + 5


def test_prepare_refuses_bad_material_before_yade(tmp_path):
    bad = tmp_path / "m.json"
    bad.write_text(json.dumps({"young": 0}))
    out = tmp_path / "rve.xml.bz2"
    p = subprocess.run([PY, "-m", "yade_rve", "prepare", "--material", bad, "--out", out], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "young must be positive" in p.stderr and not out.exists()
    own = tmp_path / "rve.json"  # the summary's own path would be overwritten
    own.write_text("{}")
    p = subprocess.run([PY, "-m", "yade_rve", "prepare", "--material", own, "--out", out], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "summary" in p.stderr and own.read_text() == "{}"


def test_prepared_contacts_follow_the_parameters(tmp_path):
    """Every contact of a cohesive-rolling RVE against the closed forms of the parameters given."""
    out = run_py(ROOT / "tests" / "material_checks.py", tmp_path, timeout=300)
    r = json.loads([l for l in out.splitlines() if l.startswith("RESULT ")][-1][7:])
    assert r["contacts"] > 60 and r["bonded"] == r["contacts"]
    assert r["intact_bonds"] == r["contacts"] and r["intact_bonds_after_five_broken"] == r["contacts"] - 5
    for key in ("kn", "ks", "kr", "roll", "normal_adhesion", "shear_adhesion"):
        assert r[key] < 1e-9, key
    assert r["friction"] == 0.4 and abs(r["tan_friction"] - math.tan(0.4)) < 1e-12 and r["damping"] == 0.2
    assert r["law"] == "Law2_ScGeom6D_CohFrictPhys_CohesionMoment"
    assert r["summary_parameters"]["young"] == 1.2e9


def peak_q_over_p(csv_path):
    rows = read_csv(csv_path)
    return float(np.max(rows["q"] / rows["p"]))


def test_cohesion_raises_the_pure_dem_strength(tmp_path, cache):
    """Bonds of strength 2e7 Pa x r^2 (a few times the contact forces at 100 kPa) make the same packing's
    biaxial peak much stronger than the frictional one; a material whose bonds were not made would not."""
    from coupling.rve_files import prepared_rve
    bonded = {"contact_law": "cohesive-rolling", "normal_cohesion": 2e7, "shear_cohesion": 2e7}
    peaks = {}
    for name, material in (("linear", None), ("bonded", bonded)):
        rve = prepared_rve(100, 1e5, seed=3, material=material)
        run_py("-m", "yade_rve", "reference", "--rve", rve, "--test", "biaxial", "--axial-strain", 0.03,
               "--strain-per-step", 3e-5, "--out", tmp_path / name)
        peaks[name] = peak_q_over_p(tmp_path / name / "response.csv")
    assert peaks["bonded"] > 1.2 * peaks["linear"], peaks
    assert prepared_rve(100, 1e5, seed=3, material=bonded) != prepared_rve(100, 1e5, seed=3)


def test_bonded_rves_get_the_tolerance_their_breakage_allows(tmp_path, cache):
    """With bonds (a cohesion above 0) the demos' --rtol default is 1e-2 (coupling.options.BONDED_RTOL: below it
    a breakage step of the bonded single element has no root, benchmarks/bonded_scan.py); given, it is kept; a
    cohesive-rolling law without bonds keeps the demo's own default."""
    runs = {"bonded": ({"contact_law": "cohesive-rolling", "normal_cohesion": 2e7, "shear_cohesion": 2e7}, [], 1e-2),
            "bonded, given": ({"contact_law": "cohesive-rolling", "normal_cohesion": 2e7}, ["--rtol", 1e-3], 1e-3),
            "rolling": ({"contact_law": "cohesive-rolling", "rolling_stiffness": 2.0, "rolling_friction": 0.3}, [],
                        1e-3)}
    for i, (name, (material, opts, rtol)) in enumerate(runs.items()):
        path = tmp_path / f"m{i}.json"
        path.write_text(json.dumps(material))
        run_py(ROOT / "demos" / "single_element.py", "--out", tmp_path / f"o{i}", "--particles", 40, "--steps", 1,
               "--material", path, "--no-reference", "--no-micro", "--checkpoint-every", 0, *opts)
        assert json.load(open(tmp_path / f"o{i}" / "config.json"))["options"]["rtol"] == rtol, name


def test_demo_refuses_bad_material(tmp_path):
    bad = tmp_path / "m.json"
    bad.write_text("{not json")
    for extra, word in ([], "cannot be read"), (["--rve", ROOT / "README.md"], "--rve"):
        p = subprocess.run([PY, ROOT / "demos" / "single_element.py", "--out", tmp_path / "o", "--material", bad,
                            *map(str, extra)], cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
        assert p.returncode == 2 and word in p.stderr and not (tmp_path / "o").exists(), p.stderr


@pytest.mark.slow
def test_bonded_runs_show_where_bonds_break(tmp_path, cache):
    """A bonded run's fields and response carry the intact bonds: at the start those of the prepared RVE, after
    three steps to 3 % (past the bonds' strength) the counts of the states it checkpointed, fewer than at the
    start; all counted again from the saved scenes' contacts (tests/material_checks.py)."""
    import meshio
    from coupling.rve_files import prepared_rve
    weak = {"contact_law": "cohesive-rolling", "normal_cohesion": 5e6, "shear_cohesion": 5e6}
    path = tmp_path / "weak.json"
    path.write_text(json.dumps(weak))
    out = tmp_path / "se"
    run_py(ROOT / "demos" / "single_element.py", "--out", out, "--particles", 40, "--steps", 3, "--strain-per-step",
           1e-2, "--material", path, "--no-reference", "--no-micro", "--no-render", "--checkpoint-every", 1)
    states = sorted((out / "checkpoints" / "step_00003" / "states").glob("rve_0_*.xml.bz2"))
    rve = prepared_rve(40, 1e5, seed=1, material=weak)
    printed = run_py(ROOT / "tests" / "material_checks.py", "--bonds", rve, *states, timeout=300)
    counts = json.loads([l for l in printed.splitlines() if l.startswith("RESULT ")][-1][7:])
    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as reader:
        reader.read_points_cells()
        first, last = (reader.read_data(k)[2]["intact_bonds"][0] for k in (0, reader.num_steps - 1))
    assert first[0] == counts[str(rve)] > 0
    at_end = np.mean([counts[str(s)] for s in states])
    assert abs(last[0] - at_end) < 1e-9 and at_end < counts[str(rve)], (last, counts)
    rows = read_csv(out / "response.csv")
    assert rows["intact_bonds"][0] == counts[str(rve)] and abs(rows["intact_bonds"][-1] - at_end) < 1e-3 * at_end


def test_rolling_resistance_single_element_matches_pure_dem(tmp_path, cache):
    """The coupling carries a contact law with moments (rolling resistance) through the farm's trials:
    one element of 400-disc rolling-resistance RVEs against the pure-DEM biaxial test of the same RVE, to
    3 % strain (past its peak), within the single element's floors (q/p RMS 2 %, volumetric strain 0.1 %)."""
    material = tmp_path / "rolling.json"
    material.write_text(json.dumps({"contact_law": "cohesive-rolling", "rolling_stiffness": 2.0,
                                    "rolling_friction": 0.3}))
    run_py(ROOT / "demos" / "single_element.py", "--out", tmp_path / "se", "--steps", 30, "--strain-per-step", 1e-3,
           "--material", material, "--no-micro")
    from coupling.comparisons.biaxial import deviations
    ms, ref = read_csv(tmp_path / "se" / "response.csv"), read_csv(tmp_path / "se" / "reference.csv")
    rms, dev_ev = deviations(ms, ref)
    assert rms < 0.02 and dev_ev < 0.001, (rms, dev_ev)
    config = json.load(open(tmp_path / "se" / "config.json"))
    assert config["options"]["material_parameters"]["rolling_friction"] == 0.3
