"""The demos' command-line options and their validation (exit 2 naming the bad option, before any run)."""
import json
import os
import sys
from dataclasses import dataclass

from mpi4py import MPI

from yade_rve.exchange import TAIL, TRIALS

from coupling.farms import BACKENDS
from coupling.newton import NewtonOptions, continue_after


# the options a resumed run may change (given on the --resume command line): the Newton loop's tolerances and the
# checkpoint cadence, which change how the steps are solved and saved, not the problem
TOLERANCES = ("rtol", "utol", "floor_factor", "branch_distance", "extrapolation", "carry_relaxation", "max_iter",
              "max_cuts", "secant_tangent")
RETUNABLE = TOLERANCES + ("checkpoint_every", "checkpoint_minutes", "keep_checkpoints")

# Load steps and DEM rates beyond these are refused as likely typos, unless ALLOW_LARGE_STEPS is given: the method is
# measured with load steps well below the limit and DEM rates inside the range (why these bounds:
# benchmarks/README.md, "Where methods fail" and "What each knob costs and buys"); every demo's defaults pass.
STEP_LIMIT = 0.05  # nominal strain per load step: --strain-per-step, or a displacement per step over its length
DEM_RATE_RANGE = (1e-6, 1e-4)  # strain per DEM step
ALLOW_LARGE_STEPS = "--allow-large-steps"
STEP_LIMIT_WHY = ("the method is measured with steps of 0.1 to 1 % (1 % steps into softening took 25 RVE "
                  "evaluations per step: benchmarks/README.md), so this is most likely a typo")


def pct(x):
    """A fraction as a percentage: 0.05 -> "5 %"."""
    return f"{100 * x:.3g} %"


@dataclass(frozen=True)
class Increment:
    """A load step as a demo's options give it, for the step limit: ``option`` the option(s) that set it
    ("--settlement-per-step", "--inflation/--steps"), ``strain`` its nominal strain, ``given`` the step in the
    options' own terms ("0.004 m per load step"), ``measure`` what makes it a strain ("of the footing's
    half-width, 0.05 m"), ``limit`` the limit in the options' own terms ("0.0025 m per load step")."""
    option: str
    strain: float
    given: str
    measure: str = ""
    limit: str = ""


def displacement_increment(option, per_step, length, measure, given=None, limit=None):
    """The load step of a prescribed displacement ``per_step`` (m per load step) as a strain: over ``length`` (m),
    the size of the specimen it strains (``measure``: "the footing's half-width")."""
    return Increment(option, per_step / length, given or f"{per_step:g} m per load step",
                     f"of {measure}, {length:g} m", limit or f"{STEP_LIMIT * length:g} m per load step")


def displacement_limit_help(length, measure):
    """The help's words (escaped for argparse) for a displacement per step's limit: "at most 0.0025 m per load
    step (5 % of the footing's half-width, 0.05 m) unless --allow-large-steps"."""
    return (f"at most {STEP_LIMIT * length:g} m per load step ({pct(STEP_LIMIT)} of {measure}, {length:g} m) "
            f"unless {ALLOW_LARGE_STEPS}").replace("%", "%%")


def flags(names):
    """The command-line spelling of the option destinations ``names``: "--rtol, --floor-factor"."""
    return ", ".join("--" + n.replace("_", "-") for n in names)


def given_options(argv):
    """The destinations (``rtol``, ``max_cuts``...) of the long options on the command line ``argv``."""
    return {a[2:].split("=", 1)[0].replace("-", "_") for a in argv if a.startswith("--")}


BONDED_RTOL = 1e-2  # the --rtol default with bonded RVEs (below it the breakage step measured had no root)


def bonded(material):
    """True if the material parameters ``material`` (dict or None) bond the particles (a cohesion above 0)."""
    return bool(material) and max(material.get("normal_cohesion", 0.0), material.get("shear_cohesion", 0.0)) > 0


