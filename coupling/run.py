"""A multiscale run from start to end (or, with ``--resume``, from its last checkpoint): the load steps,
their progress lines and the outputs of :mod:`coupling.io.outputs`.

Output folder contents: ``response.csv``, ``config.json`` (the full configuration and software versions),
``fields.xdmf`` + ``.h5``, ``checkpoints/step_KKKKK/`` (by wall time, or every ``checkpoint_every`` steps:
the converged RVE states ``states/*.xml.bz2`` and the FEM state; see :mod:`coupling.io.checkpoint`),
``timing.json``, ``micro/``, ``logs/``.
"""
import json
import os
import sys
import time

import numpy as np
from mpi4py import MPI

from yade_rve.file_io import atomic_write_text

from coupling.cpu_time import cpu_counters, cpu_shares
from coupling.farms import FarmError, make_farm
from coupling.newton import NonConvergence, continue_after
from coupling.options import TOLERANCES, flags
from coupling.progress import Console, log_path
from coupling.io.outputs import FieldWriter, cell_fields, emptied, micro_output, versions, write_response
from coupling.rve_field import field_states
from coupling.solver import MultiscaleSolver


# the micro state's columns of response.csv: means over the domain (weighted by the Gauss points' current volumes)
MEAN_MICRO = ("void_ratio", "coordination", "rotation")


def failure_advice(out, k, saved, done, off):
    """What a user can do after load step ``k`` failed to converge (``done`` of it accepted), the last
    checkpoint being step ``saved`` (0: none; ``off``: checkpoints were switched off)."""
    if saved:
        where = f"step {saved}" + (", the last converged one," if saved == k - 1 else
                                   f" (a resume redoes steps {saved + 1} to {k - 1})")
        return (f"\n{where} is checkpointed: continue with `--resume {out}` and looser tolerances "
                f"({flags(TOLERANCES)}; the other options stay the run's own)")
    if k == 1:
        return "\nthe first step failed: nothing to resume; run again with looser tolerances"
    return ("\nno checkpoint to resume from (--checkpoint-every 0)" if off else
            f"\nno checkpoint to resume from (step {k} was {done:.3g} done when it failed)")


def stolen(before, least=0.02):
    """The progress line's note of the CPU time the host took from this machine (steal, see
    :mod:`coupling.cpu_time`) since the reading ``before``: "" below ``least`` of it or where not measured."""
    steal = cpu_shares(before, cpu_counters()).get("steal", 0.0)
    return f" ({100 * steal:.0f} % of the CPU time taken by the host)" if steal >= least else ""


def retuned_config(out, step, retuned):
    """Record in config.json the options a resume after ``step`` changed: {name: [old, new]}."""
    path = os.path.join(out, "config.json")
    config = json.load(open(path))
    config.setdefault("resumed", []).append(dict(after_step=step, changed=retuned))
    config["options"].update({k: new for k, (_, new) in retuned.items()})
    atomic_write_text(path, json.dumps(config, indent=1, default=str))


def run(specimen, args, title, alongside=None, observers=()):
    """Run (or, with ``args.resume``, continue) the multiscale problem of ``specimen`` with a demo's command-line
    options ``args`` (:func:`coupling.options.run_objects` makes the API's objects of them) and ``observers``
    (coupling.api.Observer); return the rows."""
    from coupling.api import solve
    from coupling.options import run_objects
    objects = run_objects(args)
    return solve(specimen, args.steps, title=title, resume=bool(args.resume), alongside=alongside,
                 options=vars(args), retuned=getattr(args, "retuned", {}), observers=observers, **objects)


def mesh_label(specimen):
    """The problem's mesh as the progress header names it ("2 x 4"; the specimen's own label if it has one)."""
    label = getattr(specimen, "mesh_label", None)
    if label:
        return label
    for names in (("nx", "ny", "nz"), ("nx", "ny"), ("nr", "nt")):
        if all(hasattr(specimen, n) for n in names):
            return " x ".join(str(getattr(specimen, n)) for n in names)
    return "the"


