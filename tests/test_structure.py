"""Project structure: platform, Dockerfile, CI, and the two-worlds rule (coupling never imports YADE)."""
import re
import subprocess

from conftest import ENV, PY, ROOT, run_py


def test_dockerfile_structure():
    text = (ROOT / "Dockerfile").read_text()
    lines = [l.strip() for l in text.splitlines() if l.strip() and not l.startswith("#")]
    assert re.match(r"FROM debian:bookworm(-slim)?$", lines[0])
    assert any("scripts/setup.sh" in l and l.startswith("RUN") for l in lines)
    assert "python-is-python3" in text and "OMP_NUM_THREADS=1" in text and "VOLUME /work/out" in text
    cmd = [l for l in lines if l.startswith("CMD")][-1]
    assert '"python", "demos/biaxial.py"' in cmd and '"/work/out"' in cmd


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    cmd = "scripts/setup.sh && scripts/py -m pytest -q tests"
    assert cmd in readme and cmd in (ROOT / ".ci" / "run").read_text()
    assert "scripts/setup.sh && scripts/py demos/biaxial.py" in readme


def test_setup_lists_every_package():
    text = (ROOT / "scripts" / "setup.sh").read_text()
    for p in ("python3-dolfinx", "yade", "python3-mpi4py", "python3-h5py", "python3-meshio", "python3-numpy",
              "python3-matplotlib", "python3-pytest", "python3-pytest-xdist", "python3-gmsh", "paraview", "xvfb"):
        assert re.search(rf"(^|[\s\"]){re.escape(p)}(\s|\")", text), p


def test_coupling_never_imports_yade_and_yade_rve_never_dolfinx():
    mods = sorted(".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
                  for f in (ROOT / "coupling").rglob("*.py"))
    code = (f"import sys, {', '.join(mods)}\n"
            "print('YADE' if any(m == 'yade' or m.startswith('yade.') for m in sys.modules) else 'CLEAN')")
    assert run_py("-c", code).strip().endswith("CLEAN")
    code = ("import sys, yade_rve.rve, yade_rve.packing, yade_rve.reference, yade_rve.worker\n"
            "print('DOLFINX' if any(m.startswith(('dolfinx', 'ufl', 'basix')) for m in sys.modules) else 'CLEAN')")
    assert run_py("-c", code).strip().endswith("CLEAN")
    for f in (ROOT / "coupling").rglob("*.py"):
        assert not re.search(r"^\s*(import|from)\s+yade\b", f.read_text(), re.M), f
    for f in (ROOT / "yade_rve").glob("*.py"):
        assert not re.search(r"^\s*(import|from)\s+(dolfinx|ufl|basix)\b", f.read_text(), re.M), f


def test_platform_yade_runs_in_a_subprocess(tmp_path):
    """YADE started the way the project starts it: Debian's Python, `python -m yade_rve`."""
    out = run_py("-m", "yade_rve", "prepare", "--particles", "20", "--out", tmp_path / "p.xml.bz2")
    assert '"particles": 20' in out and (tmp_path / "p.xml.bz2").stat().st_size > 1000


def test_wrapper_uses_debian_python_whatever_is_first_on_path(tmp_path):
    fake = tmp_path / "python3"
    fake.write_text("#!/bin/sh\necho wrong interpreter; exit 1\n")
    fake.chmod(0o755)
    env = dict(ENV, PATH=f"{tmp_path}:{ENV['PATH']}")
    p = subprocess.run([str(ROOT / "scripts" / "py"), "-c", "import dolfinx, sys; print(sys.executable)"],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 0 and p.stdout.strip() == PY


def test_a_demo_run_by_a_python_without_debians_packages_runs_again_under_debians():
    """``python3 demos/...`` under an interpreter that sees none of Debian's packages (a pyenv python3 first on
    PATH; here Debian's own with -S, no site-packages) is run again by scripts/py with the same arguments; a
    second failure gets an error that names the fix, before any work."""
    # PYTHONPATH: the package importable, as an install or scripts/py makes it; -S: none of Debian's packages
    env = {k: v for k, v in ENV.items() if k != "FEMXDEM_RERUN"}
    cmd = [PY, "-S", str(ROOT / "demos" / "biaxial.py"), "--help"]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert "usage: biaxial.py" in p.stdout and "--paper" in p.stdout  # only Debian's Python gets that far
    assert "running this command again" in p.stderr
    p = subprocess.run(cmd, capture_output=True, text=True, env=dict(env, FEMXDEM_RERUN="1"), cwd=ROOT)
    assert p.returncode != 0 and "usage" not in p.stdout
    assert "dolfinx is not importable" in p.stderr and "scripts/setup.sh" in p.stderr


def test_the_package_installs_into_a_venv_with_the_system_packages(tmp_path):
    """``pip install -e .`` into a venv with the system site packages (Debian's dolfinx and YADE): the package and
    its subpackages import from anywhere, without PYTHONPATH or sys.path edits."""
    import shutil
    src = tmp_path / "src"
    for name in ("coupling", "yade_rve"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    venv = tmp_path / "venv"
    subprocess.run([PY, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    env = {k: v for k, v in ENV.items() if k != "PYTHONPATH"}
    p = subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "--no-build-isolation", "--no-index", "-e",
                        str(src)], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stdout + p.stderr
    code = ("import coupling.api, coupling.scenes.biaxial, coupling.comparisons.biaxial, coupling.farms.persistent, "
            "coupling.io.checkpoint, yade_rve.rve; print(coupling.api.__file__)")
    p = subprocess.run([str(venv / "bin" / "python"), "-c", code], capture_output=True, text=True, env=env,
                       cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stdout.strip().splitlines()[-1] == str(src / "coupling" / "api.py"), p.stdout
