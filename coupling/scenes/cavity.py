"""The thick-walled hollow cylinder (paper Figs. 10 and 11): a graded quarter-annulus mesh and the specimen.

Geometry (Alsiny et al. 1992): inner radius 15 mm, outer radius 150 mm; a quarter
(0 <= theta <= 90 deg) by symmetry.  The mesh is structured: ``nr`` element rings
graded towards the cavity (radial sizes in geometric progression, outer/inner
size ratio ``grading``; default: logarithmic spacing, i.e. near-square elements
everywhere when nr and nt match) and ``nt`` elements around.  The geometry is
quadratic (nine-node quadrilaterals): every node lies exactly on its circle, so
the arcs are interpolated to O(h^4); displacements use ``element`` (default
serendipity S2, the paper's eight-node element, with 2 x 2 Gauss points) or CG2.

Boundary conditions: left (x = 0) u_x fixed, bottom (y = 0) u_y fixed (symmetry,
smooth); outer surface: constant pressure p0 (a follower load on the current
surface, the physically right choice under updated Lagrangian: a confining
membrane's pressure acts normal to the deformed surface); inner surface: a
radial displacement that grows by ``inflation / steps`` per step.
Cavity pressure, from virtual work with v = the interpolant of the radial unit
field e_r in the displacement space, which satisfies both symmetry conditions:
the solver's own discrete residual R(v) (internal forces minus the outer
pressure's) is the work of the cavity wall's reactions, p_c int_inner -n . v ds
on the current configuration, so p_c needs no nodal reactions (valid for
serendipity dofs) and is consistent with the equilibrium that was solved.  Differential pressure
p_c - p0 (Pa); tension positive for
stresses, pressures positive in compression.

Localisation criterion: over the Gauss points at the same radius (same element
ring, same radial position in the element), the ratio of the largest to the
median deviatoric strain increment of the step; an axisymmetric (diffuse)
deformation keeps it near 1.  Only radii whose median increment is at least a
tenth of the largest count (further out the increments are small and the RVEs'
fluctuations, not localisation, set the ratio).  Localisation starts at the
first step where the largest ring ratio exceeds ``localisation_ratio`` (2).
"""
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from coupling.conditions import Dirichlet, Pressure
from coupling.specimen import Specimen, lagrange2_grid


def ring_radii(r_in, r_out, nr, grading=None):
    """nr + 1 radii from r_in to r_out; radial element sizes in geometric progression with last/first
    size ratio ``grading`` (default: (r_out / r_in)^((nr - 1) / nr), logarithmic spacing)."""
    if grading is None:
        return r_in * (r_out / r_in) ** (np.arange(nr + 1) / nr)
    if nr == 1 or np.isclose(grading, 1.0):
        return np.linspace(r_in, r_out, nr + 1)
    q = grading ** (1.0 / (nr - 1))
    sizes = q ** np.arange(nr)
    return r_in + (r_out - r_in) * np.concatenate([[0.0], np.cumsum(sizes)]) / sizes.sum()


def quarter_annulus(comm, r_in=0.015, r_out=0.15, nr=8, nt=8, grading=None):
    """Nine-node quadrilateral mesh of the quarter annulus (m); cells numbered ring by ring from the cavity
    (original cell index = ring * nt + sector).  Built on rank 0 and distributed."""
    radii = ring_radii(r_in, r_out, nr, grading)
    # node rows: element boundaries and radial midpoints; angles likewise
    rows = np.empty(2 * nr + 1)
    rows[0::2] = radii
    rows[1::2] = 0.5 * (radii[:-1] + radii[1:])
    theta = np.linspace(0.0, np.pi / 2, 2 * nt + 1)

    def cartesian(polar):
        x = np.column_stack([polar[:, 0] * np.cos(polar[:, 1]), polar[:, 0] * np.sin(polar[:, 1])])
        x[np.isclose(x, 0.0, atol=1e-15 * r_out)] = 0.0  # exact zeros on the symmetry lines
        return x
    return lagrange2_grid(comm, [rows, theta], cartesian, order="C")


