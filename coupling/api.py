"""The public API: what a multiscale run needs, as plain objects, and the one call that runs it.

A script builds a *problem* (a :class:`coupling.specimen.Specimen`: mesh, named boundaries, Dirichlet increments,
pressures, platens, the load control of each step, the response columns) and calls :func:`solve` with

* :class:`RVEs`: the packings at the Gauss points (prepared once into the cache, or a file of the user's own);
* :class:`Farm`: how the RVEs are evaluated (the persistent YADE workers by default, ``yade-batch`` jobs);
* :class:`coupling.newton.NewtonOptions`: the Newton loop's tolerances;
* :class:`Outputs`: the output folder, checkpoints, micro output, pictures, how much the terminal shows;
* observers (:class:`Observer`): called after each load step and each RVE evaluation.

``solve`` writes the outputs (response.csv, fields.xdmf, checkpoints, micro output, timing.json, logs/run.log),
resumes from the folder's last checkpoint with ``resume=True``, shows its progress, and returns the response
rows (one dict per converged step, the initial state first).  The demos' command line
(:mod:`coupling.options`) only builds these objects.  Units SI, tension positive.
"""
from dataclasses import dataclass

from yade_rve.exchange import TAIL


@dataclass
class RVEs:
    """The RVEs at the Gauss points: ``packings`` dense (or ``loose``) packings of ``particles`` discs (spheres in
    3D) prepared at the isotropic ``pressure`` (Pa, compression positive) with seeds ``seed``, ``seed`` + 1, ...,
    spread at random over the Gauss points (``assignment_seed``); or the prepared YADE scene ``file`` (.xml.bz2)
    at every Gauss point.  ``material``: yade_rve.materials parameters (None: Guo & Zhao's).  ``regions``:
    {region name: RVEs} for the Gauss points of the problem's named regions (Specimen.regions, e.g. a mesh's
    physical group of cells), the others get these."""
    particles: int = 100
    pressure: float = 1.0e5
    seed: int = 1
    loose: bool = False
    packings: int = 1
    assignment_seed: int = 1
    file: str = None
    material: dict = None
    regions: dict = None  # {region name (the problem's regions()): RVEs of its Gauss points}

    def prepared(self, dim):
        """The RVE files (prepared into the cache where needed), one per packing; ``dim`` 2 or 3."""
        from coupling.rve_files import prepared_rve
        return [self.file if self.file and i == 0 else
                prepared_rve(self.particles, self.pressure, self.seed + i, loose=self.loose, dim=dim,
                             material=self.material)
                for i in range(self.packings)]


@dataclass
class Farm:
    """How the RVEs are evaluated: ``backend`` (persistent, batch, elastic: see coupling.farms), ``workers`` YADE
    processes per MPI rank (None: the cores over the ranks), the largest strain per DEM step
    ``dem_strain_rate``, ``relax`` (an unbalanced force ratio to relax each RVE to, None: none), ``tangent``
    (eq5 or perturbation), ``trials`` (fork or restore), ``tail`` (the share of an evaluation's DEM path a
    continued one runs again; None: never continued)."""
    backend: str = "persistent"
    workers: int = None
    dem_strain_rate: float = 1e-5
    relax: float = None
    tangent: str = "eq5"
    trials: str = "fork"
    tail: float = TAIL

    def workers_per_rank(self, ranks):
        """The YADE processes each of ``ranks`` MPI ranks runs."""
        import os
        return self.workers if self.workers else max(1, (os.cpu_count() or 1) // ranks)


@dataclass
class Outputs:
    """Where and what a run writes: ``folder`` (``overwrite``: empty it first), the micro output and its ParaView
    pictures, checkpoints (every ``checkpoint_every`` steps, 0: none, None: by wall time,
    ``checkpoint_minutes``; the newest ``keep_checkpoints`` kept), ``verbose``: every Newton iteration on the
    terminal too (always in logs/run.log)."""
    folder: str = "out"
    overwrite: bool = False
    micro: bool = True
    render: bool = True
    checkpoint_every: int = None
    checkpoint_minutes: float = 10.0
    keep_checkpoints: int = 3
    verbose: bool = False


class Observer:
    """Watches a run (pass instances to :func:`solve`): override what you need; nothing a method does changes
    the run unless it changes the objects it is given."""

    def step(self, row, report, solver):
        """After each converged load step: its response ``row`` (dict), the Newton loop's ``report``
        (coupling.newton.StepReport) and the solver (coupling.solver.MultiscaleSolver)."""

    def evaluation(self, solver, increments, stress, tangent, info, continued):
        """After each evaluation of the RVEs: the Gauss points' displacement-gradient ``increments`` (n, d, d),
        the answers (Voigt ``stress`` (n, k), Pa; ``tangent`` (n, k, k)), the farm's ``info`` and whether
        the evaluation was ``continued`` (coupling.solver.MultiscaleSolver.evaluate)."""


def solve(problem, steps, rves=None, farm=None, newton=None, outputs=None, title="multiscale run", resume=False,
          observers=(), alongside=None, options=None, retuned=None):
    """Run the multiscale ``problem`` (a Specimen) for ``steps`` load steps (or until it says it has finished) with
    ``rves``, ``farm``, ``newton`` (NewtonOptions) and ``outputs`` (defaults where None); ``resume``: continue
    from the output folder's last complete checkpoint.  ``alongside``: a callable run once the outputs are
    written (a pure-DEM comparison; what it returns goes into the summary); ``options``: the record of the
    choices for config.json (the command line's; default: these objects'); ``retuned``: {option: (old, new)}
    a resume changed.  Returns the response rows."""
    from dataclasses import asdict
    from coupling.newton import NewtonOptions
    from coupling.run import run_problem
    rves, farm = rves or RVEs(), farm or Farm()
    newton, outputs = newton or NewtonOptions(), outputs or Outputs()
    if options is None:
        options = dict(steps=steps, rves=asdict(rves), farm=asdict(farm), newton=asdict(newton),
                       outputs=asdict(outputs))
    return run_problem(problem, steps, rves, farm, newton, outputs, title, resume, list(observers), alongside,
                       options, retuned or {})