def run_problem(specimen, steps, rves, farm, newton, outputs, title, resume, observers, alongside, options, retuned):
    """:func:`coupling.api.solve`'s run (its arguments as objects; ``resume`` a flag); returns the rows.

    ``alongside`` (on every rank) runs once the run's outputs are written, while rank 0 renders the pictures:
    both take one core, which the RVE workers have left."""
    from coupling.io import checkpoint
    from coupling.farms import trial_memory
    comm = MPI.COMM_WORLD
    out = os.path.abspath(outputs.folder)
    resume = checkpoint.completed(out)[-1] if resume else None
    if comm.rank == 0:
        if os.path.isdir(out) and outputs.overwrite and not resume:
            emptied(out)
        os.makedirs(os.path.join(out, "logs"), exist_ok=True)
    comm.barrier()
    console = Console(log_path(out), verbose=outputs.verbose, rank=comm.rank).activate()
    log, detail = console.info, console.detail
    files = rves.prepared(specimen.dim) if comm.rank == 0 else None  # packings spread over the Gauss points
    files = comm.bcast(files, root=0)
    rve = files[0]
    zones = ({name: r.prepared(specimen.dim) for name, r in (rves.regions or {}).items()}
             if comm.rank == 0 else None)  # the RVEs of the problem's named regions
    zones = comm.bcast(zones, root=0)
    workers = farm.workers_per_rank(comm.size)
    if comm.rank == 0 and not resume:
        config = dict(title=title, options=options, specimen=specimen.__dict__, rve=rve, rve_field=files,
                      rve_regions=zones, versions=versions())
        atomic_write_text(os.path.join(out, "config.json"), json.dumps(config, indent=1, default=str))
    work = os.path.join(out, "work", f"rank{comm.rank}")

    initial_rves = {}  # the Gauss points' RVE files, kept by farm_factory for the initial micro state

    def farm_factory(gps):
        if farm.backend == "persistent":  # before the workers load: a run too large to hold stops here
            from coupling.rve_files import rve_summary
            every = [*files, *sum((zones or {}).values(), [])]
            particles = max(int(rve_summary(f).get("particles", 0)) for f in every)
            trial_memory.check_holding(len(gps), particles, specimen.dim, farm.trials, comm)
        if resume:
            states = checkpoint.state_files(resume[1], gps)
        else:
            states = initial_rves["states"] = gauss_point_rves(gps, files, rves, zones, specimen)
        return make_farm(farm.backend, gps, states, workers, farm.dem_strain_rate, farm.relax, work,
                         tangent=farm.tangent, trials=farm.trials, dim=specimen.dim,
                         tail=farm.tail if continue_after(newton.continuation) is not None else None)

    opts = newton
    log(f"{title}: {mesh_label(specimen)} elements, {rves.particles}-{'disc' if specimen.dim == 2 else 'sphere'} RVEs, "
        f"backend {farm.backend} x {workers} per rank, {comm.size} rank(s), {steps} steps"
        + (f"; resuming after step {resume[0]} from {resume[1]}" if resume else "")
        + "".join(f"; --{k.replace('_', '-')} {old} -> {new}" for k, (old, new) in retuned.items()))
    if resume and comm.rank == 0 and retuned:
        retuned_config(out, resume[0], retuned)
    t_start, cpu_start = time.perf_counter(), cpu_counters()
    solver_class, solver_options = getattr(specimen, "solver", (MultiscaleSolver, {}))
    if resume:  # the checkpoint's solver state, restored below; its modulus is the run's, not the resumed RVEs'
        saved, data, history = checkpoint.load(resume[1], comm.rank)
        if "modulus" in data:
            solver_options = dict(solver_options, modulus=float(data["modulus"]))
    solver = solver_class(specimen.mesh(comm), specimen.boundaries(), farm_factory, specimen.dirichlet(),
                          specimen.loads(), element=specimen.element, qdegree=specimen.qdegree,
                          options=opts, log=detail, platens=specimen.platens(), **solver_options)
    solver.observers = observers
    try:
        trial_memory.check_trials(solver.farm, comm)  # before any step: a run too large for fork trials stops here
    except SystemExit:
        solver.close()
        raise
    n_gp = comm.allreduce(solver.q.n, op=MPI.SUM)
    fields = FieldWriter(solver, os.path.join(out, "fields.xdmf"))  # on the initial mesh, before any restore
    if resume:
        if not np.array_equal(data["gps"], solver.q.gps):
            raise SystemExit(f"error: --resume {out}: the Gauss points differ from the checkpoint's")
        solver.restore_state(data)
        solver.step_count = first = saved["step"]
        acc_dev = solver.acc_dev
        rows = saved["rows"]
        if not np.isfinite(getattr(solver, "time", 0.0)):  # a u-p checkpoint from before the time was kept
            solver.time = float(rows[-1].get("time", np.nan))
        specimen.restore(rows, acc_dev)
        solver.shows_bonds = bool(history) and "intact_bonds" in history[0][2]
    else:
        first, history = 0, []
        acc_dev = solver.acc_dev
        micro0 = initial_micro(initial_rves["states"], solver.q.gps)
        solver.set_micro(micro0)
        solver.shows_bonds = shows_bonds(micro0, comm)
        mean0 = mean_micro(solver, micro0)
        rows = [dict(step=0, **specimen.response(solver), iterations=0, dem_work=0.0, residual=0.0, floor=float("nan"),
                     correction=0.0, cuts=0, wall_seconds=0.0, **mean0)]
        specimen.accepted(solver, rows[0], acc_dev)
        history.append((0.0, solver.u.x.array.copy(), cell_fields(solver, acc_dev, micro0)))
    setup_seconds = time.perf_counter() - t_start
    detail(f"  {n_gp} Gauss points; set-up {setup_seconds:.1f} s")
    checkpoint_seconds, saved = 0.0, first  # saved: the step of the last checkpoint (0: none)
    policy = checkpoint.Policy(outputs.checkpoint_every, outputs.checkpoint_minutes, n_gp, workers * comm.size, comm)
    for t, u, cells in history:  # a resumed run rewrites the fields of the steps before the checkpoint
        fields.write(t, u, cells)

    def save_checkpoint(step, why=""):
        """Checkpoint converged step ``step`` (the solver's state now), timed and logged."""
        nonlocal saved, checkpoint_seconds
        tc = time.perf_counter()
        checkpoint.save(out, step, solver, history, rows, outputs.keep_checkpoints)
        saved, seconds = step, time.perf_counter() - tc
        policy.done(seconds)
        checkpoint_seconds += seconds
        detail(f"  checkpoint of step {step}{why}: {n_gp} RVE states in {seconds:.1f} s")

    def checkpoint_before_cut():
        """Load step k is about to be cut, the solver back at step k - 1: checkpoint that step (none of it
        yet, and the policy affords one), so that a failure after an accepted sub-step can still resume from it."""
        if saved < k - 1 and policy.affordable():
            save_checkpoint(k - 1, f" before cutting step {k}")
    solver.before_cut = checkpoint_before_cut
    try:
        k = first
        start = specimen.progress(first, steps)
        console.start_steps(start)
        while not specimen.finished(k, steps):
            k += 1
            t0, cpu0 = time.perf_counter(), cpu_counters()
            of = f"/{steps}" if specimen.fixed_steps else ""
            detail(f"  load step {k}{of}")
            fraction, check = specimen.control(solver)
            rep = solver.step(fraction, check)
            acc_dev = solver.acc_dev  # accumulated over the step's accepted sub-steps
            micro = solver.micro
            resp = specimen.response(solver)
            row = dict(step=k, **resp, iterations=rep.iterations, dem_work=rep.dem_work, residual=rep.residual,
                       floor=rep.floor, correction=rep.correction, cuts=rep.cuts, wall_seconds=time.perf_counter() - t0)
            row.update(mean_micro(solver, micro))
            specimen.accepted(solver, row, acc_dev)
            rows.append(row)
            for observer in observers:
                observer.step(row, rep, solver)
            last = specimen.finished(k, steps)
            history.append((float(k), solver.u.x.array.copy(), cell_fields(solver, acc_dev, micro)))
            fields.write(*history[-1])
            if comm.rank == 0:
                write_response(os.path.join(out, "response.csv"), rows)
            if k == 1 and outputs.micro:  # the first step's states for the micro output, in YADE's fast binary
                tc = time.perf_counter()
                solver.farm.save_states(micro_states(out, 1), suffix=".bin")
                checkpoint_seconds += time.perf_counter() - tc
            checkpointed = policy.due(k, last)
            if checkpointed:
                save_checkpoint(k)
            elapsed = time.perf_counter() - t_start
            done = specimen.progress(k, steps)
            left = elapsed / max(done - start, 1e-9) * (1 - done)
            floor = " (its floor)" if np.isfinite(rep.floor) else ""
            detail(f"  step {k} converged in {rep.iterations} iterations (residual {rep.residual:.2e}{floor}, "
                   f"{rep.cuts} cuts; DEM work {rep.dem_work:.2f} evaluations), {row['wall_seconds']:.1f} s")
            console.step(f"step {k}{of}: {specimen.summary(row)}; {rep.iterations} evaluations, residual "
                         f"{rep.residual:.1e}{floor}" + (f", {rep.cuts} cuts" if rep.cuts else "")
                         + f"; {row['wall_seconds']:.1f} s{stolen(cpu0)}" + ("; checkpointed" if checkpointed else "")
                         + f"; about {left:.0f} s left", done, postfix=f"step {k}{of}")
    except (NonConvergence, FarmError) as e:
        console.end_steps()
        advice = ""
        if isinstance(e, NonConvergence):
            if e.done == 0 and saved < k - 1 and outputs.checkpoint_every != 0:  # still at step k - 1: keep it
                save_checkpoint(k - 1, f", step {k} failed to converge")
            advice = failure_advice(out, k, saved, e.done, outputs.checkpoint_every == 0)
        print(f"error: {e}{advice}", file=sys.stderr, flush=True)
        fields.close()
        code = 3 if isinstance(e, NonConvergence) else 4
        try:
            solver.close()
        finally:
            if comm.size > 1 and code == 4:  # a farm fault is one rank's: the others wait in a collective
                sys.stderr.flush()
                comm.Abort(code)
            sys.exit(code)
    console.end_steps()
    fields.close()
    timing = dict(wall_seconds=time.perf_counter() - t_start, setup_seconds=setup_seconds,
                  checkpoint_seconds=checkpoint_seconds, gauss_points=n_gp, steps=k - first,
                  **solver.timing, **{f"farm_{k}": v for k, v in solver.farm.timing.items()},
                  **{f"cpu_{k}_share": v for k, v in cpu_shares(cpu_start, cpu_counters()).items()})
    # summed over the ranks; the rest: the slowest rank's (the cpu_*_share: the largest of the ranks' machines')
    summed = ("farm_dem_seconds", "farm_stepping_seconds", "farm_restore_seconds", "farm_workers")
    timing = {k: comm.allreduce(v, op=MPI.SUM if k in summed else MPI.MAX) for k, v in timing.items()}
    work = np.array([r.get("dem_work", np.nan) for r in rows[1:]], dtype=float)
    timing.update(dem_work_mean=float(timing["dem_steps"] / timing["dem_steps_needed"])
                  if timing["dem_steps_needed"] else float("nan"),  # this run's DEM work per step, in evaluations
                  dem_work_max=float(np.nanmax(work)) if np.isfinite(work).any() else float("nan"))
    timing.update(acceptance(rows, opts))
    if comm.rank == 0:
        atomic_write_text(os.path.join(out, "timing.json"), json.dumps(timing, indent=1))
    if farm.backend != "elastic" and outputs.micro:
        micro_output(solver, specimen, out, acc_dev, k, micro_states)
    solver.close()
    render = None
    if comm.rank == 0 and outputs.micro and outputs.render:
        render = Background(pictures, out, detail)
    found = None
    try:
        if alongside is not None:
            found = alongside()
    finally:
        if render is not None:
            render.join()
    timing["wall_seconds"] = time.perf_counter() - t_start
    for line in summary(title, specimen, rows, timing, found, out, k - first):
        log(line)
    console.close()
    return rows


