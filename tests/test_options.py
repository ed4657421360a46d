"""The demos' option checks of issue 41: load steps beyond the step limit (and DEM rates outside their range)
exit 2 naming the option, fast and before any YADE process, unless --allow-large-steps; and every demo's
--help states the values --paper sets."""
import argparse
import importlib.util
import re
import subprocess
import time

import pytest

from conftest import ENV, ROOT

from coupling import options

SCRIPTS_PY = str(ROOT / "scripts" / "py")
DEMOS = ("biaxial", "single_element", "triaxial", "cyclic_simple_shear", "cavity_inflation", "footing",
         "retaining_wall", "undrained_biaxial")
PAPER_DEMOS = tuple(d for d in DEMOS if d != "single_element")  # (the single element has no --paper)
ALLOW = options.ALLOW_LARGE_STEPS

# demo, a typo in its load step, the option the error names, words the message must hold (the value, the limit)
TYPOS = [
    ("biaxial", ["--strain-per-step", "0.9"], "--strain-per-step", ["0.9 per load step", "90 %", "5 %", "0.05"]),
    ("single_element", ["--strain-per-step", "0.9"], "--strain-per-step", ["0.9 per load step", "5 %"]),
    ("single_element", ["--dim", "3", "--strain-per-step", "0.06"], "--strain-per-step", ["0.06 per load step"]),
    ("triaxial", ["--strain-per-step", "0.9"], "--strain-per-step", ["0.9 per load step", "5 %"]),
    ("cyclic_simple_shear", ["--strain-per-step", "0.9"], "--strain-per-step", ["0.9 per load step", "5 %"]),
    ("cavity_inflation", ["--steps", "2"], "--inflation/--steps",
     ["0.005 m per load step", "0.01 m in 2 steps", "33.3 %", "0.00075 m per load step", "at least 14 steps"]),
    ("cavity_inflation", ["--inflation", "0.04"], "--inflation/--steps", ["0.002 m per load step", "13.3 %"]),
    ("footing", ["--settlement-per-step", "0.004"], "--settlement-per-step",
     ["0.004 m per load step", "8 %", "half-width, 0.05 m", "0.0025 m per load step"]),
    ("retaining_wall", ["--wall-per-step", "0.009"], "--wall-per-step",
     ["0.009 m per load step", "5.29 %", "wall's height, 0.17 m", "0.0085 m per load step"]),
    ("undrained_biaxial", ["--time-step", "100"], "--axial-rate/--time-step",
     ["0.01 m per load step", "10 %", "height, 0.1 m", "--time-step at most 50 s"]),
    ("undrained_biaxial", ["--axial-rate", "0.01"], "--axial-rate/--time-step", ["0.01 m per load step", "10 %"]),
    ("biaxial", ["--dem-strain-rate", "1e-3"], "--dem-strain-rate", ["0.001 strain per DEM step", "0.0001"]),
    ("footing", ["--dem-strain-rate", "1e-8"], "--dem-strain-rate", ["1e-08 strain per DEM step", "1e-06"]),
]


def demo_command(name, *opts):
    return [SCRIPTS_PY, str(ROOT / "demos" / f"{name}.py"), *map(str, opts)]


def refused(name, opts, out, *extra):
    """Run the demo's real command; its exit code, stderr and wall time."""
    start = time.monotonic()
    p = subprocess.run(demo_command(name, *opts, "--out", out, *extra), capture_output=True, text=True, env=ENV,
                       timeout=120, cwd=ROOT)
    return p.returncode, p.stderr, time.monotonic() - start


@pytest.mark.parametrize("name,opts,option,words", TYPOS, ids=[f"{t[0]}{' '.join(t[1])}" for t in TYPOS])
def test_a_typo_in_a_load_step_exits_2_fast_naming_the_option(tmp_path, name, opts, option, words):
    code, err, seconds = refused(name, opts, tmp_path / "o")
    assert code == 2, err
    assert err.startswith(f"error: {option}: ") and err.count("error:") == 1, err
    for w in words + [ALLOW]:
        assert w in err, (w, err)
    assert seconds < 10, seconds  # before any YADE process: the interpreter and dolfinx's import (1 to 3 s measured)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name,opts", [(d, next(t[1] for t in TYPOS if t[0] == d)) for d in DEMOS])
