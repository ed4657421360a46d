"""The multiscale Newton solver: the paper's procedure II (a) to (f) on dolfinx 0.5.2.

Unknown per load step: the displacement increment ``du`` from the last
converged configuration (updated Lagrangian: the mesh is the last converged
configuration during a step and is moved by the converged increment at its
end).  Every iteration sends each RVE the whole step's gradient increment
dH = d(du)/dX and the RVE restarts from its converged state; the RVEs' Cauchy
stress sigma at the end of the step enters the residual as the step's first
Piola stress P = J sigma F^-T (F = I + dH), integrated on the last converged
mesh, and pressures act on the current surface (Nanson: n da = J F^-T N dA),
so that the residual is the current configuration's equilibrium.  An iterate
with a non-finite or too large gradient (max|dH| > MAX_INCREMENT) fails the
iteration, like a non-converging one.  At convergence the trials are committed.
A step that does not converge is cut (halved) and retried; the run stops with
:class:`NonConvergence` after ``max_cuts`` cuts, never accepting an
unconverged step.  Units SI, forces per unit thickness (N/m), tension positive.
"""
import time
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem, mesh as dmesh
import dolfinx.fem.petsc  # noqa: F401
from mpi4py import MPI
from petsc4py import PETSc

from .quadrature import QuadratureMap, deviatoric_increment, strain_voigt

MAX_INCREMENT = 0.5  # largest |dH| component of an iterate that is sent to the RVEs (else the iteration failed)


class NonConvergence(RuntimeError):
    """A load step failed to converge even after the allowed step cuts."""


@dataclass
class Dirichlet:
    """Displacement component ``component`` on boundary ``where`` moves by ``per_step`` (m) each full step,
    times ``profile(x)`` (a function of the (3, n) coordinates, default 1) if given.  ``per_step`` may be
    changed between steps (e.g. reversed)."""
    where: str
    component: int
    per_step: float = 0.0
    profile: object = None


@dataclass
class Platen:
    """A rigid platen: displacement component ``component`` stays uniform along boundary ``where``.

    Imposed by a penalty on its derivative along the boundary, ``stiffness`` (N/m) times the
    boundary's length in Pa: default 1e4 x the initial mean tangent modulus.  The penalty forces sum to
    zero, so the boundary's resultant force is unchanged; a load on it is shared as a rigid platen would.
    """
    where: str
    component: int
    stiffness: float = None


@dataclass
class Pressure:
    """Normal pressure (Pa, compression positive) on boundary ``where``, on the current configuration."""
    where: str
    value: float


@dataclass
class NewtonOptions:
    """Tolerances: residual relative to the internal/reaction force scale, and the last displacement
    correction relative to the load step's displacement increment (a sub-step's increment / its fraction)."""
    rtol: float = 1e-3
    utol: float = 1e-2
    max_iter: int = 15
    max_cuts: int = 4
    acceleration: str = "aitken"  # "aitken" (Irons-Tuck relaxation of the corrections) or "none"
    predictor: bool = True  # start each step from the previous step's increment (one extra RVE evaluation)
    tangent_floor: float = 1e-3  # Jacobian regularisation, x the initial mean modulus (see set_material)


@dataclass
class StepReport:
    iterations: int
    residual: float
    correction: float
    fraction: float
    seconds: float
    cuts: int