def summary(title, specimen, rows, timing, found, out, steps):
    """The run's closing lines: what it found (the scene's highlights, the deviation from pure DEM ``found``
    where the demo computed one), how its steps were accepted, its time and DEM work, the files written and how
    to open the fields."""
    lines = [f"{title}: {steps} load steps in {timing['wall_seconds']:.1f} s "
             f"(DEM work {timing['dem_work_mean']:.2f} evaluations per step)"]
    lines += [f"  {h}" for h in specimen.highlights(rows)]
    if found is not None:
        lines.append(f"  against pure DEM (the same RVE): {deviation_text(found)}")
    lines.append(f"  {acceptance_line(timing)}")
    names = ("response.csv", "fields.xdmf", "reference.csv", "response.png", "micro", "render", "checkpoints",
             "timing.json", "logs")
    written = [n for n in names if os.path.exists(os.path.join(out, n))]
    lines.append(f"  outputs in {out}: {', '.join(written)} (logs/run.log: every iteration)")
    if "fields.xdmf" in written:
        lines.append(f"  fields in ParaView: paraview {os.path.join(out, 'fields.xdmf')}  (XDMF reader; Warp By "
                     "Vector with displacement)")
    return lines


def deviation_text(found):
    """A demo's pure-DEM comparison as text: (q/p RMS, largest volumetric-strain difference) or a dict of
    ``*_rms`` and other measures (fractions)."""
    if isinstance(found, tuple) and len(found) == 2:
        return f"q/p RMS {100 * found[0]:.2f} %, largest volumetric-strain difference {100 * found[1]:.3f} %"
    if isinstance(found, dict):
        return ", ".join(f"{k.replace('_', ' ')} {100 * v:.2f} %" for k, v in found.items()
                         if isinstance(v, float) and k != "kind")
    return str(found)


