"""The multiscale mechanics problem: the paper's procedure II (a) to (f) on dolfinx 0.5.2.

Unknown per load step: the displacement increment ``du`` from the last converged configuration (updated
Lagrangian: the mesh is the last converged configuration during a step and is moved by the converged
increment at its end).  Every iteration sends each RVE the whole step's gradient increment dH = d(du)/dX:
the step's first evaluation runs it from the converged state, later ones (continued, the default) re-run
the last part of that evaluation's DEM path towards it (yade_rve.rve.RVE.apply); the RVEs' Cauchy stress
enters the residual as the step's first Piola stress, and pressures act on the current surface
(:mod:`coupling.forms`), so that the residual is the current configuration's equilibrium.  An iterate with
a non-finite or too large gradient (max|dH| > MAX_INCREMENT) fails the iteration, like a non-converging
one.  At convergence the trials are committed.  The iterations and step cuts are
:class:`coupling.newton.NewtonLoop`'s; this module is the system it drives.  Units SI, forces per unit
thickness (N/m), tension positive.
"""
import numpy as np
from dolfinx import fem
from mpi4py import MPI

from yade_rve.exchange import dem_steps_each

from coupling import voigt
from coupling.conditions import Boundaries, DirichletIncrements
from coupling.current_configuration import Configuration, Measures
from coupling.forms import LinearizedProblem, mechanics_forms
from coupling.newton import NewtonLoop, NewtonOptions
from coupling.quadrature import QuadratureMap


def _drive_scale(drive, prev):
    """The factor that scales the prescribed increments ``prev`` onto ``drive`` (least squares; 0 if none)."""
    return float(drive @ prev / (prev @ prev)) if prev is not None and prev @ prev > 0 else 0.0


def _parallel(drive, prev):
    """True if the prescribed increments ``drive`` and ``prev`` are parallel (either sense)."""
    return abs(float(drive @ prev)) >= (1 - 1e-9) * float(np.linalg.norm(drive) * np.linalg.norm(prev)) > 0


MAX_INCREMENT = 0.5  # largest |dH| component of an iterate that is sent to the RVEs (else the iteration failed)