def test_a_refused_step_keeps_an_existing_output_folder(tmp_path, name, opts):
    """--overwrite with a full --out: the refusal comes before the folder is touched."""
    out = tmp_path / "o"
    (out / "logs").mkdir(parents=True)
    (out / "response.csv").write_text("kept\n")
    code, err, _ = refused(name, opts, out, "--overwrite")
    assert code == 2 and ALLOW in err, err
    assert (out / "response.csv").read_text() == "kept\n" and (out / "logs").is_dir()
    assert sorted(p.name for p in out.iterdir()) == ["logs", "response.csv"]


def test_the_step_limit_comes_before_the_rves_summary(tmp_path):
    """--rve's check (a YADE process for a scene made elsewhere) comes after the step limit."""
    code, err, _ = refused("biaxial", ["--strain-per-step", "0.9", "--rve", tmp_path / "missing.xml.bz2"],
                           tmp_path / "o")
    assert code == 2 and err.startswith("error: --strain-per-step: "), err


def steps_args(**kw):
    """Parsed options as the step checks read them."""
    values = dict(strain_per_step=1e-3, dem_strain_rate=3e-5, allow_large_steps=False, resume=None)
    values.update(kw)
    return argparse.Namespace(**values)


def refusal(args, increments=(), capsys=None):
    """The step checks' exit code and message (None, "" when they pass)."""
    try:
        options.check_steps(args, increments)
    except SystemExit as stop:
        return stop.code, capsys.readouterr().err if capsys else ""
    return None, ""


def test_the_limits_bounds(capsys):
    assert options.STEP_LIMIT == 0.05 and options.DEM_RATE_RANGE == (1e-6, 1e-4)
    assert refusal(steps_args(strain_per_step=0.05)) == (None, "")
    assert refusal(steps_args(strain_per_step=0.0501), capsys=capsys)[0] == 2
    for rate in (1e-6, 3e-6, 1e-5, 3e-5, 1e-4):  # the measured rates pass (benchmarks/README.md)
        assert refusal(steps_args(dem_strain_rate=rate)) == (None, "")
    for rate in (9.9e-7, 1.01e-4):
        code, err = refusal(steps_args(dem_strain_rate=rate), capsys=capsys)
        assert code == 2 and err.startswith("error: --dem-strain-rate: "), err
    wall = options.displacement_increment("--wall-per-step", 0.0086, 0.17, "the wall's height")
    code, err = refusal(steps_args(strain_per_step=None), [wall], capsys=capsys)
    assert code == 2 and err.startswith("error: --wall-per-step: 0.0086 m per load step is 5.06 % strain"), err
    assert refusal(steps_args(strain_per_step=None),
                   [options.displacement_increment("--wall-per-step", 0.0085, 0.17, "the wall's height")])[0] is None


def test_the_opt_out_and_a_resume_pass_the_step_checks():
    wall = options.displacement_increment("--wall-per-step", 0.05, 0.17, "the wall's height")
    for kw in (dict(allow_large_steps=True), dict(resume=True), dict(resume="/some/run")):
        assert refusal(steps_args(strain_per_step=0.9, dem_strain_rate=1e-2, **kw), [wall]) == (None, "")


class Reached(Exception):
    """The demo got past its checks to its run (stopped there by the test)."""


_MODULES = {}


