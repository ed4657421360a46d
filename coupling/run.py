"""A multiscale run from start to end: options, progress, outputs (response.csv, fields.xdmf).

Output folder contents:

* ``response.csv``: one row per converged load step (strains, boundary stresses,
  p, q, Newton iterations, residual, wall seconds, mean micro state);
* ``config.json``: the full configuration and software versions;
* ``fields.xdmf`` + ``.h5``: time series of the displacement (nodal) and cell
  fields (stress tensor, p, q, void ratio, accumulated deviatoric strain,
  mean particle rotation, coordination number, fabric anisotropy);
* ``checkpoints/step_KKKKK/``: every ``checkpoint_every`` steps (and the first and last), the
  converged RVE states (``states/*.xml.bz2``) and the FEM state; ``--resume`` continues from the last;
* ``logs/``: worker logs.
"""
import argparse
import csv
import json
import os
import platform
import shutil
import sys
import time

import numpy as np
from mpi4py import MPI

from .farms import BACKENDS, TRIALS, FarmError, make_farm
from yade_rve.files import atomic_write_text
from .solver import MultiscaleSolver, NewtonOptions, NonConvergence

def add_common_options(ap, steps, strain, mesh, particles, rtol=1e-3):
    """Options shared by the demos; defaults are each demo's quick run."""
    ap.add_argument("--out", default="out", help="output folder")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    ap.add_argument("--mesh", nargs=2, type=int, default=mesh, metavar=("NX", "NY"))
    ap.add_argument("--particles", type=int, default=particles, help="discs per RVE")
    ap.add_argument("--seed", type=int, default=1, help="packing seed")
    ap.add_argument("--rve", default=None, help="a prepared RVE (.xml.bz2) for every Gauss point, instead of "
                                                "preparing one from --particles/--pressure/--seed")
    ap.add_argument("--pressure", type=float, default=1e5, help="confining pressure, Pa")
    ap.add_argument("--steps", type=int, default=steps, help="load steps")
    if strain is not None:  # (the cavity demo's increments come from --inflation / --steps instead)
        ap.add_argument("--strain-per-step", type=float, default=strain,
                        help="strain per load step (axial; shear in simple shear)")
    ap.add_argument("--dem-strain-rate", type=float, default=1e-5, help="largest strain per DEM step")
    ap.add_argument("--relax", type=float, default=None, help="relax RVEs to this unbalanced force ratio")
    ap.add_argument("--tangent", default="eq5", choices=["eq5", "perturbation"],
                    help="RVE tangent: homogenised Eq. 5 stiffness, or finite differences (persistent backend)")
    ap.add_argument("--backend", default="persistent", help=f"RVE farm: {', '.join(BACKENDS)}")
    ap.add_argument("--workers", type=int, default=None, help="YADE processes per MPI rank (default: cores/ranks)")
    ap.add_argument("--trials", default="fork", choices=TRIALS,
                    help="persistent backend: each evaluation in a fork of the worker holding the converged "
                         "RVEs (default), or restoring scene-string copies (slower, for comparison)")
    ap.add_argument("--rtol", type=float, default=rtol, help="relative residual tolerance")
    ap.add_argument("--utol", type=float, default=1e-2, help="tolerance of the last displacement correction, relative to the load step's increment")
    ap.add_argument("--max-iter", type=int, default=15, help="RVE evaluations per step before a cut")
    ap.add_argument("--max-cuts", type=int, default=4, help="step halvings before the run stops (0: no cutting)")
    ap.add_argument("--acceleration", default="aitken", choices=["aitken", "none"],
                    help="relaxation of the Newton corrections (Aitken / Irons-Tuck) or plain corrections")
    ap.add_argument("--no-predictor", dest="predictor", action="store_false",
                    help="start each step from zero instead of the previous step's increment")
    ap.add_argument("--checkpoint-every", type=int, default=5,
                    help="checkpoint every K steps and at the last (0: none, except the first and last "
                         "steps' RVE states that the micro output needs)")
    ap.add_argument("--keep-checkpoints", type=int, default=3, help="complete checkpoints kept (plus step 1)")
    ap.add_argument("--resume", nargs="?", const=True, default=None, metavar="DIR",
                    help="continue the run in DIR (default: --out) from its last complete checkpoint")
    ap.add_argument("--no-micro", dest="micro", action="store_false", help="skip the micro output (VTK, roses)")
    ap.add_argument("--no-reference", action="store_true", help="skip the pure-DEM reference run")
    return ap


