"""Headless ParaView renders of a run's last step: ``scripts/py -m coupling.io.render OUT``.

Writes ``OUT/render/fields_<field>.png`` (the deformed specimen coloured by accumulated deviatoric strain,
void ratio and particle rotation: the paper's Fig. 5) and ``OUT/render/force_chains_<name>.png`` for the
micro output's RVEs at the last step (Fig. 6), by running :mod:`coupling.io.paraview_scenes` in ``pvpython``.
With no display, it starts its own virtual X server (``Xvfb -displayfd``: the server takes a free display
number itself, so concurrent runs cannot race for one) for each attempt, since ParaView cannot render off screen
without one here. pvpython's output of the last attempt is kept in ``OUT/render/pvpython.log``.
"""
import argparse
import contextlib
import glob
import os
import select
import shutil
import subprocess
import sys
import time

from yade_rve.file_io import atomic_write_text

HERE = os.path.dirname(os.path.abspath(__file__))


def command():
    """The pvpython command and the Xvfb one (None with a display), or (None, None, the reason it cannot run)."""
    pvpython = shutil.which("pvpython")
    if pvpython is None:
        return None, None, "pvpython not found (Debian package paraview)"
    if os.environ.get("DISPLAY"):
        return [pvpython], None, None
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        return None, None, "no display and no Xvfb (Debian package xvfb)"
    return [pvpython], [xvfb, "-screen", "0", "1920x1080x24", "-nolisten", "tcp", "-noreset"], None


@contextlib.contextmanager
def display(xvfb, timeout=30):
    """The X display to render on: the present one (``xvfb`` None), or a new Xvfb's, stopped on exit."""
    if xvfb is None:
        yield os.environ["DISPLAY"]
        return
    r, w = os.pipe()
    server = subprocess.Popen(xvfb + ["-displayfd", str(w)], pass_fds=(w,), stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    os.close(w)
    try:
        number = b""
        t_end = time.monotonic() + timeout
        while not number.endswith(b"\n") and time.monotonic() < t_end:
            if not select.select([r], [], [], max(t_end - time.monotonic(), 0))[0]:
                break
            chunk = os.read(r, 16)
            if not chunk:
                break
            number += chunk
        if not number.strip().isdigit():
            server.kill()
            err = server.communicate()[1].decode(errors="replace").strip()
            raise OSError(f"Xvfb did not start: {err if len(err) < 1200 else err[:500] + ' ... ' + err[-600:]}")
        yield f":{number.strip().decode()}"
    finally:
        os.close(r)
        if server.poll() is None:
            server.terminate()
            try:
                server.wait(10)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()


def last_step_micro_names(out):
    """The micro output names of the last step written (e.g. most_sheared_step40)."""
    files = glob.glob(os.path.join(out, "micro", "*-intrs-*.vtk"))
    names = sorted({os.path.basename(p).split("-intrs-")[0] for p in files})
    steps = {n: int(n.rsplit("_step", 1)[1]) for n in names if "_step" in n}
    last = max(steps.values(), default=None)
    return [n for n in names if steps.get(n) == last]


def pvpython_env():
    """The environment for pvpython: without the MPI launcher's variables (pvpython initialises MPI
    itself; inheriting an mpirun's would make it join, and abort or wait on, that job), Open MPI kept off
    the network as in :mod:`coupling`."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "OPAL_", "PMI_", "HYDRA_"))
           or k.startswith("OMPI_ALLOW_RUN_AS_ROOT")}
    env.update(OMPI_MCA_ess_singleton_isolated="1", OMPI_MCA_btl="self,vader")
    return env


def render(out, timeout=600, attempts=3):
    """Render the run in ``out``; return (the PNG paths, None) or ([], why not). Each attempt has its own X server;
    a failed one is retried (a virtual display or pvpython can fail for reasons outside the run)."""
    pvpython, xvfb, why = command()
    if pvpython is None:
        return [], why
    if not os.path.exists(os.path.join(out, "fields.xdmf")):
        return [], f"{out}/fields.xdmf is missing"
    render_dir = os.path.join(out, "render")
    os.makedirs(render_dir, exist_ok=True)
    for attempt in range(1, attempts + 1):
        hung = False
        try:
            with display(xvfb) as name:
                p = subprocess.run(pvpython + [os.path.join(HERE, "paraview_scenes.py"), out, render_dir,
                                               *last_step_micro_names(out)], stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, timeout=timeout,
                                   env=dict(pvpython_env(), DISPLAY=name), stdin=subprocess.DEVNULL)
            output, code = p.stdout, p.returncode
        except OSError as e:
            output, code = str(e), None
        except subprocess.TimeoutExpired:
            output, code, hung = f"timed out after {timeout} s", None, True
        atomic_write_text(os.path.join(render_dir, "pvpython.log"), f"attempt {attempt}, exit {code}\n{output}")
        if code == 0 and "RENDERED" in output:
            return sorted(glob.glob(os.path.join(render_dir, "*.png"))), None
        if hung:
            break  # a hung render is not retried: that would only multiply the wait
    return [], f"pvpython failed {attempt} time(s) (exit {code}; {render_dir}/pvpython.log): {output[-1500:]}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out", help="a run's output folder")
    args = ap.parse_args(argv)
    pngs, why = render(os.path.abspath(args.out))
    if why:
        print(f"error: {why}", file=sys.stderr)
        return 1
    print("\n".join(pngs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