def add_common_options(ap, steps, strain, mesh, particles, rtol=1e-3, dim=2):
    """Options shared by the demos; defaults are each demo's quick run (``dim``: its dimension, 2 or 3;
    ``mesh``: its element counts, one per direction).

    Options must be spelled in full: argparse's abbreviations (``--rt`` for ``--rtol``) would pass the checks
    that read the command line itself (``--paper``'s defaults, the options a ``--resume`` retunes)."""
    ap.allow_abbrev = False
    advanced = ap.add_argument_group(
        "advanced options", "research knobs: how the RVEs are evaluated and the Newton loop iterates (the defaults "
        "are the measured ones, benchmarks/README.md), checkpoint cadence, the step-size guard")
    ap.set_defaults(dim=dim)
    ap.add_argument("--out", default="out", help="output folder")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    ap.add_argument("--mesh", nargs="+", type=int, default=mesh, metavar="N",
                    help="elements in each direction (NX NY in 2D, NX NY NZ in 3D)")
    ap.add_argument("--particles", type=int, default=particles, help="particles per RVE (discs in 2D, spheres in 3D)")
    ap.add_argument("--seed", type=int, default=1, help="packing seed")
    ap.add_argument("--rve-field", type=int, default=1, metavar="N",
                    help="N packings (seeds --seed ... --seed + N - 1) spread at random over the Gauss points")
    advanced.add_argument("--rve-field-seed", type=int, default=1, help="seed of the packings' assignment to Gauss points")
    ap.add_argument("--rve", default=None, help="a prepared RVE (.xml.bz2) for every Gauss point, instead of "
                                                "preparing one from --particles/--pressure/--seed")
    ap.add_argument("--material", default=None, metavar="FILE.json",
                    help="the prepared RVEs' material parameters and contact law (JSON; the names and defaults: "
                         "python -m yade_rve parameters)")
    ap.add_argument("--pressure", type=float, default=1e5, help="confining pressure, Pa")
    ap.add_argument("--steps", type=int, default=steps, help="load steps")
    if strain is not None:  # (the cavity demo's increments come from --inflation / --steps instead)
        ap.add_argument("--strain-per-step", type=float, default=strain,
                        help=f"strain per load step (axial; shear in simple shear), at most {STEP_LIMIT:g} unless "
                             f"{ALLOW_LARGE_STEPS}")
    ap.add_argument("--dem-strain-rate", type=float, default=1e-5,
                    help=f"largest strain per DEM step, {DEM_RATE_RANGE[0]:g} to {DEM_RATE_RANGE[1]:g} unless "
                         f"{ALLOW_LARGE_STEPS}")
    advanced.add_argument("--relax", type=float, default=None, help="relax RVEs to this unbalanced force ratio")
    advanced.add_argument("--tangent", default="eq5", choices=["eq5", "perturbation"],
                    help="RVE tangent: homogenised Eq. 5 stiffness, or finite differences (persistent backend)")
    ap.add_argument("--backend", default="persistent", help=f"RVE farm: {', '.join(BACKENDS)}")
    ap.add_argument("--workers", type=int, default=None, help="YADE processes per MPI rank (default: cores/ranks)")
    advanced.add_argument("--trials", default="fork", choices=TRIALS,
                    help="persistent backend: each evaluation in a fork of the worker holding the converged "
                         "RVEs (default; about 2.6 x the workers' memory while it runs), restoring "
                         "scene-string copies (about 11 ms more per RVE and evaluation, no copies), or compact: "
                         "every RVE only compressed scene strings, restored and saved at every evaluation (the "
                         "least memory, for runs larger than the machine's memory; the slowest)")
    ap.add_argument("--rtol", type=float, default=rtol,
                    help=f"relative residual tolerance (with bonded RVEs, --material with a cohesion: at least "
                         f"{BONDED_RTOL:g} unless given)")
    ap.add_argument("--utol", type=float, default=3e-2,
                    help="tolerance of the last displacement correction, relative to the load step's increment")
    advanced.add_argument("--continuation", default=None,
                    help="Newton iterations after a step's first RVE evaluation: run the last quarter of that "
                         "evaluation's DEM path again towards the corrected increment (on, the default: a third "
                         "to a half of the DEM work, as accurate, measured), or restart the RVEs from their "
                         "converged states (off; the default with --relax or --tangent perturbation); N (a count): "
                         "restart for the step's first N evaluations, then continue")
    advanced.add_argument("--tail", type=float, default=TAIL,
                    help="the part of an evaluation's DEM steps that a continued evaluation runs again (0 to 1; "
                         "1: the whole step again, like a restart)")
    advanced.add_argument("--branch-distance", type=float, default=NewtonOptions.branch_distance,
                    help="a continued evaluation restarts the RVEs instead when the increment has moved by more "
                         "than this (relative to it) from the one its branch point lies on")
    advanced.add_argument("--extrapolation", type=float, default=NewtonOptions.extrapolation,
                    help="the predictor adds this share of the change between the last two steps' increments to "
                         "the last one (0: the last one alone; where the two steps were driven alike)")
    advanced.add_argument("--carry-relaxation", type=float, default=NewtonOptions.carry_relaxation,
                    help="relax the first correction of a steadily driven step by the first Aitken factor of the "
                         "step before, clipped to [1, this] (0: off)")
    advanced.add_argument("--secant-tangent", type=float, default=NewtonOptions.secant_floor, metavar="FLOOR",
                    help="scale each Gauss point's tangent by how much softer its RVE's last answer was than the "
                         "tangent predicted, clipped to [FLOOR, 1] (0: off; for bonded RVEs, whose tangent is "
                         "too stiff where bonds break)")
    advanced.add_argument("--floor-factor", type=float, default=NewtonOptions.floor_factor,
                    help="accept a step whose residual stalled (its RVEs' noise floor: < 20 %% reduction by an "
                         "iteration, correction below --utol) if it is below this x --rtol (0: never)")
    advanced.add_argument("--max-iter", type=int, default=15, help="RVE evaluations per step before a cut")
    advanced.add_argument("--max-cuts", type=int, default=4, help="step halvings before the run stops (0: no cutting)")
    lo, hi = DEM_RATE_RANGE
    advanced.add_argument(ALLOW_LARGE_STEPS, action="store_true",
                    help=(f"accept load steps above {pct(STEP_LIMIT)} strain (--strain-per-step, or a displacement "
                          "per step over the length it strains: the footing's half-width, the wall's height, the "
                          "cavity's radius, the specimen's height) and a --dem-strain-rate outside "
                          f"{lo:g} to {hi:g}.  Without it they are refused as likely typos: the method is "
                          "measured with steps of 0.1 to 1 % (benchmarks/README.md; 1 % steps into softening took "
                          f"25 RVE evaluations per step), a {pct(STEP_LIMIT)} step is the quick biaxial test's "
                          "whole loading at once, and an RVE evaluation runs the step's strain / --dem-strain-rate "
                          f"DEM steps; {hi:g} is the fastest DEM rate measured (already 3 % off the pure-DEM "
                          f"reference), {lo:g} a third of the finest (3e-6, no closer than 1e-5)").replace("%", "%%"))
    advanced.add_argument("--acceleration", default="aitken", choices=["aitken", "none"],
                    help="relaxation of the Newton corrections (Aitken / Irons-Tuck) or plain corrections")
    advanced.add_argument("--no-predictor", dest="predictor", action="store_false",
                    help="start each step from zero instead of the previous step's increment")
    ap.add_argument("--checkpoint-every", type=int, default=None,
                    help="checkpoint every K steps and at the last (0: none), and the last converged step "
                         "before a step is first cut; default: by wall time, see --checkpoint-minutes")
    advanced.add_argument("--checkpoint-minutes", type=float, default=10.0,
                    help="default policy: a checkpoint once this many minutes, and at least 20 x the last "
                         "checkpoint's cost, have passed since the last one (at most 5 %% of the run); before "
                         "a step is first cut, the last converged step if 20 x that cost has passed")
    advanced.add_argument("--keep-checkpoints", type=int, default=3, help="complete checkpoints kept")
    ap.add_argument("--resume", nargs="?", const=True, default=None, metavar="DIR",
                    help="continue the run in DIR (default: --out) from its last complete checkpoint, with its "
                         f"own options but for the tolerances and checkpoint options given with it "
                         f"({flags(RETUNABLE)})")
    ap.add_argument("--verbose", action="store_true",
                    help="show every Newton iteration and checkpoint on the terminal (always in OUT/logs/run.log)")
    ap.add_argument("--no-micro", dest="micro", action="store_false", help="skip the micro output (VTK, roses)")
    ap.add_argument("--no-render", dest="render", action="store_false",
                    help="skip the ParaView pictures of the last step (made with the micro output)")
    ap.add_argument("--no-reference", action="store_true", help="skip the pure-DEM reference run")
    return ap