def acceptance(rows, options):
    """How the run's load steps were accepted, from its response rows (all steps, those before a resume too):
    ``floor_steps`` (steps that stopped at their residual floor, :func:`coupling.newton.at_floor`), the largest
    accepted residual and the tolerance it is judged by, ``cut_steps``."""
    done = rows[1:]
    floors = [r for r in done if np.isfinite(r.get("floor", np.nan))]
    return dict(floor_steps=len(floors), residual_max=float(max((r["residual"] for r in done), default=0.0)),
                rtol=options.rtol, cut_steps=sum(1 for r in done if r.get("cuts", 0) > 0))


def acceptance_line(timing):
    """The run's last line's account of its acceptance (see :func:`acceptance`)."""
    return (f"{timing['floor_steps']} steps accepted at their residual floor, largest accepted residual "
            f"{timing['residual_max']:.2e} (rtol {timing['rtol']:g}), {timing['cut_steps']} steps cut")


class Background:
    """``fn(*args)`` in a thread; :meth:`join` waits for it and raises what it raised."""

    def __init__(self, fn, *args):
        import threading
        self._error = None

        def target():
            try:
                fn(*args)
            except BaseException as e:  # re-raised in the caller's thread by join()
                self._error = e
        self._thread = threading.Thread(target=target, daemon=True)
        self._thread.start()

    def join(self):
        self._thread.join()
        if self._error is not None:
            raise self._error