def bad_option(name, msg):
    """Exit 2 with ``error: NAME: MSG`` (printed once), before any computation."""
    if MPI.COMM_WORLD.rank == 0:
        print(f"error: {name}: {msg}", file=sys.stderr)
    sys.exit(2)


def validate(args):
    """Check every option before any computation; exit 2 with a message naming the bad one."""
    bad = bad_option
    if args.mesh[0] < 1 or args.mesh[1] < 1:
        bad("--mesh", f"needs at least one element in each direction, got {args.mesh}")
    if args.particles < 10:
        bad("--particles", f"at least 10 discs per RVE, got {args.particles}")
    for name in ("pressure", "strain_per_step", "dem_strain_rate", "rtol", "utol"):
        if not getattr(args, name, 1.0) > 0:
            bad("--" + name.replace("_", "-"), f"must be positive, got {getattr(args, name)}")
    if args.steps < 1:
        bad("--steps", f"must be at least 1, got {args.steps}")
    if args.relax is not None and not args.relax > 0:
        bad("--relax", f"must be positive, got {args.relax}")
    if args.backend not in BACKENDS:
        bad("--backend", f"unknown backend {args.backend!r}; choose one of {', '.join(BACKENDS)}")
    if args.tangent != "eq5" and args.backend != "persistent":
        bad("--tangent", f"{args.tangent} needs --backend persistent, not {args.backend}")
    if args.workers is not None and args.workers < 1:
        bad("--workers", f"must be at least 1, got {args.workers}")
    if args.rve is not None:
        from yade_rve.files import rve_file_problem
        problem = rve_file_problem(args.rve)
        if problem:
            bad("--rve", f"{args.rve}: {problem}")
        if not os.path.exists(args.rve[: -len(".xml.bz2")] + ".json"):
            bad("--rve", f"{args.rve}: its summary {args.rve[:-8]}.json (written by yade_rve prepare) is missing")
        args.rve = os.path.abspath(args.rve)
    if args.max_cuts < 0:
        bad("--max-cuts", f"must be at least 0, got {args.max_cuts}")
    if args.max_iter < 1:
        bad("--max-iter", f"must be at least 1, got {args.max_iter}")
    if args.checkpoint_every < 0 or args.keep_checkpoints < 1:
        bad("--checkpoint-every/--keep-checkpoints", "must be >= 0 and >= 1")
    if isinstance(args.resume, str):
        args.out = args.resume
    out = os.path.abspath(args.out)
    if args.resume:
        from . import checkpoint
        if not checkpoint.completed(out):
            bad("--resume", f"{out} holds no complete checkpoint")
        saved = json.load(open(os.path.join(out, "config.json")))["options"]
        for key, value in saved.items():  # the run continues with its own settings
            if key not in ("out", "overwrite", "resume", "workers"):
                setattr(args, key, value)
        ranks = json.load(open(os.path.join(checkpoint.completed(out)[-1][1], "run.json")))["ranks"]
        if ranks != MPI.COMM_WORLD.size:
            bad("--resume", f"the checkpoint was written by {ranks} MPI rank(s), not {MPI.COMM_WORLD.size}")
    elif os.path.exists(out) and os.listdir(out) and not args.overwrite:
        bad("--out", f"{out} exists and is not empty; use --overwrite to replace it (or --resume)")
    parent = os.path.dirname(out)
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        bad("--out", f"folder {parent} is missing or not writable")
    if args.workers is None:
        args.workers = max(1, (os.cpu_count() or 1) // MPI.COMM_WORLD.size)


def versions():
    import dolfinx
    v = dict(python=sys.version.split()[0], dolfinx=dolfinx.__version__, numpy=np.__version__,
             platform=platform.platform(), mpi_ranks=MPI.COMM_WORLD.size)
    import subprocess
    for pkg in ("yade", "python3-dolfinx", "paraview"):  # Debian package versions
        p = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", pkg], capture_output=True, text=True)
        v[pkg] = p.stdout.strip() if p.returncode == 0 else "not installed"
    return v


class FieldWriter:
    """fields.xdmf: the initial mesh, the total displacement (warp by it in ParaView) and DG0 cell fields."""

    def __init__(self, solver, path):
        from dolfinx import fem, io
        self.solver, self.fem = solver, fem
        self.V0 = fem.FunctionSpace(solver.msh, ("DG", 0))
        self.T0 = fem.TensorFunctionSpace(solver.msh, ("DG", 0))
        self.total = fem.Function(solver.V)
        degree = solver.msh.geometry.cmap.degree
        self.disp = fem.Function(fem.VectorFunctionSpace(solver.msh, ("CG", degree)), name="displacement")
        self.file = io.XDMFFile(solver.comm, path, "w")
        self.file.write_mesh(solver.msh)

    def write(self, t, u, cells):
        """Write time t: the displacement dof array ``u`` and the cell fields {name: (n_own[, 4])}."""
        from .quadrature import cell_function
        self.total.x.array[:] = u
        self.disp.interpolate(self.total)  # into the geometry's Lagrange space (e.g. from serendipity)
        self.file.write_function(self.disp, t)
        for name, values in cells.items():
            space = self.T0 if np.ndim(values) > 1 else self.V0
            self.file.write_function(cell_function(space, values, name), t)

    def close(self):
        self.file.close()


def run(specimen, args, title):
    """Run (or, with ``args.resume``, continue) the multiscale problem of ``specimen``; return the rows."""
    from . import checkpoint
    from .rve_files import prepared_rve
    from yade_rve.exchange import MICRO_KEYS
    comm = MPI.COMM_WORLD
    out = os.path.abspath(args.out)
    resume = checkpoint.completed(out)[-1] if args.resume else None
    if comm.rank == 0:
        if os.path.exists(out) and args.overwrite and not resume:
            shutil.rmtree(out)
        os.makedirs(os.path.join(out, "logs"), exist_ok=True)
    comm.barrier()
    log = print if comm.rank == 0 else (lambda *a, **k: None)
    rve = args.rve or (prepared_rve(args.particles, args.pressure, args.seed, loose=getattr(args, "loose", False))
                       if comm.rank == 0 else None)
    rve = comm.bcast(rve, root=0)
    if comm.rank == 0 and not resume:
        config = dict(title=title, options=vars(args), specimen=specimen.__dict__, rve=rve, versions=versions())
        atomic_write_text(os.path.join(out, "config.json"), json.dumps(config, indent=1, default=str))
    work = os.path.join(out, "work", f"rank{comm.rank}")

    def farm_factory(gps):
        states = checkpoint.state_files(resume[1], gps) if resume else rve
        return make_farm(args.backend, gps, states, args.workers, args.dem_strain_rate, args.relax, work,
                         tangent=args.tangent, trials=args.trials)

    opts = NewtonOptions(rtol=args.rtol, utol=args.utol, max_iter=args.max_iter, predictor=args.predictor,
                         max_cuts=args.max_cuts, acceleration=args.acceleration)
    log(f"{title}: {args.mesh[0]} x {args.mesh[1]} elements, {args.particles}-disc RVEs, backend "
        f"{args.backend} x {args.workers} per rank, {comm.size} rank(s), {args.steps} steps"
        + (f"; resuming after step {resume[0]} from {resume[1]}" if resume else ""))
    t_start = time.perf_counter()
    solver = MultiscaleSolver(specimen.mesh(comm), specimen.boundaries(), farm_factory, specimen.dirichlet(),
                              specimen.loads(), element=specimen.element, qdegree=specimen.qdegree,
                              options=opts, log=log, platens=specimen.platens())
    n_gp = comm.allreduce(solver.q.n, op=MPI.SUM)
    fields = FieldWriter(solver, os.path.join(out, "fields.xdmf"))  # on the initial mesh, before any restore
    if resume:
        saved, data, history = checkpoint.load(resume[1], comm.rank)
        if not np.array_equal(data["gps"], solver.q.gps):
            raise SystemExit(f"error: --resume {out}: the Gauss points differ from the checkpoint's")
        solver.u.x.array[:] = data["u"]
        solver.msh.geometry.x[:] = data["x"]
        solver.stress_conv, solver.tangent_conv = data["stress"], data["tangent"]
        solver.set_material(solver.stress_conv, solver.tangent_conv)
        solver.micro = {n: data[f"micro_{n}"] for n in MICRO_KEYS}
        solver.du_prev, solver.frac_prev = data.get("du_prev"), float(data["frac_prev"])
        drive = data.get("drive_prev")
        solver.drive_prev = drive if drive is not None and drive.size else None
        solver.step_count = first = saved["step"]
        solver.acc_dev = acc_dev = data["acc_dev"]
        rows = saved["rows"]
        specimen.restore(rows, acc_dev)
    else:
        first, history = 0, []
        acc_dev = solver.acc_dev
        prepared = json.load(open(rve[: -len(".xml.bz2")] + ".json"))  # micro state of the initial RVEs
        rows = [dict(step=0, **specimen.response(solver), iterations=0, residual=0.0, correction=0.0, cuts=0,
                     wall_seconds=0.0, **{k: prepared[k] for k in ("void_ratio", "coordination", "rotation")})]
        specimen.accepted(solver, rows[0], acc_dev)
        micro0 = {k: np.full(solver.q.n, float(prepared[k])) for k in MICRO_KEYS}
        history.append((0.0, solver.u.x.array.copy(), cell_fields(solver, acc_dev, micro0)))
    setup_seconds = time.perf_counter() - t_start
    log(f"  {n_gp} Gauss points; set-up {setup_seconds:.1f} s")
    checkpoint_seconds = 0.0
    for t, u, cells in history:  # a resumed run rewrites the fields of the steps before the checkpoint
        fields.write(t, u, cells)
    try:
        k = first
        start = specimen.progress(first, args.steps)
        while not specimen.finished(k, args.steps):
            k += 1
            t0 = time.perf_counter()
            log(f"  load step {k}" + (f"/{args.steps}" if specimen.fixed_steps else ""))
            fraction, check = specimen.control(solver)
            rep = solver.step(fraction, check)
            acc_dev = solver.acc_dev  # accumulated over the step's accepted sub-steps
            micro = solver.micro
            resp = specimen.response(solver)
            row = dict(step=k, **resp, iterations=rep.iterations, residual=rep.residual,
                       correction=rep.correction, cuts=rep.cuts, wall_seconds=time.perf_counter() - t0)
            for key in ("void_ratio", "coordination", "rotation"):
                row[key] = comm.allreduce(float(micro[key].sum()), op=MPI.SUM) / n_gp
            specimen.accepted(solver, row, acc_dev)
            rows.append(row)
            last = specimen.finished(k, args.steps)
            history.append((float(k), solver.u.x.array.copy(), cell_fields(solver, acc_dev, micro)))
            fields.write(*history[-1])
            if comm.rank == 0:
                write_response(os.path.join(out, "response.csv"), rows)
            every = args.checkpoint_every
            if (every and (k % every == 0 or last)) or ((k == 1 or last) and args.micro):
                tc = time.perf_counter()
                checkpoint.save(out, k, solver, acc_dev, history, rows, args.keep_checkpoints)
                checkpoint_seconds += time.perf_counter() - tc
                log(f"  checkpoint of step {k}: {n_gp} RVE states in {time.perf_counter() - tc:.1f} s", flush=True)
            elapsed = time.perf_counter() - t_start
            done = specimen.progress(k, args.steps)
            left = elapsed / max(done - start, 1e-9) * (1 - done)
            log(f"  step {k} converged in {rep.iterations} iterations (residual {rep.residual:.2e}, "
                f"{rep.cuts} cuts), {row['wall_seconds']:.1f} s; {specimen.summary(row)}; about {left:.0f} s left",
                flush=True)
    except (NonConvergence, FarmError) as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        fields.close()
        try:
            solver.close()
        finally:
            sys.exit(3 if isinstance(e, NonConvergence) else 4)
    fields.close()
    timing = dict(wall_seconds=time.perf_counter() - t_start, setup_seconds=setup_seconds,
                  checkpoint_seconds=checkpoint_seconds, gauss_points=n_gp, steps=args.steps - first,
                  **solver.timing, **{f"farm_{k}": v for k, v in solver.farm.timing.items()})
    summed = ("farm_dem_seconds", "farm_stepping_seconds", "farm_restore_seconds", "farm_workers")  # over ranks; the rest: slowest rank
    timing = {k: comm.allreduce(v, op=MPI.SUM if k in summed else MPI.MAX) for k, v in timing.items()}
    if comm.rank == 0:
        atomic_write_text(os.path.join(out, "timing.json"), json.dumps(timing, indent=1))
    if args.backend != "elastic" and args.micro:
        micro_output(solver, specimen, out, acc_dev, k)
    solver.close()
    log(f"done in {time.perf_counter() - t_start:.1f} s; outputs in {out}")
    return rows


def micro_output(solver, specimen, out, acc_dev, last_step):
    """Force-chain VTK and rose diagrams of the specimen's chosen Gauss points (``micro_points``;
    Fig. 6: least and most sheared, most dilated) at the first and last step, into ``out/micro/``
    (made by the YADE side)."""
    from . import checkpoint
    from .rve_files import yade_rve
    from yade_rve.exchange import state_file_name
    comm = solver.comm
    rows = comm.gather(np.column_stack([solver.q.gps, acc_dev, solver.micro["void_ratio"],
                                        solver.q.coordinates()]), root=0)
    if comm.rank != 0:
        return
    rows = np.vstack(rows)
    picks = specimen.micro_points(rows[:, 4:6], rows[:, 2], rows[:, 3])
    lines = ["role,cell,point,deviatoric_strain,void_ratio"]
    for role, i in picks.items():
        gp = (int(rows[i, 0]), int(rows[i, 1]))
        lines.append(f"{role},{gp[0]},{gp[1]},{rows[i, 2]!r},{rows[i, 3]!r}")
        for step in sorted({1, last_step}):
            state = os.path.join(checkpoint.folder(out, step), "states", state_file_name(gp))
            yade_rve("micro", "--rve", state, "--out", os.path.join(out, "micro"),
                     "--name", f"{role}_step{step}", log=os.path.join(out, "logs", "micro.log"))
    atomic_write_text(os.path.join(out, "micro", "points.csv"), "\n".join(lines) + "\n")


def cell_fields(solver, acc_dev, micro):
    """Cell averages of the Gauss-point quantities for fields.xdmf."""
    q = solver.q
    s = q.cell_mean(solver.stress_conv)
    tensor = np.column_stack([s[:, 0], s[:, 2], s[:, 2], s[:, 1]])
    p = -(s[:, 0] + s[:, 1]) / 2
    qq = np.sqrt((s[:, 0] - s[:, 1]) ** 2 + 4 * s[:, 2] ** 2)
    out = {"stress": tensor, "p": p, "q": qq, "deviatoric_strain": q.cell_mean(acc_dev)}
    names = {"void_ratio": "void_ratio", "rotation": "particle_rotation", "coordination": "coordination",
             "anisotropy": "fabric_anisotropy"}
    for key, name in names.items():
        out[name] = q.cell_mean(micro[key])
    return out


def write_response(path, rows):
    """Rewrite response.csv atomically with all rows so far."""
    import io
    buf = io.StringIO()
    cols = list(dict.fromkeys(k for r in rows for k in r))
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(float(v)) if isinstance(v, (float, np.floating)) else v) for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


def read_csv(path):
    """Columns of a CSV file as numpy arrays (empty cells as NaN)."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows]) for k in rows[0]}


__all__ = ["add_common_options", "validate", "run", "read_csv", "argparse"]