def demo_module(name):
    """The demo script as a module (its main() runnable in-process)."""
    if name not in _MODULES:
        spec = importlib.util.spec_from_file_location(f"demo_{name}", ROOT / "demos" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _MODULES[name] = module
    return _MODULES[name]


def stop_at_the_run(monkeypatch, module):
    """Make the demo's run raise Reached(args) instead of starting (its checks, validate's included, run)."""
    def reached(*a, **kw):
        raise Reached(next(x for x in a if isinstance(x, argparse.Namespace)))
    for fn in ("run_biaxial_with_reference", "run_triaxial_with_reference"):
        if hasattr(module, fn):
            monkeypatch.setattr(module, fn, reached)
    if hasattr(module, "run"):
        monkeypatch.setattr(module.run, "run", reached)


@pytest.mark.parametrize("name,opts", [(t[0], t[1]) for t in TYPOS], ids=[f"{t[0]}{' '.join(t[1])}" for t in TYPOS])
def test_allow_large_steps_lets_the_demo_run(tmp_path, monkeypatch, name, opts):
    """The same typo with --allow-large-steps passes every check (the run is stopped where it would start)."""
    module = demo_module(name)
    stop_at_the_run(monkeypatch, module)
    with pytest.raises(Reached) as got:
        module.main([*opts, ALLOW, "--out", str(tmp_path / "o"), "--workers", "1"])
    args = got.value.args[0]
    assert args.allow_large_steps and getattr(args, opts[-2].lstrip("-").replace("-", "_")) == float(opts[-1])


def parsed(monkeypatch, name, argv):
    """The demo's options as its validate() gets them, after the step checks (validate stopped there)."""
    module = demo_module(name)

    def validate(args, increments=None):
        options.check_steps(args, increments(args) if increments else ())
        raise Reached(args)
    monkeypatch.setattr(options, "validate", validate)
    with pytest.raises(Reached) as got:
        module.main(list(argv))
    return got.value.args[0]


@pytest.mark.parametrize("name", DEMOS)
def test_every_demos_quick_default_and_paper_scale_pass_the_step_limit(monkeypatch, tmp_path, name):
    parsed(monkeypatch, name, ["--out", str(tmp_path / "o")])
    if name in PAPER_DEMOS:
        parsed(monkeypatch, name, ["--paper", "--out", str(tmp_path / "o")])


def option_value(value):
    """The value as typed (independent of options.option_value): 1e-3 -> 0.001, [8, 16] -> 8 16."""
    if isinstance(value, list):
        return " ".join(map(option_value, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


def paper_help(text):
    """The --paper entry of a --help text (printed wide: one line), its whitespace normalised."""
    line = next(l for l in text.splitlines() if re.match(r"\s+--paper\s", l))
    return " ".join(line.split())


def demo_help(capsys, monkeypatch, name):
    monkeypatch.setenv("COLUMNS", "1000")  # argparse wraps at the terminal's width: one line per option
    with pytest.raises(SystemExit) as stop:
        demo_module(name).main(["--help"])
    assert stop.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", PAPER_DEMOS)
def test_paper_help_names_every_value_paper_sets(capsys, monkeypatch, tmp_path, name):
    """--help lists every option of the demo's PAPER table with its value, and the table is exactly what
    --paper changes (against the quick defaults' parse)."""
    table = demo_module(name).PAPER
    text = paper_help(demo_help(capsys, monkeypatch, name))
    for dest, value in table.items():
        assert f"--{dest.replace('_', '-')} {option_value(value)}" in text, (dest, text)
    quick = vars(parsed(monkeypatch, name, ["--out", str(tmp_path / "o")]))
    paper = vars(parsed(monkeypatch, name, ["--paper", "--out", str(tmp_path / "o")]))
    changed = {k for k in paper if paper[k] != quick.get(k)} - {"paper"}
    assert changed <= set(table), changed - set(table)
    for dest, value in table.items():
        assert paper[dest] == value, (dest, paper[dest], value)
    for dest in changed:  # a value that differs from the quick run's says so (but for a computed one: None)
        if quick[dest] is not None:
            flag = f"--{dest.replace('_', '-')} {option_value(table[dest])}"
            assert f"{flag} (quick: {option_value(quick[dest])})" in text, (dest, text)


def test_footing_paper_help_states_its_literal_values():
    """The real command's --help, against the values read from demos/footing.py (the authors' scale, and the
    tolerance --paper tightens): gmsh sizes 5 and 25 mm, 58 steps of 0.25 mm, 400 discs, rtol 1e-2."""
    p = subprocess.run(demo_command("footing", "--help"), capture_output=True, text=True, env=dict(ENV, COLUMNS="1000"),
                       timeout=60, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    text = paper_help(p.stdout)
    for words in ("--mesh-size 0.005 0.025 (quick: 0.025 0.15)", "--steps 58 (quick: 20)",
                  "--settlement-per-step 0.00025 (quick: 0.0005)", "--particles 400 (quick: 100)",
                  "--rtol 0.01 (quick: 0.03)"):
        assert words in text, (words, text)


def test_undrained_paper_help_states_its_tolerance(capsys, monkeypatch):
    text = paper_help(demo_help(capsys, monkeypatch, "undrained_biaxial"))
    assert "--rtol 0.01 (quick: 0.003)" in text and "--time-step 0.1 (quick: 1)" in text, text