def gauss_point_rves(gps, files, rves, zones, specimen):
    """The RVE files of the Gauss points ``gps``: the one file ``files[0]`` for all where there is one packing and
    no region, else {gp: file}: the packings ``files`` (of ``rves``, spread by :mod:`coupling.rve_field`), and
    in each of the problem's regions (``specimen.regions()``: {name: original cell indices}) that region's
    packings ``zones[name]``."""
    if len(files) == 1 and not zones:
        return files[0]
    states = field_states(gps, files, rves.assignment_seed)
    regions = specimen.regions() if zones else {}
    missing = sorted(set(zones or ()) - set(regions))
    if missing:
        raise ValueError(f"RVEs.regions names {', '.join(missing)}: the problem has no such region "
                         f"(it has {', '.join(sorted(regions)) or 'none'})")
    for name in zones or ():
        cells = {int(c) for c in regions[name]}
        inside = [gp for gp in states if gp[0] in cells]
        if inside:
            states.update(field_states(inside, zones[name], rves.regions[name].assignment_seed))
    return states


def shows_bonds(micro, comm):
    """True if any Gauss point's RVE (on any rank) holds a cohesive bond in the initial micro state ``micro``: the
    run's fields and response then carry the intact bonds (intact_bonds) at every step."""
    return comm.allreduce(float(np.max(micro["bonds"], initial=0.0)), op=MPI.MAX) > 0


def mean_micro(solver, micro):
    """The response's columns of the micro state ``micro``: the Gauss-point means of MEAN_MICRO, and with bonded
    RVEs intact_bonds (bonds per RVE)."""
    out = {k: solver.gauss_mean(micro[k]) for k in MEAN_MICRO}
    if getattr(solver, "shows_bonds", False):
        out["intact_bonds"] = solver.gauss_mean(micro["bonds"])
    return out


def initial_micro(states, gps):
    """{key: (n,) array} of the initial micro state of the Gauss points ``gps`` (MICRO_KEYS), from the summaries
    that ``yade_rve prepare`` wrote beside their RVE files ``states`` ({gp: file}, or one file for all)."""
    from yade_rve.exchange import MICRO_KEYS
    from coupling.rve_files import rve_summary
    keys = [(int(c), int(k)) for c, k in gps]
    files = [states] * len(keys) if isinstance(states, str) else [states[gp] for gp in keys]
    summaries = {f: rve_summary(f) for f in set(files)}
    return {k: np.array([float(summaries[f].get(k, 0.0)) for f in files]) for k in MICRO_KEYS}


def micro_states(out, k):
    """Folder of the RVE states of step k kept for the micro output (work files, removed at the end)."""
    return os.path.join(out, "work", "micro_states", f"step_{k:05d}")


def pictures(out, log):
    """Render the last step with ParaView (coupling.io.render) if it can run here; else say how."""
    from coupling.io import render
    t0 = time.perf_counter()
    pngs, why = render.render(out)
    if why:
        from coupling.progress import current
        current().info(f"  no pictures rendered ({why}); install paraview and xvfb, then: "
            f"scripts/py -m coupling.io.render {out}")
    else:
        from coupling.progress import current
        current().info(f"  rendered {len(pngs)} pictures into {os.path.join(out, 'render')} "
                       f"in {time.perf_counter() - t0:.1f} s")
