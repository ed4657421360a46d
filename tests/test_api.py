"""The public API (coupling.api): a run built from its objects equals the demo command that builds the same
objects from its options, and observers see every step and every RVE evaluation."""
import json

import numpy as np
import pytest

from conftest import ROOT, run_py
from yade_rve.file_io import read_csv


@pytest.mark.slow
def test_solve_with_observers_equals_the_command_line_run(tmp_path, cache):
    out = run_py(ROOT / "tests" / "api_check.py", tmp_path / "api", timeout=600)
    r = json.loads([line for line in out.splitlines() if line.startswith("RESULT ")][-1][7:])
    run_py(ROOT / "demos" / "biaxial.py", "--out", tmp_path / "cli", "--mesh", 1, 1, "--particles", 40, "--seed", 7,
           "--steps", 3, "--strain-per-step", 2e-3, "--dem-strain-rate", 3e-5, "--rtol", 1e-2, "--no-micro",
           "--no-reference", timeout=600)
    cli, api = read_csv(tmp_path / "cli" / "response.csv"), read_csv(tmp_path / "api" / "response.csv")
    for col in cli:
        if col != "wall_seconds":
            assert np.allclose(cli[col], api[col], rtol=1e-12, atol=1e-15, equal_nan=True), col
    assert [row["q"] for row in r["rows"]] == pytest.approx(list(api["q"]), rel=1e-12)
    timing = json.load(open(tmp_path / "api" / "timing.json"))
    assert r["evaluations"] == timing["iterations"] == sum(api["iterations"]) > 3
    assert r["continued"] > 0 and [s["step"] for s in r["steps"]] == [1, 2, 3]
    assert [s["iterations"] for s in r["steps"]] == list(api["iterations"][1:])
    assert (tmp_path / "api" / "fields.xdmf").exists() and (tmp_path / "api" / "logs" / "run.log").exists()
    assert json.load(open(tmp_path / "api" / "config.json"))["options"]["rves"]["particles"] == 40
