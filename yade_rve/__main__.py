"""Command line of the YADE side: ``python -m yade_rve {prepare, reference, worker}``.

Run with Debian's interpreter (``scripts/py -m yade_rve ...``).  Bad input
exits with code 2 and a one-line message naming the input, before YADE starts.
"""
import argparse
import json
import os
import sys


DEFAULT_PARTICLES = {2: 400, 3: 1000}  # per RVE; 3D: see benchmarks/README.md (RVE size in 3D)


def _positive(kind):
    def conv(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}")
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text}")
        return v
    return conv


def _particles(text):
    v = _positive(int)(text)
    if v < 10:
        raise argparse.ArgumentTypeError(f"at least 10 particles are needed, got {v}")
    return v


def parser():
    ap = argparse.ArgumentParser(prog="python -m yade_rve", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    pr = sub.add_parser("prepare", help="build a periodic packing, 2D discs or 3D spheres (xml.bz2 + json)")
    pr.add_argument("--dim", type=int, choices=[2, 3], default=2, help="2: discs (plane strain), 3: spheres")
    pr.add_argument("--particles", type=_particles, default=None,
                    help="discs or spheres (default 400 in 2D, %d in 3D)" % DEFAULT_PARTICLES[3])
    pr.add_argument("--pressure", type=_positive(float), default=1e5, help="Pa, compression")
    pr.add_argument("--seed", type=int, default=1)
    pr.add_argument("--loose", action="store_true", help="compact with friction (loose packing)")
    pr.add_argument("--material", default=None, metavar="FILE.json",
                    help="material parameters and contact law (see: python -m yade_rve parameters)")
    pr.add_argument("--out", required=True, help="PATH.xml.bz2")
    sub.add_parser("parameters", help="list the material parameters --material takes, with defaults and units")
    rf = sub.add_parser("reference", help="pure-DEM test on one RVE")
    rf.add_argument("--rve", required=True, help="prepared RVE .xml.bz2")
    rf.add_argument("--test", required=True,
                    choices=["biaxial", "simple-shear", "cyclic-simple-shear", "triaxial", "undrained-biaxial"],
                    help="triaxial: a 3D RVE (ezz controlled, sxx = syy = -pressure); the others: 2D; "
                         "undrained-biaxial: --pressure is the total confining stress, the pore fluid a "
                         "volumetric spring (--pore-pressure, --fluid-modulus)")
    rf.add_argument("--pressure", type=_positive(float), default=1e5, help="Pa, confining")
    rf.add_argument("--pore-pressure", type=_positive(float), default=1e5, help="undrained: initial, Pa")
    rf.add_argument("--fluid-modulus", type=_positive(float), default=2.2e9, help="undrained: K_f, Pa")
    rf.add_argument("--axial-strain", type=_positive(float), default=0.05,
                    help="biaxial: |eyy| to reach; triaxial: |ezz|")
    rf.add_argument("--shear-strain", type=_positive(float), default=0.05, help="simple shear: gamma")
    rf.add_argument("--amplitude", type=_positive(float), default=3e4,
                    help="cyclic: shear stress amplitude (Pa), or shear strain with --constant-volume")
    rf.add_argument("--cycles", type=_positive(int), default=5)
    rf.add_argument("--constant-volume", action="store_true")
    rf.add_argument("--strain-per-step", type=_positive(float), default=1e-5)
    rf.add_argument("--out", required=True, help="output folder (response.csv)")
    rb = sub.add_parser("references", help="several prepare + reference jobs through yade-batch")
    rb.add_argument("--table", required=True, help="yade-batch table (columns: particles pressure seed loose "
                                                  "test strain rate)")
    rb.add_argument("--jobs", type=_positive(int), default=2)
    rb.add_argument("--out", required=True, help="output folder (one line_<N>/ per table line)")
    su = sub.add_parser("summary", help="the summary json of an RVE state (dimension, particles, stress, micro "
                                        "state) that prepare writes; for a scene made elsewhere")
    su.add_argument("--rve", required=True, help="RVE state .xml.bz2")
    su.add_argument("--out", required=True, help="PATH.json")
    mo = sub.add_parser("micro", help="force-chain VTK and contact-normal rose diagram of RVE states (several "
                                      "--rve/--name pairs: all in one YADE process)")
    mo.add_argument("--rve", required=True, action="append", help="RVE state .xml.bz2 (repeatable)")
    mo.add_argument("--out", required=True, help="output folder")
    mo.add_argument("--name", action="append", help="file name prefix, one per --rve (default with one --rve: rve)")
    wk = sub.add_parser("worker", help="persistent RVE worker (speaks yade_rve.exchange on stdin/stdout)")
    from .exchange import TRIALS
    wk.add_argument("--trials", choices=TRIALS, default="fork",
                    help="how an iteration restarts from the converged states: a fork per evaluation "
                         "(default) or scene-string restores in one process")
    return ap


def check_rve_file(path, name="--rve", binary_ok=False):
    """Exit 2 unless ``path`` is a complete YADE .xml.bz2 scene (checked before YADE starts); with
    ``binary_ok`` a YADE binary state (.bin, the run's fast copies) is accepted if it exists."""
    from .file_io import rve_file_problem
    problem = None if binary_ok and str(path).endswith(".bin") and os.path.isfile(path) else rve_file_problem(path)
    if problem:
        print(f"error: {name} {path}: {problem}", file=sys.stderr)
        sys.exit(2)


def run_references(args):
    """Run the table's jobs with yade-batch; exit 1 naming every job that left no response.csv."""
    import subprocess
    if not os.path.isfile(args.table):
        sys.exit(f"error: --table {args.table}: no such file")
    lines = [l for l in open(args.table) if l.strip() and not l.lstrip().startswith("#")]
    if len(lines) < 2:
        sys.exit(f"error: --table {args.table}: needs a header line and at least one job line")
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)  # the job imports yade_rve from this checkout
    env = dict(os.environ, OMP_NUM_THREADS="1", FEMXDEM_REFERENCES_OUT=out,
               PYTHONPATH=root + (os.pathsep + os.environ["PYTHONPATH"] if os.environ.get("PYTHONPATH") else ""))
    cmd = ["yade-batch", "-j", str(args.jobs), "--job-threads", "1", "--log", os.path.join(out, "job.%.log"),
           os.path.abspath(args.table), os.path.join(here, "reference_job.py")]
    proc = subprocess.run(cmd, env=env, cwd=out, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # yade-batch exits 0 even when jobs fail: check every job's result
    table_lines = [i + 1 for i, l in enumerate(open(args.table))
                   if l.strip() and not l.lstrip().startswith("#")][1:]
    missing = [n for n in table_lines if not os.path.exists(os.path.join(out, f"line_{n}", "response.csv"))]
    for n in table_lines:
        state = "FAILED (see " + os.path.join(out, f"job.{n}.log") + ")" if n in missing else "ok"
        print(f"table line {n}: {state}")
    if missing:
        print(proc.stdout[-2000:], file=sys.stderr)
        return 1
    return 0


def _bad(message):
    """Print ``error: MESSAGE`` and return exit code 2 (bad input, found before YADE starts)."""
    print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv=None):
    args = parser().parse_args(argv)
    if args.cmd == "worker":
        from . import worker
        return worker.serve(args.trials)
    if args.cmd == "parameters":
        from . import materials
        print("\n".join(materials.table()))
        return 0
    if args.cmd == "prepare":
        from . import materials
        try:
            material = materials.read(args.material) if args.material else materials.defaults()
        except ValueError as e:
            return _bad(str(e))
        if not args.out.endswith(".xml.bz2"):
            return _bad(f"--out {args.out}: must end with .xml.bz2")
        summary_json = os.path.abspath(args.out[: -len(".xml.bz2")] + ".json")
        if args.material and os.path.abspath(args.material) == summary_json:
            return _bad(f"--material {args.material}: prepare writes the RVE's summary there; name the material "
                        "file differently")
        d = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(d) or not os.access(d, os.W_OK):
            return _bad(f"--out {args.out}: folder {d} is missing or not writable")
        from . import packing
        n = args.particles or DEFAULT_PARTICLES[args.dim]
        s = packing.prepare(args.out, n, args.pressure, args.seed, args.loose, dim=args.dim, material=material)
        print(json.dumps({k: v for k, v in s.items() if k in ("dim", "particles", "void_ratio", "coordination")
                          or k.startswith("stress_")}))
        return 0
    if args.cmd == "references":
        return run_references(args)
    if args.cmd == "micro":
        names = args.name or (["rve"] if len(args.rve) == 1 else [])
        if len(names) != len(args.rve):
            return _bad(f"--name: give one per --rve ({len(args.rve)} states, {len(args.name or [])} names)")
        if len(set(names)) != len(names):
            return _bad(f"--name: the names must differ (each names its files), got {', '.join(names)}")
        for path in args.rve:
            check_rve_file(path, binary_ok=True)
        os.makedirs(args.out, exist_ok=True)
        from . import micro_output
        for path, name in zip(args.rve, names):
            print(json.dumps(dict(name=name, **micro_output.write_micro(path, args.out, name))), flush=True)
        return 0
    check_rve_file(args.rve)
    if args.cmd == "summary":
        from . import homogenise
        from .deformation import settle_cell_rate
        from .file_io import atomic_write_text
        from .yade_env import O
        O.load(str(args.rve))
        settle_cell_rate()  # as an RVE loading it would
        atomic_write_text(args.out, json.dumps(homogenise.summary(), indent=1))
        return 0
    os.makedirs(args.out, exist_ok=True)
    if not os.access(args.out, os.W_OK):
        sys.exit(f"error: --out {args.out}: not writable")
    from . import reference
    try:
        rows = _reference_rows(reference, args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    reference.write_csv(rows, os.path.join(args.out, "response.csv"))
    print(f"wrote {len(rows)} rows to {os.path.join(args.out, 'response.csv')}")
    return 0


def _reference_rows(reference, args):
    """The rows of the pure-DEM test ``args.test``."""
    if args.test == "triaxial":
        rows = reference.run_triaxial(args.rve, args.pressure, args.axial_strain, args.strain_per_step)
    elif args.test == "undrained-biaxial":
        rows = reference.run_undrained_biaxial(args.rve, args.pressure, args.pore_pressure, args.fluid_modulus,
                                               args.axial_strain, args.strain_per_step)
    elif args.test == "biaxial":
        rows = reference.run_biaxial(args.rve, args.pressure, args.axial_strain, args.strain_per_step)
    elif args.test == "simple-shear":
        rows = reference.run_simple_shear(args.rve, args.pressure, args.shear_strain, args.strain_per_step)
    else:
        rows = reference.run_cyclic_simple_shear(args.rve, args.pressure, args.amplitude, args.cycles,
                                                 args.strain_per_step, args.constant_volume)
    return rows


if __name__ == "__main__":
    sys.exit(main())
