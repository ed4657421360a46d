"""Headless ParaView renders of a run's last step: ``scripts/py -m coupling.render OUT``.

Writes ``OUT/render/fields_<field>.png`` (the deformed specimen coloured by accumulated deviatoric strain,
void ratio and particle rotation: the paper's Fig. 5) and ``OUT/render/force_chains_<name>.png`` for the
micro output's RVEs at the last step (Fig. 6), by running :mod:`coupling.paraview_scenes` in ``pvpython``
under ``xvfb-run`` when there is no display (ParaView cannot render off screen without one here).
"""
import argparse
import glob
import os
import shutil
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def command():
    """The command that runs the pvpython scene script, or None with the reason it cannot run."""
    pvpython = shutil.which("pvpython")
    if pvpython is None:
        return None, "pvpython not found (Debian package paraview)"
    if os.environ.get("DISPLAY"):
        return [pvpython], None
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        return None, "no display and no xvfb-run (Debian packages xvfb, xauth)"
    return [xvfb, "-a", pvpython], None


def last_step_micro_names(out):
    """The micro output names of the last step written (e.g. most_sheared_step40)."""
    names = sorted({os.path.basename(p).split("-intrs-")[0] for p in glob.glob(os.path.join(out, "micro", "*-intrs-*.vtk"))})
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


def render(out, timeout=600):
    """Render the run in ``out``; return (the PNG paths, None) or ([], why not)."""
    cmd, why = command()
    if cmd is None:
        return [], why
    if not os.path.exists(os.path.join(out, "fields.xdmf")):
        return [], f"{out}/fields.xdmf is missing"
    render_dir = os.path.join(out, "render")
    for attempt in range(2):  # xvfb-run -a can lose the race for a display number to a concurrent run: retry once
        p = subprocess.run(cmd + [os.path.join(HERE, "paraview_scenes.py"), out, render_dir,
                                  *last_step_micro_names(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, timeout=timeout, env=pvpython_env(), stdin=subprocess.DEVNULL)
        if p.returncode == 0 and "RENDERED" in p.stdout:
            return sorted(glob.glob(os.path.join(render_dir, "*.png"))), None
    return [], f"pvpython failed ({p.returncode}): {p.stdout[-1500:]}"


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