class MultiscaleSolver(Measures):
    """Quadrature-space multiscale problem on ``msh`` with boundaries ``boundaries`` {name: marker(x)}.

    ``farm_factory(gps)`` makes the farm that evaluates the owned Gauss points (see :mod:`coupling.farms`);
    ``bcs``: Dirichlet conditions, ``loads``: Pressure conditions, ``platens``: Platen conditions;
    ``element`` is ("CG", 1), ("CG", 2) or ("S", 2); ``qdegree`` the quadrature degree.
    """

    def __init__(self, msh, boundaries, farm_factory, bcs, loads=(), element=("CG", 1), qdegree=2,
                 options=None, log=print, platens=(), modulus=None):
        self.msh, self.comm = msh, msh.comm
        self.options = options or NewtonOptions()
        self.log = log if self.comm.rank == 0 else (lambda *a, **k: None)
        self.V = fem.VectorFunctionSpace(msh, element)
        self.q = QuadratureMap(self.V, qdegree)
        self.farm = farm_factory(self.q.gps)
        self.boundaries = Boundaries(msh, boundaries)
        self.configuration = Configuration(self.V, self.boundaries)
        self.du, self.u = fem.Function(self.V, name="increment"), fem.Function(self.V, name="displacement")
        self.ddu = fem.Function(self.V)
        self.dirichlet = DirichletIncrements(self.V, self.boundaries, bcs)
        # initial stress and tangent: the converged (prepared or resumed) RVEs as they are; the modulus (Pa, mean
        # of D11 and D22: the tangent floor's and the platens' scale) the initial RVEs' unless given (a resumed
        # run's, saved in its checkpoint, so that it solves as the run it continues)
        stress, tangent = self.farm.converged()
        if modulus is None:
            local = voigt.mean_normal_stiffness(tangent)
            modulus = self.comm.allreduce(local * len(tangent), op=MPI.SUM) / max(
                self.comm.allreduce(len(tangent), op=MPI.SUM), 1)
        self.modulus = float(modulus)
        self.forms = mechanics_forms(self.q, self.du, self.boundaries, list(loads), list(platens), self.modulus,
                                     self.boundary_length, extra=self.extra_residual())
        # dem_steps: DEM steps run by all RVEs; dem_steps_needed: those of the accepted evaluations alone
        self.timing = dict(assemble_seconds=0.0, solve_seconds=0.0, iterations=0, dem_steps=0.0,
                           dem_steps_needed=0.0)
        self.linear = LinearizedProblem(self.forms, self.dirichlet.bcs, self.configuration, self.timing)
        self.newton = NewtonLoop(self, self.options, self.log)
        self.step_count = 0
        self.du_prev, self.frac_prev = None, 1.0  # last converged increment, for the predictor
        self.drive_prev = None                    # and its prescribed increments
        self.du_prev2, self.drive_prev2 = None, None  # the converged increment before, for the extrapolation
        self.relaxation_prev = 1.0  # the last converged step's first Aitken factor (NewtonLoop.first_relaxation)
        self.set_material(stress, tangent)
        self.stress_conv, self.tangent_conv = stress, tangent
        self.acc_dev = np.zeros(self.q.n)  # accumulated deviatoric strain of each Gauss point
        self.micro = None
        self.diverged = ""
        self.observers = []  # coupling.api.Observer: told of every evaluation (the run adds its own)

    # -- hooks of coupled problems (coupling.porous) ---------------------------
    def extra_residual(self):
        """A UFL form added to the mechanics residual (its du-derivative to the Jacobian); None here."""
        return None

    def set_micro(self, micro):
        """The Gauss points' micro state {MICRO_KEYS: (n,)}, converged (initial, resumed or committed)."""
        self.micro = micro

    def saved_state(self):
        """This rank's converged state as arrays, for a checkpoint (:meth:`restore_state` takes them back): the
        displacement, the mesh's coordinates, the converged stress and tangent, the accumulated deviatoric strain,
        the Gauss points, the micro state, the predictor's last two increments and their drives, the first
        Aitken factor kept, the modulus, and a coupled problem's own (:meth:`checkpoint_arrays`)."""
        arrays = dict(u=self.u.x.array, x=self.msh.geometry.x, stress=self.stress_conv, tangent=self.tangent_conv,
                      acc_dev=self.acc_dev, gps=self.q.gps, frac_prev=np.array(self.frac_prev),
                      relaxation_prev=np.array(self.relaxation_prev), modulus=np.array(self.modulus),
                      drive_prev=np.array([] if self.drive_prev is None else self.drive_prev),
                      drive_prev2=np.array([] if self.drive_prev2 is None else self.drive_prev2))
        for name in ("du_prev", "du_prev2"):  # the predictor's last two converged increments
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        arrays.update({f"micro_{n}": v for n, v in self.micro.items()})
        arrays.update(self.checkpoint_arrays())
        return arrays

    def restore_state(self, data):
        """Take back the state of :meth:`saved_state` (a checkpoint's arrays of this rank; the solver made with the
        checkpoint's modulus and the RVEs' saved files)."""
        from yade_rve.exchange import MICRO_KEYS
        self.u.x.array[:] = data["u"]
        self.msh.geometry.x[:] = data["x"]
        self.stress_conv, self.tangent_conv = data["stress"], data["tangent"]
        self.set_material(self.stress_conv, self.tangent_conv)
        zero = np.zeros(len(self.q.gps))  # (a key a checkpoint from before it was added lacks)
        self.set_micro({n: data.get(f"micro_{n}", zero) for n in MICRO_KEYS})
        self.restore_arrays(data)
        self.frac_prev = float(data["frac_prev"])
        self.relaxation_prev = float(data.get("relaxation_prev", 1.0))  # (a checkpoint before it was kept: 1)
        for k in ("", "2"):  # the predictor's last two converged increments and their drives (empty: none)
            drive = data.get(f"drive_prev{k}")
            setattr(self, f"du_prev{k}", data.get(f"du_prev{k}"))
            setattr(self, f"drive_prev{k}", drive if drive is not None and drive.size else None)
        self.acc_dev = data["acc_dev"]

    def checkpoint_arrays(self):
        """Arrays of this rank's state beyond the mechanics', for checkpoints (restored by restore_arrays)."""
        return {}

    def restore_arrays(self, data):
        """Restore the state of :meth:`checkpoint_arrays` from a checkpoint's arrays."""

    def extra_fields(self):
        """Fields beyond the mechanics' for fields.xdmf: {name: (owned cells[, k])}, nodal ones named
        ``node_<name>`` with (geometry nodes, k) values."""
        return {}

    # -- material ------------------------------------------------------------
    def set_material(self, stress, tangent, dH=None):
        """Store the RVEs' stress and tangent for the residual and the Jacobian; ``dH``, the increment the
        stress was reached by (None: zero), makes the residual's first Piola stress.

        Tangents that lost their stiffness are floored at ``tangent_floor`` x the initial mean modulus
        (:func:`coupling.voigt.floored_tangent`): the Jacobian stays invertible, the residual unchanged."""
        tangent = voigt.floored_tangent(tangent, self.options.tangent_floor * self.modulus)
        self.q.set(stress, tangent, dH)

    def set_dirichlet(self, fraction):
        """Set every Dirichlet increment to ``fraction`` of its per-step value (times its profile)."""
        self.dirichlet.set(fraction)

    # -- the system the Newton loop drives (coupling.newton) -----------------
    def start(self, fraction):
        self.dirichlet.set(fraction)
        self.du.x.array[:] = 0.0
        self.set_material(self.stress_conv, self.tangent_conv)
        self._answered = None  # (strain, stress, tangent, scale) of the (sub)step's last answer (secant_floor)

    def _secant_tangent(self, dH, stress, tangent):
        """The RVEs' tangents scaled, per Gauss point, by how much softer than the tangent before the answer
        was (``options.secant_floor``; voigt.secant_scale), from the (sub)step's last answer or its converged
        state; the unscaled tangent is what is kept and converged."""
        strain = voigt.gradient_strain(dH)
        last = self._answered or (np.zeros_like(strain), self.stress_conv, self.tangent_conv, np.ones(len(strain)))
        scale = voigt.secant_scale(strain - last[0], stress - last[1], last[2], stress, self.options.secant_floor,
                                   last[3])
        self._answered = (strain, stress, tangent, scale)
        return scale[:, None, None] * tangent

    def predictor_weights(self, fraction):
        """(w1, w2): the predictor of the (sub)step ``fraction`` is w1 du_prev + w2 du_prev2 (the last two
        converged increments).  w1 scales the last increment by the ratio of the prescribed increments
        (negative after a reversal): in a steady loading path it is close to this one.  With
        ``options.extrapolation`` a > 0 and the two steps before driven alike (prescribed increments parallel
        to this step's, in its sense), a x the change between their scaled increments is added:
        w1 = (1 + a) s1, w2 = -a s2.  (0, 0): no predictor.  (Why a = 0 by default: benchmarks/README.md.)"""
        if self.du_prev is None:
            return 0.0, 0.0
        drive, prev = self._drives(fraction)
        s1, a = _drive_scale(drive, prev), self.options.extrapolation
        if a > 0 and s1 > 0 and self.du_prev2 is not None and _parallel(drive, prev):
            s2 = _drive_scale(drive, self.drive_prev2)
            if s2 > 0 and _parallel(drive, self.drive_prev2):
                return (1 + a) * s1, -a * s2
        return s1, 0.0

    def _drives(self, fraction):
        """(this (sub)step's prescribed increments, the last converged step's)."""
        # (a checkpoint written before drive_prev was saved: the previous step had the current increments)
        prev = self.drive_prev if self.drive_prev is not None else self.dirichlet.drive(self.frac_prev)
        return self.dirichlet.drive(fraction), prev

    def steady(self, fraction):
        """True if the (sub)step ``fraction``'s prescribed increments continue the last converged step's:
        parallel to them, in their sense (a reversal or another drive is not steady)."""
        if self.du_prev is None:
            return False
        drive, prev = self._drives(fraction)
        return _drive_scale(drive, prev) > 0 and _parallel(drive, prev)

    def predict(self, fraction):
        """Start from the predicted increment (predictor_weights; kept as ``predict_weights`` for a coupled
        problem's other unknowns) and evaluate it.  True if it was evaluated."""
        w1, w2 = self.predict_weights = self.predictor_weights(fraction)
        if w1 == 0.0:
            return False
        self.du.x.array[:] = w1 * self.du_prev + (w2 * self.du_prev2 if w2 else 0.0)
        if self.evaluate() is None:  # a predictor too large for the RVEs: start from zero instead
            self.du.x.array[:] = 0.0
            self.set_material(self.stress_conv, self.tangent_conv)
            return False
        return True

    def residual(self):
        """Assemble the residual of the current increment; its norm relative to the force scale."""
        return self.linear.residual(self.du)

    def solve_correction(self):
        return self.linear.solve(self.ddu)

    def correction_size(self, omega, fraction):
        """The size omega ddu would have once added to du, relative to the load step's increment (this
        (sub)step's, scaled to a whole step): the same displacement accuracy for every step, cut or not, all
        through the run (the original code's ||du||/||u|| fades as the total displacement grows)."""
        return self._displacement_correction_size(omega, fraction)

    def _displacement_correction_size(self, omega, fraction):
        size = self.linear.norm(self.ddu.x.array)
        return omega * size * fraction / max(self.linear.norm(self.du.x.array + omega * self.ddu.x.array), 1e-30)

    def apply_correction(self, omega, fraction):
        """du += omega ddu; its correction_size."""
        size = self._displacement_correction_size(omega, fraction)
        self.du.x.array[:] += omega * self.ddu.x.array
        return size

    def evaluate(self, continued=False):
        """The RVEs at the current increment, stored as the material (reverted on failure); returns the
        progress note, or None, with nothing sent, if the increment's gradient is not finite or larger than
        MAX_INCREMENT anywhere (a diverging iterate: the iteration failed, not the RVEs).

        ``continued``: the RVEs deform their last trials on to it (a correction's DEM steps) instead of
        restarting from the converged states (see yade_rve.exchange); the RVEs restart instead when the
        increment has moved by more than ``options.branch_distance`` from the branch's (its last evaluation not
        continued)."""
        moved = ""
        if continued:
            distance = self.linear.norm(self.du.x.array - self._branch) / max(self.linear.norm(self.du.x.array), 1e-30)
            if distance > self.options.branch_distance:
                continued, moved = False, f" (restarted: {100 * distance:.0f} % from the branch)"
        dH = self.q.gradient(self.du)
        size = float(np.max(np.abs(dH), initial=0.0)) if np.all(np.isfinite(dH)) else np.inf
        size = self.comm.allreduce(size, op=MPI.MAX)
        if not size <= MAX_INCREMENT:
            self.diverged = f"the iterate diverged (max|dH| = {size:.3g} > {MAX_INCREMENT}, or not finite)"
            return None
        self.timing["iterations"] += 1  # counts RVE evaluations
        try:
            stress, tangent, info = self.farm.evaluate(dH, continued=continued)
        except Exception:
            self.farm.revert()
            raise
        self.set_material(stress, self._secant_tangent(dH, stress, tangent) if self.options.secant_floor > 0
                          else tangent, dH)
        for observer in self.observers:
            observer.evaluation(self, dH, stress, tangent, info, continued)
        self._trial = (stress, tangent)
        if not continued:
            self._branch = self.du.x.array.copy()
        steps = self.comm.allreduce(float(info["dem_steps"].sum()), op=MPI.SUM)
        self.timing["dem_steps"] += steps
        # what one evaluation from the converged states at this increment runs (+1: YADE's lag, see
        # yade_rve.deformation), for the DEM work of the step if this trial is accepted
        rate = getattr(self.farm, "strain_per_step", None)
        self._trial_steps = steps if not continued else (self.comm.allreduce(
            float(np.sum(dem_steps_each(dH, rate) + 1)), op=MPI.SUM) if rate and steps > 0 else 0.0)
        return f"DEM steps {steps:.0f}" + (" (continued)" if continued else "") + moved

    def converged(self, fraction):
        self._last, self._last_steps = self._trial, self._trial_steps
        self.du_prev2, self.drive_prev2 = self.du_prev, self.drive_prev
        self.du_prev, self.frac_prev = self.du.x.array.copy(), fraction
        self.drive_prev = self.dirichlet.drive(fraction)

    def revert(self):
        self.farm.revert()

    def accept(self):
        """Commit the RVEs, accumulate the displacement and the deviatoric strain (on the configuration
        the increment was solved on), move the mesh (updated Lagrangian); the increment from the new
        configuration is then zero, and the material's Piola stress its Cauchy stress."""
        self.acc_dev = self.acc_dev + voigt.deviatoric_increment(self.q.gradient(self.du))
        self.timing["dem_steps_needed"] += self._last_steps
        self.set_micro(self.farm.commit())
        self.stress_conv, self.tangent_conv = self._last
        self.u.x.array[:] += self.du.x.array
        self.configuration.move(self.du)
        self.du.x.array[:] = 0.0
        self.set_material(self.stress_conv, self.tangent_conv)

    # -- the load step ---------------------------------------------------------
    def step(self, fraction=1.0, check=None):
        """Advance one load step of ``fraction`` x the prescribed increments (see NewtonLoop.step).

        The report's ``dem_work`` is the step's DEM work in evaluations: the DEM steps all its RVE
        evaluations ran (predictor, iterations, failed attempts before cuts, perturbations) over those of
        one evaluation of every RVE at each accepted (sub)step's increment (NaN without DEM)."""
        run0, needed0 = self.timing["dem_steps"], self.timing["dem_steps_needed"]
        report = self.newton.step(fraction, check)
        needed = self.timing["dem_steps_needed"] - needed0
        report.dem_work = (self.timing["dem_steps"] - run0) / needed if needed > 0 else float("nan")
        return report

    def gauss_mean(self, values):
        """The mean of the owned Gauss points' ``values`` ((n,) array) over the whole domain, weighted by each
        point's current volume (quadrature weight x |det J|: m^2 per unit thickness in 2D, m^3 in 3D), as an
        integral over the domain divided by its area (volume)."""
        w = self.q.volumes()
        total = self.comm.allreduce(float(np.dot(w, values)), op=MPI.SUM)
        return total / self.comm.allreduce(float(w.sum()), op=MPI.SUM)

    def close(self):
        self.farm.close()