@dataclass
class CavitySpecimen(Specimen):
    r_in: float = 0.015
    r_out: float = 0.15
    nr: int = 8
    nt: int = 8
    grading: float = None
    pressure: float = 1.0e5       # outer pressure p0, Pa
    inflation: float = 0.010      # final radial displacement of the cavity wall, m
    steps: int = 40
    element: tuple = ("S", 2)
    qdegree: int = 2
    localisation_ratio: float = 2.0

    def __post_init__(self):
        self.localised_at = None
        self._last_dev = None

    def mesh(self, comm):
        return quarter_annulus(comm, self.r_in, self.r_out, self.nr, self.nt, self.grading)

    def boundaries(self):
        tol = 1e-6 * self.r_in
        r = lambda x: np.hypot(x[0], x[1])  # noqa: E731
        return {"inner": lambda x: np.isclose(r(x), self.r_in, atol=tol),
                "outer": lambda x: np.isclose(r(x), self.r_out, atol=tol),
                "left": lambda x: np.isclose(x[0], 0.0, atol=tol),
                "bottom": lambda x: np.isclose(x[1], 0.0, atol=tol)}

    def dirichlet(self):
        du = self.inflation / self.steps
        radius = lambda x: np.hypot(x[0], x[1])  # noqa: E731
        return [Dirichlet("left", 0, 0.0), Dirichlet("bottom", 1, 0.0),
                Dirichlet("inner", 0, du, profile=lambda x: x[0] / radius(x)),
                Dirichlet("inner", 1, du, profile=lambda x: x[1] / radius(x))]

    def loads(self):
        return [Pressure("outer", self.pressure)]

    # -- measurements ------------------------------------------------------
    def response(self, solver):
        """Inflation (prescribed radial displacement of the cavity, m), cavity radius (m), cavity pressure
        p_c and p_c - p0 (Pa)."""
        if not hasattr(self, "_e_r"):  # compiled once; e_r is interpolated on the current mesh each time
            self._e_r = fem.Function(solver.V)
            ds, tag_of = solver.boundary_measure(["inner"])
            n = ufl.FacetNormal(solver.msh)
            self._wall = fem.form(-ufl.dot(n, self._e_r) * ds(tag_of["inner"]))
        self._e_r.interpolate(lambda x: x[:2] / np.hypot(x[0], x[1]))
        wall = solver.comm.allreduce(fem.assemble_scalar(self._wall), op=MPI.SUM)
        p_c = solver.virtual_work(self._e_r) / wall
        u_c = solver.step_count * self.inflation / self.steps  # prescribed: whole steps only
        return dict(inflation=u_c, cavity_radius=self.r_in + u_c, cavity_pressure=p_c,
                    differential_pressure=p_c - self.pressure)

    def highlights(self, rows):
        """The differential cavity pressure's peak and last value against the inflation."""
        from coupling.specimen import extremes
        return [extremes(rows, lambda r: r["differential_pressure"] / 1e3, lambda r: 1000 * r["inflation"],
                         "cavity pressure - p0 (kPa)", "inflation (mm)", "%.1f", "%.2f")]

    def accepted(self, solver, row, acc_dev):
        """Localisation indicator of the step (largest ring ratio of max / median deviatoric increment)."""
        comm = solver.comm
        # Gauss points at the same radius: same ring, same radial reference coordinate in the cell
        xi = np.round(solver.q.points[solver.q.gps[:, 1], 0], 9)
        rings = 10 * (solver.q.gps[:, 0] // self.nt) + np.searchsorted(np.unique(solver.q.points[:, 0].round(9)), xi)
        inc = acc_dev - (self._last_dev if self._last_dev is not None else 0.0)
        self._last_dev = acc_dev.copy()
        rings, inc = np.concatenate(comm.allgather(rings)), np.concatenate(comm.allgather(inc))
        ratio = 1.0
        medians = {ring: np.median(inc[rings == ring]) for ring in np.unique(rings)}
        strongest = max(medians.values(), default=0.0)
        for ring, med in medians.items():
            # rings far from the cavity strain little; there the RVEs' noise, not localisation, sets the ratio
            if med > 0.1 * strongest and med > 0:
                ratio = max(ratio, float(inc[rings == ring].max() / med))
        if row["step"] > 0 and self.localised_at is None and ratio > self.localisation_ratio:
            self.localised_at = row["step"]
        row.update(localisation_ratio=ratio if row["step"] > 0 else 1.0,
                   localised=int(self.localised_at is not None))

    def restore(self, rows, acc_dev):
        self._last_dev = np.array(acc_dev, copy=True)
        hits = [r["step"] for r in rows if r.get("localised")]
        self.localised_at = hits[0] if hits else None

    def summary(self, row):
        return (f"inflation {1e3 * row['inflation']:.2f} mm, p_c - p0 {row['differential_pressure'] / 1e3:.1f} kPa, "
                f"ring ratio {row['localisation_ratio']:.2f}"
                + (f", localised since step {self.localised_at}" if self.localised_at else ""))