def option_value(value):
    """A value as typed on the command line: 1e-3 -> "0.001", 3e-5 -> "3e-05", [8, 16] -> "8 16"."""
    if isinstance(value, (list, tuple)):
        return " ".join(option_value(v) for v in value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def paper_settings(paper, quick):
    """``--paper``'s defaults as options, each with the quick default it replaces where that differs:
    "--mesh 8 16 (quick: 2 4), --particles 400 (quick: 100), --dem-strain-rate 3e-05"."""
    words = []
    for dest, value in paper.items():
        word = f"--{dest.replace('_', '-')} {option_value(value)}"
        if quick.get(dest) is not None and option_value(quick[dest]) != option_value(value):
            word += f" (quick: {option_value(quick[dest])})"
        words.append(word)
    return ", ".join(words)


PAPER_TOLERANCES = ("rtol", "utol", "floor_factor", "max_iter", "max_cuts")  # named in every --paper help


def add_paper_option(ap, paper, argv, what, quick=None):
    """Add ``--paper`` to the demo's parser ``ap`` (after its other options and quick defaults): the defaults
    ``paper`` ({destination: value}, the one table of what ``--paper`` changes), applied when ``--paper`` is
    on the command line ``argv``; options given explicitly still win.  Its help (``what``: the scale in words)
    lists every value of the table with the quick default it replaces (``quick``: {destination: the value to
    show} where the parser's default is not it, e.g. None for "computed")."""
    shown = {dest: ap.get_default(dest) for dest in paper}
    shown.update(quick or {})
    tolerances = ", ".join(f"--{dest.replace('_', '-')} {option_value(paper.get(dest, ap.get_default(dest)))}"
                           for dest in PAPER_TOLERANCES)
    text = (f"{what}; sets the defaults {paper_settings(paper, shown)} (options given explicitly still win; "
            f"the others keep their quick defaults); its Newton tolerances: {tolerances}")
    ap.add_argument("--paper", action="store_true", help=text.replace("%", "%%"))
    if "--paper" in argv:
        ap.set_defaults(**paper)
    return ap


def run_objects(args):
    """The public API's objects (coupling.api) that the demo options ``args`` (validated) describe: {rves, farm,
    newton, outputs}."""
    from coupling.api import Farm, Outputs, RVEs
    rves = RVEs(particles=args.particles, pressure=getattr(args, "rve_pressure", None) or args.pressure,
                seed=args.seed, loose=getattr(args, "loose", False), packings=getattr(args, "rve_field", 1),
                assignment_seed=getattr(args, "rve_field_seed", 1), file=args.rve,
                material=getattr(args, "material_parameters", None))
    farm = Farm(backend=args.backend, workers=args.workers, dem_strain_rate=args.dem_strain_rate, relax=args.relax,
                tangent=args.tangent, trials=args.trials, tail=args.tail)
    newton = NewtonOptions(rtol=args.rtol, utol=args.utol, max_iter=args.max_iter, predictor=args.predictor,
                           max_cuts=args.max_cuts, acceleration=args.acceleration,
                           floor_factor=getattr(args, "floor_factor", NewtonOptions.floor_factor),
                           branch_distance=getattr(args, "branch_distance", NewtonOptions.branch_distance),
                           extrapolation=getattr(args, "extrapolation", NewtonOptions.extrapolation),
                           carry_relaxation=getattr(args, "carry_relaxation", NewtonOptions.carry_relaxation),
                           secant_floor=getattr(args, "secant_tangent", NewtonOptions.secant_floor),
                           continuation=getattr(args, "continuation", "off"))
    outputs = Outputs(folder=args.out, overwrite=args.overwrite, micro=args.micro, render=getattr(args, "render", True),
                      checkpoint_every=args.checkpoint_every, checkpoint_minutes=args.checkpoint_minutes,
                      keep_checkpoints=args.keep_checkpoints, verbose=getattr(args, "verbose", False))
    return dict(rves=rves, farm=farm, newton=newton, outputs=outputs)


def bad_option(name, msg):
    """Exit 2 with ``error: NAME: MSG`` (printed once), before any computation (call it on every rank)."""
    if MPI.COMM_WORLD.rank == 0:
        print(f"error: {name}: {msg}", file=sys.stderr)
    sys.exit(2)


def validate(args, increments=None):
    """Check every option before any computation; exit 2 with a message naming the bad one.

    ``increments``: a demo's load steps other than ``--strain-per-step`` (a displacement per step), a function
    of the parsed options returning :class:`Increment` s, for the step limit (called once the options it
    reads are checked, before any YADE process starts: ``--rve``'s summary comes after it).

    Decided on rank 0 and broadcast: the checks read the file system (``--out``, ``--rve``, ``--resume``),
    and a rank checking ``--out`` after rank 0 has started to fill it would stop alone (and hang the job
    in PETSc's collective clean-up at exit).  Every rank gets rank 0's verdict and completed options.
    """
    comm = MPI.COMM_WORLD
    verdict = None
    if comm.rank == 0:
        try:
            _check(args, increments)
            verdict = (0, vars(args))
        except SystemExit as stop:
            verdict = (stop.code, None)
    code, values = comm.bcast(verdict, root=0)
    if code:
        sys.exit(code)
    vars(args).update(values)
    abort_job_on_uncaught_exception()


def abort_job_on_uncaught_exception():
    """In a run of several MPI ranks, make an exception that escapes on one rank abort the whole job.

    Without this the failing rank waits at exit in PETSc's collective garbage clean-up while the others
    wait for it in the next collective: the job hangs instead of failing.
    """
    comm = MPI.COMM_WORLD
    if comm.size == 1 or getattr(sys.excepthook, "aborts_job", False):
        return
    default = sys.excepthook

    def hook(kind, value, tb):
        default(kind, value, tb)
        sys.stderr.flush()
        sys.stdout.flush()
        comm.Abort(1)
    hook.aborts_job = True
    sys.excepthook = hook


def check_steps(args, increments=()):
    """Refuse (exit 2 naming the option) a load step above STEP_LIMIT strain (``--strain-per-step`` and the
    demo's ``increments``) or a ``--dem-strain-rate`` outside DEM_RATE_RANGE, unless ``--allow-large-steps``.

    Not on a resume: the run continues with its own steps (restored from its config.json), accepted when it
    started."""
    if getattr(args, "allow_large_steps", False) or getattr(args, "resume", None):
        return
    bad = bad_option
    rate = args.dem_strain_rate
    steps = list(increments)
    if getattr(args, "strain_per_step", None) is not None:
        steps.insert(0, Increment("--strain-per-step", args.strain_per_step, f"{args.strain_per_step:g} per load step",
                                  "", f"{STEP_LIMIT:g}"))
    for inc in steps:
        if inc.strain > STEP_LIMIT:  # (a negative one is refused by its own check: must be positive)
            measure = f" ({inc.measure})" if inc.measure else ""
            bad(inc.option, f"{inc.given} is {pct(inc.strain)} strain{measure}, more than the limit of "
                            f"{pct(STEP_LIMIT)} per load step ({inc.limit}): about {inc.strain / rate:,.0f} "
                            f"DEM steps per RVE evaluation at --dem-strain-rate {rate:g}, in one straight strain "
                            f"path; {STEP_LIMIT_WHY}; {ALLOW_LARGE_STEPS} runs it anyway")
    lo, hi = DEM_RATE_RANGE
    if rate > hi:
        bad("--dem-strain-rate", f"{rate:g} strain per DEM step is more than the limit of {hi:g}, the fastest rate "
                                 f"measured and already too fast (3 % q/p off the pure-DEM reference, against 1.2 % "
                                 f"at 3e-5: benchmarks/README.md), so this is most likely a typo; "
                                 f"{ALLOW_LARGE_STEPS} runs it anyway")
    if rate < lo:
        bad("--dem-strain-rate", f"{rate:g} strain per DEM step is less than the limit of {lo:g}: each RVE "
                                 f"evaluation would run {0.01 / rate:,.0f} DEM steps per 1 % of strain (333 at "
                                 f"3e-5), and the finest rate measured, 3e-6, is no closer to the pure-DEM "
                                 f"reference than 1e-5 (benchmarks/README.md), so this is most likely a typo; "
                                 f"{ALLOW_LARGE_STEPS} runs it anyway")


def _check(args, increments=None):
    """The checks of :func:`validate`, on one rank; may complete ``args`` (absolute paths, resumed options)."""
    bad = bad_option
    if args.dim not in (2, 3):
        bad("--dim", f"must be 2 or 3, got {args.dim}")
    if len(args.mesh) != args.dim:
        bad("--mesh", f"a {args.dim}D problem needs {args.dim} element counts, got {len(args.mesh)}: {args.mesh}")
    if min(args.mesh) < 1:
        bad("--mesh", f"needs at least one element in each direction, got {args.mesh}")
    if args.particles < 10:
        bad("--particles", f"at least 10 discs per RVE, got {args.particles}")
    for name in ("pressure", "strain_per_step", "dem_strain_rate", "rtol", "utol"):
        if not getattr(args, name, 1.0) > 0:
            bad("--" + name.replace("_", "-"), f"must be positive, got {getattr(args, name)}")
    special = args.relax is not None or getattr(args, "tangent", "eq5") != "eq5"
    if hasattr(args, "continuation") and args.continuation is None:
        args.continuation = "off" if special else "on"
    try:
        continuing = continue_after(getattr(args, "continuation", "off")) is not None
    except ValueError as e:
        bad("--continuation", str(e))
    if not 0 < getattr(args, "tail", TAIL) <= 1:
        bad("--tail", f"must be in (0, 1], got {args.tail}")
    if not getattr(args, "branch_distance", NewtonOptions.branch_distance) > 0:
        bad("--branch-distance", f"must be positive, got {args.branch_distance}")
    if not 0 <= getattr(args, "extrapolation", 0.0) <= 1:
        bad("--extrapolation", f"must be in [0, 1], got {args.extrapolation}")
    carry = getattr(args, "carry_relaxation", 0.0)
    if not (carry == 0 or 1 <= carry <= 5):
        bad("--carry-relaxation", f"must be 0 (off) or in [1, 5] (Aitken's own clip), got {carry}")
    if continuing and special:
        bad("--continuation", "continued evaluations need --tangent eq5 and no --relax")
    if not 0 <= getattr(args, "secant_tangent", 0.0) < 1:
        bad("--secant-tangent", f"must be 0 (off) or in (0, 1), got {args.secant_tangent}")
    if getattr(args, "floor_factor", 0.0) < 0:
        bad("--floor-factor", f"must be 0 (off) or positive, got {args.floor_factor}")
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
    check_steps(args, increments(args) if increments else ())  # before --rve's summary (a YADE process)
    if args.rve is not None:
        from yade_rve.file_io import rve_file_problem
        problem = rve_file_problem(args.rve)
        if problem:
            bad("--rve", f"{args.rve}: {problem}")
        from coupling.rve_files import rve_summary
        try:  # a scene made elsewhere gets its summary computed (yade_rve summary, about a second)
            rve_dim = rve_summary(args.rve).get("dim", 2)
        except RuntimeError as e:
            bad("--rve", f"{args.rve}: YADE could not read it ({str(e).splitlines()[-1]})")
        if rve_dim != args.dim:
            bad("--rve", f"{args.rve} is a {rve_dim}D RVE ({'discs' if rve_dim == 2 else 'spheres'}); this problem "
                         f"is {args.dim}D")
        args.rve = os.path.abspath(args.rve)
    if args.material is not None:
        if args.rve is not None:
            bad("--material", "describes the RVEs to prepare; it cannot be combined with --rve (a prepared RVE)")
        from yade_rve.materials import read
        try:
            args.material_parameters = read(args.material)
        except ValueError as e:
            bad("--material", str(e).split(": ", 1)[1])
        args.material = os.path.abspath(args.material)
        if bonded(args.material_parameters) and "rtol" not in given_options(sys.argv[1:]) and not args.resume:
            args.rtol = max(args.rtol, BONDED_RTOL)
    if args.rve_field < 1:
        bad("--rve-field", f"needs at least 1 packing, got {args.rve_field}")
    if args.rve_field > 1 and args.rve is not None:
        bad("--rve-field", "prepares its own packings; it cannot be combined with --rve")
    if args.max_cuts < 0:
        bad("--max-cuts", f"must be at least 0, got {args.max_cuts}")
    if args.max_iter < 1:
        bad("--max-iter", f"must be at least 1, got {args.max_iter}")
    if (args.checkpoint_every is not None and args.checkpoint_every < 0) or args.keep_checkpoints < 1:
        bad("--checkpoint-every/--keep-checkpoints", "must be >= 0 and >= 1")
    if not args.checkpoint_minutes > 0:
        bad("--checkpoint-minutes", f"must be positive, got {args.checkpoint_minutes}")
    if isinstance(args.resume, str):
        args.out = args.resume
    out = os.path.abspath(args.out)
    if args.resume:
        from coupling.io import checkpoint
        if not checkpoint.completed(out):
            bad("--resume", f"{out} holds no complete checkpoint")
        saved = json.load(open(os.path.join(out, "config.json")))["options"]
        given, args.retuned = given_options(sys.argv[1:]), {}
        for key, value in saved.items():  # the run continues with its own settings, but for RETUNABLE ones given
            if key in ("out", "overwrite", "resume", "workers", "retuned"):
                continue
            if key in RETUNABLE and key in given:
                if getattr(args, key) != value:
                    args.retuned[key] = [value, getattr(args, key)]
                continue
            setattr(args, key, value)
        ranks = json.load(open(os.path.join(checkpoint.completed(out)[-1][1], "run.json")))["ranks"]
        if ranks != MPI.COMM_WORLD.size:
            bad("--resume", f"the checkpoint was written by {ranks} MPI rank(s), not {MPI.COMM_WORLD.size}")
    elif os.path.exists(out) and not os.path.isdir(out):
        bad("--out", f"{out} exists and is not a folder")
    elif os.path.isdir(out) and os.listdir(out) and not args.overwrite:
        bad("--out", f"{out} exists and is not empty; use --overwrite to replace it (or --resume)")
    parent = os.path.dirname(out)
    if os.path.isdir(out):  # (a Docker volume's own folder may be writable where its parent is not)
        if not os.access(out, os.W_OK | os.X_OK):
            bad("--out", f"folder {out} is not writable")
    elif not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        bad("--out", f"folder {parent} is missing or not writable")
    if args.workers is None:
        args.workers = max(1, (os.cpu_count() or 1) // MPI.COMM_WORLD.size)