class MultiscaleSolver:
    """Quadrature-space multiscale problem on ``msh`` with boundaries ``boundaries`` {name: marker(x)}.

    ``farm`` evaluates the owned Gauss points (see :mod:`coupling.farms`);
    ``element`` is ("CG", 1), ("CG", 2) or ("S", 2); ``qdegree`` the quadrature degree.
    """

    def __init__(self, msh, boundaries, farm_factory, bcs, loads=(), element=("CG", 1), qdegree=2,
                 options=None, log=print, platens=()):
        self.msh, self.comm = msh, msh.comm
        self.options = options or NewtonOptions()
        self.log = log if self.comm.rank == 0 else (lambda *a, **k: None)
        self.V = fem.VectorFunctionSpace(msh, element)
        self.q = QuadratureMap(self.V, qdegree)
        self.farm = farm_factory(self.q.gps)
        tdim, fdim = msh.topology.dim, msh.topology.dim - 1
        msh.topology.create_connectivity(fdim, tdim)
        msh.topology.create_connectivity(0, tdim)
        self.facets = {name: dmesh.locate_entities_boundary(msh, fdim, m) for name, m in boundaries.items()}
        self.vertices = {name: dmesh.locate_entities_boundary(msh, 0, m) for name, m in boundaries.items()}
        self.du, self.u = fem.Function(self.V, name="increment"), fem.Function(self.V, name="displacement")
        self.ddu = fem.Function(self.V)
        # Dirichlet conditions on step increments, one function on the collapsed subspace per condition
        # (a Constant would not do for serendipity elements, whose edge dofs are moments)
        self.bc_specs, self.bc_values, self.bcs = list(bcs), [], []
        for bc in self.bc_specs:
            sub = self.V.sub(bc.component)
            collapsed, _ = sub.collapse()
            g = fem.Function(collapsed)
            dofs = self._dofs(bc.where, (sub, collapsed))
            self.bc_values.append(g)
            self.bcs.append(fem.dirichletbc(g, dofs, sub))
        # forms: residual = internal - external; Jacobian from the quadrature tangent
        v, w = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        ds, tag_of = self.boundary_measure([ld.where for ld in loads] + [pl.where for pl in platens])
        n = ufl.FacetNormal(msh)
        F = ufl.Identity(msh.geometry.dim) + ufl.grad(self.du)
        nanson = ufl.det(F) * ufl.dot(ufl.inv(F).T, n)  # current normal x current / reference facet size
        ext = 0
        for ld in loads:  # follower pressures, on the current surface
            ext += ufl.inner(-ld.value * nanson, v) * ds(tag_of[ld.where])
        dx = self.q.dx
        # initial stress and tangent: the converged (prepared or resumed) RVEs as they are
        stress, tangent = self.farm.converged()
        diag = np.mean(tangent[:, [0, 1], [0, 1]]) if len(tangent) else 0.0
        self.modulus = self.comm.allreduce(float(diag) * len(tangent), op=MPI.SUM) / max(
            self.comm.allreduce(len(tangent), op=MPI.SUM), 1)  # Pa, mean of D11 and D22
        # rigid platens: penalty on the derivative of the increment along the boundary (Platen)
        tangent_dir = ufl.as_vector([n[1], -n[0]])
        penalty = 0
        for pl in platens:
            tag = tag_of[pl.where]
            k = pl.stiffness if pl.stiffness is not None else 1e4 * self.modulus
            k_form = fem.Constant(msh, PETSc.ScalarType(k * self.boundary_length(pl.where)))
            penalty += k_form * ufl.dot(ufl.grad(self.du[pl.component]), tangent_dir) * \
                ufl.dot(ufl.grad(v[pl.component]), tangent_dir) * ds(tag)
        stiff = ufl.inner(ufl.dot(self.q.tangent, strain_voigt(w)), strain_voigt(v)) * dx
        if platens:
            stiff += ufl.derivative(penalty, self.du, w)
        if loads:  # the follower pressures' load stiffness
            stiff -= ufl.derivative(ext, self.du, w)
        internal = ufl.inner(self.q.piola, ufl.grad(v)) * dx
        self.f_int = fem.form(internal)
        residual = internal
        if platens:
            residual += penalty
        if loads:
            residual -= ext
        self.F = fem.form(residual) if (loads or platens) else self.f_int
        self.f_ext = fem.form(ext) if loads else None
        self.J = fem.form(stiff)
        self.A = fem.petsc.create_matrix(self.J)
        self.b = fem.petsc.create_vector(self.F)
        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setOperators(self.A)
        self.ksp.setType("preonly")
        self.ksp.getPC().setType("lu")
        self.ksp.getPC().setFactorSolverType("mumps")
        self._geometry_dofs = self._geometry_to_dofs()
        self.step_count = 0
        self.du_prev, self.frac_prev = None, 1.0  # last converged increment, for the predictor
        self.drive_prev = None                    # and its prescribed increments
        self.timing = dict(assemble_seconds=0.0, solve_seconds=0.0, iterations=0)
        self.set_material(stress, tangent)
        self.stress_conv, self.tangent_conv = stress, tangent
        self.acc_dev = np.zeros(self.q.n)  # accumulated deviatoric strain of each Gauss point
        self.micro = None

    # -- set-up helpers ---------------------------------------------------
    def _dofs(self, where, sub):
        """Dofs of subspace ``sub`` on boundary ``where`` (a name starting "point:" selects vertices only)."""
        if where.startswith("point:"):
            return fem.locate_dofs_topological(sub, 0, self.vertices[where])
        return fem.locate_dofs_topological(sub, self.msh.topology.dim - 1, self.facets[where])

    def boundary_measure(self, names):
        """(ds, {name: subdomain id}): a facet measure over the named (non-overlapping) boundaries."""
        tag_of, idx, val = {}, [], []
        for i, name in enumerate(dict.fromkeys(names), start=1):
            tag_of[name] = i
            idx.append(self.facets[name])
            val.append(np.full(len(self.facets[name]), i, dtype=np.int32))
        if not idx:
            idx, val = [np.zeros(0, np.int32)], [np.zeros(0, np.int32)]
        idx, val = np.concatenate(idx), np.concatenate(val)
        order = np.argsort(idx)
        tags = dmesh.meshtags(self.msh, self.msh.topology.dim - 1, idx[order].astype(np.int32), val[order])
        return ufl.Measure("ds", domain=self.msh, subdomain_data=tags), tag_of

    def _geometry_to_dofs(self):
        """The Lagrange space of the geometry's degree and, for each geometry node, its block dof there.

        The mesh is moved through this space: the increment (of any element, e.g. serendipity, whose
        dofs need not be point values) is interpolated into it, then read at the geometry nodes, so
        curved (degree-2) geometry moves with its edge and interior nodes too.
        """
        degree = self.msh.geometry.cmap.degree
        Vg = fem.VectorFunctionSpace(self.msh, ("CG", degree))
        gdm = self.msh.geometry.dofmap
        n_nodes = self.msh.geometry.x.shape[0]
        node_dof = np.full(n_nodes, -1, dtype=np.int64)
        imap = self.msh.topology.index_map(self.msh.topology.dim)
        for c in range(imap.size_local + imap.num_ghosts):
            node_dof[gdm.links(c)] = Vg.dofmap.cell_dofs(c)
        self._move = fem.Function(Vg)
        return node_dof

    # -- boundary measures --------------------------------------------------
    def boundary_force(self, where, component):
        """Resultant internal force (N/m) in ``component`` over the nodes of boundary ``where``.

        On a Dirichlet boundary this is the reaction; on a loaded one it equals the load at convergence.
        """
        vec = fem.petsc.assemble_vector(self.f_int)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        dofs = self._dofs(where, self.V.sub(component))
        n_owned = self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs
        with vec.localForm() as loc:
            a = loc.array_r
            total = a[dofs[dofs < n_owned]].sum()
        return self.comm.allreduce(float(total), op=MPI.SUM)

    def virtual_work(self, v):
        """The residual (internal minus external virtual work, J/m) of the current state for the field
        ``v`` of V: on Dirichlet boundaries, the work of the reactions on v."""
        vec = fem.petsc.assemble_vector(self.F)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        n_owned = self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs
        with vec.localForm() as loc:
            work = float(np.dot(loc.array_r[:n_owned], v.x.array[:n_owned]))
        return self.comm.allreduce(work, op=MPI.SUM)

    def boundary_mean(self, where, component):
        """Mean coordinate (m) of the nodes of boundary ``where`` in ``component`` (current configuration)."""
        x = self.msh.geometry.x
        verts = self.vertices[where]
        n_own = self.msh.topology.index_map(0).size_local
        own = verts[verts < n_own]
        # vertex -> geometry node: through the cell connectivity of the (vertex-matching) geometry
        vnode = self._vertex_nodes()
        s = self.comm.allreduce(float(x[vnode[own], component].sum()), op=MPI.SUM)
        n = self.comm.allreduce(len(own), op=MPI.SUM)
        return s / max(n, 1)

    def _vertex_nodes(self):
        if not hasattr(self, "_vnode"):
            tdim = self.msh.topology.dim
            c2v = self.msh.topology.connectivity(tdim, 0)
            gdm = self.msh.geometry.dofmap
            vnode = np.zeros(self.msh.topology.index_map(0).size_local + self.msh.topology.index_map(0).num_ghosts,
                             dtype=np.int64)
            for c in range(c2v.num_nodes):
                vs = c2v.links(c)
                vnode[vs] = gdm.links(c)[: len(vs)]
            self._vnode = vnode
        return self._vnode

    def _measure_of(self, key, make):
        """Current value of the integral of 1 over ``make(one)`` (compiled once per key, summed over ranks)."""
        if not hasattr(self, "_measures"):
            self._measures = {}
        if key not in self._measures:
            self._measures[key] = fem.form(make(fem.Constant(self.msh, PETSc.ScalarType(1.0))))
        return self.comm.allreduce(fem.assemble_scalar(self._measures[key]), op=MPI.SUM)

    def area(self):
        """Current area of the domain (m^2)."""
        return self._measure_of("area", lambda one: one * ufl.dx(domain=self.msh))

    def boundary_length(self, where):
        """Current length (m) of boundary ``where``."""
        def make(one):
            ds, tag_of = self.boundary_measure([where])
            return one * ds(tag_of[where])
        return self._measure_of(("length", where), make)

    # -- the Newton loop ----------------------------------------------------
    def _assemble_rhs(self):
        with self.b.localForm() as loc:
            loc.set(0.0)
        fem.petsc.assemble_vector(self.b, self.F)
        fem.petsc.apply_lifting(self.b, [self.J], bcs=[self.bcs], x0=[self.du.vector], scale=-1.0)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.b.scale(-1.0)
        fem.petsc.set_bc(self.b, self.bcs, x0=self.du.vector, scale=1.0)

    def _force_scale(self):
        vec = fem.petsc.assemble_vector(self.f_int)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        s = vec.norm()
        if self.f_ext is not None:
            e = fem.petsc.assemble_vector(self.f_ext)
            e.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            s = max(s, e.norm())
        return max(s, 1e-30)

    def set_material(self, stress, tangent, dH=None):
        """Store the RVEs' stress and tangent for the residual and the Jacobian; ``dH``, the increment the
        stress was reached by (None: zero), makes the residual's first Piola stress.

        Where a Gauss point's tangent has lost its stiffness (liquefaction, contact loss: the smallest
        eigenvalue of its symmetric part below ``tangent_floor`` x the initial mean modulus), the
        Jacobian gets the shortfall added on the diagonal, so that it stays invertible; healthy
        tangents are used as they are.  The residual, hence the converged solution, is unchanged.
        """
        floor = self.options.tangent_floor * self.modulus
        if floor > 0 and len(tangent):
            lowest = np.linalg.eigvalsh(0.5 * (tangent + np.swapaxes(tangent, 1, 2)))[:, 0]
            lift = np.maximum(floor - lowest, 0.0)
            if np.any(lift > 0):
                tangent = tangent + lift[:, None, None] * np.eye(3)
        self.q.set(stress, tangent, dH)

    def set_dirichlet(self, fraction):
        """Set every Dirichlet increment to ``fraction`` of its per-step value (times its profile)."""
        for bc, g in zip(self.bc_specs, self.bc_values):
            value = bc.per_step * fraction
            if bc.profile is None:
                g.interpolate(lambda x: np.full(x.shape[1], value))
            else:
                g.interpolate(lambda x: value * np.asarray(bc.profile(x), dtype=float))

    def _drive(self, fraction):
        """The Dirichlet increments of a (sub)step, as a vector (for scaling the predictor)."""
        return np.array([bc.per_step * fraction for bc in self.bc_specs])

    def _newton(self, fraction):
        """Try one (sub)step of ``fraction`` of a full step; return (converged, iterations, history)."""
        opt = self.options
        self.set_dirichlet(fraction)
        self.du.x.array[:] = 0.0
        self.set_material(self.stress_conv, self.tangent_conv)
        history = []
        prev, omega = None, 1.0
        evals = 0
        drive = self._drive(fraction)
        # (a checkpoint written before drive_prev was saved: the previous step had the current increments)
        prev_drive = self.drive_prev if self.drive_prev is not None else self._drive(self.frac_prev)
        scale = float(drive @ prev_drive / (prev_drive @ prev_drive)) if prev_drive @ prev_drive > 0 else 0.0
        if opt.predictor and self.du_prev is not None and scale != 0.0:
            # the previous step's increment, scaled by the ratio of the prescribed increments (negative
            # after a reversal): in a steady loading path it is close to this one
            self.du.x.array[:] = self.du_prev * scale
            if self._evaluate() is None:  # a predictor too large for the RVEs: start from zero instead
                self.du.x.array[:] = 0.0
                self.set_material(self.stress_conv, self.tangent_conv)
            else:
                evals = 1
        t0 = time.perf_counter()
        self._assemble_rhs()  # from here on b always holds the residual of the current increment
        self.timing["assemble_seconds"] += time.perf_counter() - t0
        if evals:
            self.log(f"    predictor: residual {self.b.norm() / self._force_scale():.2e}", flush=True)
        for it in range(evals + 1, opt.max_iter + 1):
            t0 = time.perf_counter()
            self.A.zeroEntries()
            fem.petsc.assemble_matrix(self.A, self.J, bcs=self.bcs)
            self.A.assemble()
            t1 = time.perf_counter()
            self.ksp.solve(self.b, self.ddu.vector)
            self.timing["solve_seconds"] += time.perf_counter() - t1
            self.timing["assemble_seconds"] += t1 - t0
            self.ddu.x.scatter_forward()
            if opt.acceleration == "aitken":
                omega, prev = self._aitken(omega, prev)
            self._last_correction = self._norm(self.ddu.x.array)
            self.du.x.array[:] += omega * self.ddu.x.array
            evaluated = self._evaluate()
            if evaluated is None:
                history.append((np.inf, np.inf))
                self.log(f"    iteration {it}: the iterate diverged (max|dH| = {self._dH_size:.3g} > "
                         f"{MAX_INCREMENT}, or not finite): the iteration failed", flush=True)
                break
            stress, tangent, info = evaluated
            t0 = time.perf_counter()
            self._assemble_rhs()
            res = self.b.norm() / self._force_scale()
            self.timing["assemble_seconds"] += time.perf_counter() - t0
            # the last correction relative to the load step's increment (this (sub)step's, scaled to a whole
            # step): the same displacement accuracy for every step, cut or not, all through the run (the
            # original code's ||du||/||u|| fades as the total displacement grows)
            corr = omega * self._last_correction * fraction / max(self._norm(self.du.x.array), 1e-30)
            steps = self.comm.allreduce(float(info["dem_steps"].sum()), op=MPI.SUM)
            history.append((res, corr))
            self.log(f"    iteration {it}: residual {res:.2e}  correction {corr:.2e}  DEM steps {steps:.0f}",
                     flush=True)
            if not (np.isfinite(res) and np.isfinite(corr)):
                break
            # the correction test is void at round-off residual (e.g. a linear material's first iteration)
            if res < opt.rtol and (corr < opt.utol or res < 1e-10):
                self._last = (stress, tangent)
                self.du_prev, self.frac_prev = self.du.x.array.copy(), fraction
                self.drive_prev = drive
                return True, it, history
        return False, it, history

    def _norm(self, array):
        """Euclidean norm over all ranks of a dof array of V (owned entries).

        Computed from the array itself: PETSc's cached Vec norms do not see
        changes made through dolfinx's numpy view of the same memory.
        """
        n = self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs
        return float(np.sqrt(self.comm.allreduce(float(np.dot(array[:n], array[:n])), op=MPI.SUM)))

    def _evaluate(self):
        """The RVEs' stress, tangent and step info at the current increment, also stored as the material
        (reverted on failure); None, with nothing sent, if the increment's gradient is not finite or
        larger than MAX_INCREMENT anywhere (a diverging iterate: the iteration failed, not the RVEs)."""
        dH = self.q.gradient(self.du)
        size = float(np.max(np.abs(dH), initial=0.0)) if np.all(np.isfinite(dH)) else np.inf
        self._dH_size = self.comm.allreduce(size, op=MPI.MAX)
        if not self._dH_size <= MAX_INCREMENT:
            return None
        self.timing["iterations"] += 1  # counts RVE evaluations
        try:
            stress, tangent, info = self.farm.evaluate(dH)
        except Exception:
            self.farm.revert()
            raise
        self.set_material(stress, tangent, dH)
        return stress, tangent, info

    def _aitken(self, omega, prev):
        """Irons-Tuck (Aitken) factor for the correction ddu, from the previous raw correction.

        The elastic (Eq. 5) tangent over-estimates the stiffness of a yielding
        RVE, so plain iterations converge linearly; the factor extrapolates
        that linear convergence.  Clipped to [0.2, 5] against noisy RVEs.
        """
        raw = self.ddu.vector.copy()
        if prev is None:
            return 1.0, raw
        diff = raw - prev
        dd = diff.dot(diff)
        omega = 1.0 if dd == 0 else float(np.clip(-omega * prev.dot(diff) / dd, 0.2, 5.0))
        return omega, raw

    def step(self, fraction=1.0, check=None):
        """Advance one load step of ``fraction`` x the prescribed increments (cut if needed).

        ``check(solver, reached)``, if given, sees each converged (sub)step before it is accepted, with
        ``reached`` the fraction of the load step it ends at; it returns None to accept, or a smaller
        fraction at which the load step should end instead (e.g. a turning point), which is then
        solved again from the last accepted state.  Returns a StepReport.
        """
        t0 = time.perf_counter()
        done, cuts, iters, last, redo = 0.0, 0, 0, None, 0
        target = frac = float(fraction)
        while done < target - 1e-12 * max(target, 1.0):
            frac = min(frac, target - done)
            ok, it, hist = self._newton(frac)
            iters += it
            if not ok:
                self.farm.revert()
                cuts += 1
                if cuts > self.options.max_cuts:
                    raise NonConvergence(
                        f"load step {self.step_count + 1} did not converge: {cuts - 1} cuts down to "
                        f"{frac:.4g} of a step, last residual {hist[-1][0]:.3e} (tolerance {self.options.rtol:g}), "
                        f"correction {hist[-1][1]:.3e} (tolerance {self.options.utol:g})")
                frac /= 2
                self.log(f"  step {self.step_count + 1}: no convergence in {it} iterations; cutting to {frac:.4g}")
                continue
            if check is not None and redo < 8:
                new = check(self, done + frac)
                if new is not None and new < done + frac - 1e-9:
                    self.farm.revert()
                    redo += 1
                    target, frac = max(new, done + 1e-3 * fraction), max(new - done, 1e-3 * fraction)
                    self.log(f"  step {self.step_count + 1}: ending this step at {target:.4g} of it instead")
                    continue
            self._accept()
            done += frac
            last = hist[-1]
        self.step_count += 1
        return StepReport(iters, last[0], last[1], target, time.perf_counter() - t0, cuts)

    def _accept(self):
        """Commit the RVEs, accumulate the displacement and the deviatoric strain (on the configuration
        the increment was solved on), move the mesh (updated Lagrangian); the increment from the new
        configuration is then zero, and the material's Piola stress its Cauchy stress."""
        self.acc_dev = self.acc_dev + deviatoric_increment(self.q.gradient(self.du))
        self.micro = self.farm.commit()
        self.stress_conv, self.tangent_conv = self._last
        self.u.x.array[:] += self.du.x.array
        x = self.msh.geometry.x
        self._move.interpolate(self.du)
        self._move.x.scatter_forward()
        d = self._move.x.array.reshape(-1, 2)
        ok = self._geometry_dofs >= 0
        x[ok, :2] += d[self._geometry_dofs[ok], :2]
        self.du.x.array[:] = 0.0
        self.set_material(self.stress_conv, self.tangent_conv)

    def close(self):
        self.farm.close()
