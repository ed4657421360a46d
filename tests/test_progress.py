"""What a run shows: in a pipe one plain line per load step (the Newton iterations and the compiler's commands in
logs/run.log), the RVE preparation by stage, a closing summary; --verbose shows the iterations too."""
import os
import re
import subprocess

import pytest

from conftest import ENV, PY, ROOT


def piped(out, *opts, home=None, seed=13):
    """The biaxial demo's terminal output through a pipe (a tiny run: one element of 40-disc RVEs, 3 steps; seeds
    13 and 14 are prepared by no other test, so that the run prepares its RVE)."""
    env = dict(ENV, HOME=str(home)) if home else ENV
    p = subprocess.run([PY, str(ROOT / "demos" / "biaxial.py"), "--out", str(out), "--mesh", "1", "1", "--particles",
                        "40", "--seed", str(seed), "--steps", "3", "--strain-per-step", "2e-3", "--no-micro", *opts],
                       env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-3000:]
    return p.stdout


@pytest.mark.slow
def test_a_piped_run_shows_one_line_per_step_and_no_compiler_line(tmp_path, cache):
    """A first run (no form cache: a new HOME; a packing not yet prepared): no compiler command and no Newton
    iteration on the terminal, exactly one line per load step, the preparation's stages, the summary; the log
    holds what the terminal leaves out."""
    text = piped(tmp_path / "o", home=tmp_path / "home")
    lines = text.splitlines()
    steps = [line for line in lines if re.match(r"step \d+/3: ", line)]
    assert [s.split(":")[0] for s in steps] == ["step 1/3", "step 2/3", "step 3/3"], text
    assert len([line for line in lines if re.search(r"\bstep \d", line)]) == 3, text
    assert not any(re.search(r"gcc|INFO:|iteration \d|predictor", line) for line in lines), text
    assert sum("compiling the FEM forms" in line for line in lines) == 1, text
    assert any(line.startswith("preparing the 40-disc dense RVE") for line in lines), text
    assert any("compaction:" in line for line in lines) and any("prepared in" in line for line in lines), text
    summary = lines[[i for i, line in enumerate(lines) if re.search(r": 3 load steps in", line)][-1]:]
    assert any("q/p peak" in line for line in summary) and any("against pure DEM" in line for line in summary)
    assert any("residual floor" in line for line in summary) and any("paraview " in line for line in summary)
    assert len(lines) < 25, text
    log = (tmp_path / "o" / "logs" / "run.log").read_text()
    assert "gcc" in log and "iteration 1: residual" in log and "load step 3/3" in log


@pytest.mark.slow
def test_verbose_shows_the_iterations(tmp_path, cache):
    text = piped(tmp_path / "v", "--verbose", "--no-reference", seed=14)
    assert re.search(r"iteration 1: residual", text) and "load step 2/3" in text, text
    assert len([line for line in text.splitlines() if re.match(r"step \d+/3: ", line)]) == 3, text
    assert not os.path.exists(tmp_path / "v" / "reference.csv")
