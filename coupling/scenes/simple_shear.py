"""The cyclic simple-shear specimen (paper Figs. 7 to 9) and its load control.

A W x H rectangle of NX x NY quadrilaterals (paper: 15 x 10) in a simple-shear
box with rigid, hinged side walls:

* bottom: fixed (both components);
* top: a rigid platen; its horizontal displacement is the control; vertically it
  carries the constant normal stress (``pressure``, the initial confining value,
  shared by the platen's nodes as a rigid platen would) or, with
  ``constant_volume``, it is held (no vertical displacement: no volume change);
* sides: tied to the box, horizontal increment du_x = du_top * y / y_c, y_c the
  current height of the wall's top corner (the walls turn about their bottom
  hinges and end at the top platen: one value at the corners), vertical
  displacement free (smooth walls).

These are the boundary conditions of a simple-shear apparatus with rotating
walls: every boundary follows the homogeneous simple shear u_x = gamma y, so a
single element deforms exactly like the periodic RVE of the pure-DEM reference
(gamma controlled, exx = 0, syy held or eyy = 0), and a mesh shows where the
specimen departs from uniform shear.

Control (per half cycle): stress-controlled, the top moves in steps of
``shear_per_step`` x H until the mean shear stress on the top (horizontal force
/ width) reaches +amplitude, then back until -amplitude, for ``cycles`` cycles;
a step that would overshoot the amplitude by more than ``tolerance`` x amplitude
is ended early at the secant estimate of the turning point.  Constant volume:
strain-controlled, gamma = u_top / H reverses at +-amplitude exactly.
Liquefaction: the mean p of the Gauss points below ``liquefaction_ratio`` x its
initial value.  Tension positive; shear stress and strain positive for the top
moving in +x.
"""
from dataclasses import dataclass

import numpy as np

from coupling.conditions import Dirichlet, Platen, Pressure
from coupling.specimen import RectangleSpecimen, rectangle_edges


@dataclass
class SimpleShearSpecimen(RectangleSpecimen):
    width: float = 0.15
    nx: int = 15
    ny: int = 10
    amplitude: float = 3.0e4       # Pa (shear stress), or a shear strain with constant_volume
    cycles: int = 2
    shear_per_step: float = 1e-3   # shear strain increment of a full load step
    constant_volume: bool = False
    tolerance: float = 0.02        # allowed overshoot of the stress amplitude, relative
    liquefaction_ratio: float = 0.05
    fixed_steps = False

    def __post_init__(self):
        self.direction, self.reversals = 1.0, 0
        self.tau_start = 0.0
        self.p0, self.liquefied_at = None, None

    def boundaries(self):
        edges = rectangle_edges(self.width, self.height)
        tol = 1e-9 * max(self.width, self.height)
        corner = lambda x, left: np.isclose(x[1], self.height, atol=tol) & np.isclose(  # noqa: E731
            x[0], 0.0 if left else self.width, atol=tol)
        return {"bottom": edges["bottom"], "top": edges["top"],
                "sides": (edges["left"], edges["right"]),
                "point:top_left": lambda x: corner(x, True), "point:top_right": lambda x: corner(x, False)}

    def dirichlet(self):
        h = self.height
        self._corners = (h, h)  # current heights (m) of the top corners: the walls' lengths up to the top platen
        # the walls turn about their bottom hinges: a side node at height y moves y / (its wall's top corner's
        # height) x the top's increment, so the corners move with the top, one value (the walls straight) as
        # the top settles or dilates
        bcs = [Dirichlet("bottom", 0, 0.0), Dirichlet("bottom", 1, 0.0),
               Dirichlet("sides", 0, self.shear_per_step * h, profile=self._wall_profile),
               Dirichlet("top", 0, self.shear_per_step * h)]
        if self.constant_volume:
            bcs.append(Dirichlet("top", 1, 0.0))
        self._driven = bcs[2:4]
        return bcs

    def loads(self):
        return [] if self.constant_volume else [Pressure("top", self.pressure)]

    def platens(self):
        return [] if self.constant_volume else [Platen("top", 1)]

    # -- measurements ----------------------------------------------------
    def response(self, solver):
        """Shear strain (top displacement / H), top stresses from the platen force, mean p of the RVEs (weighted
        by the Gauss points' current volumes)."""
        w = self.width  # the top keeps its width in simple shear
        ux = solver.boundary_mean("top", 0) - self.width / 2
        uy = solver.boundary_mean("top", 1) - self.height
        s = solver.stress_conv
        p = solver.gauss_mean(-(s[:, 0] + s[:, 1]) / 2)
        return dict(shear_strain=ux / self.height, vertical_strain=uy / self.height,
                    shear_stress=solver.boundary_force("top", 0) / w, normal_stress=solver.boundary_force("top", 1) / w,
                    p=p)

    # -- control -----------------------------------------------------------
    def _set_direction(self):
        for bc in self._driven:
            bc.per_step = self.direction * self.shear_per_step * self.height

    def _wall_profile(self, x):
        """The side walls' share of the top's horizontal increment at the (current) points x: y / the height of
        the top corner of the wall they lie on (left or right of the specimen's middle)."""
        left, right = self._corners
        return x[1] / np.where(x[0] < self.width / 2, left, right)

    def control(self, solver):
        self._corners = (solver.boundary_mean("point:top_left", 1), solver.boundary_mean("point:top_right", 1))
        self._set_direction()
        if self.constant_volume:  # end the step exactly on the strain amplitude
            gamma = self._gamma
            left = (self.amplitude - self.direction * gamma) / self.shear_per_step
            return (min(1.0, left) if left > 1e-9 else 1.0), None
        self.tau_start = self._tau
        return 1.0, self._turning

    def _turning(self, solver, reached):
        """Secant estimate of the fraction at which the shear stress reaches the amplitude, if overshot."""
        tau = solver.boundary_force("top", 0) / self.width
        over = self.direction * tau - self.amplitude
        if over <= self.tolerance * self.amplitude:
            return None
        rise = self.direction * (tau - self.tau_start)
        if rise <= 0:
            return None
        return reached * (self.amplitude - self.direction * self.tau_start) / rise

    def accepted(self, solver, row, acc_dev):
        self._gamma, self._tau = row["shear_strain"], row["shear_stress"]
        if self.p0 is None:
            self.p0 = row["p"]
        if row["step"] > 0:
            if self.constant_volume:
                turned = self.direction * row["shear_strain"] >= self.amplitude - 1e-9 * self.shear_per_step
            else:
                turned = self.direction * row["shear_stress"] >= (1 - self.tolerance) * self.amplitude
            if turned:
                self.direction, self.reversals = -self.direction, self.reversals + 1
        if self.liquefied_at is None and row["p"] < self.liquefaction_ratio * self.p0:
            self.liquefied_at = row["step"]
        row.update(direction=self.direction, reversals=self.reversals, cycle=self.reversals / 2,
                   liquefied=int(self.liquefied_at is not None))

    def restore(self, rows, acc_dev):
        self.p0 = rows[0]["p"]
        last = rows[-1]
        self.direction, self.reversals = float(last["direction"]), int(last["reversals"])
        self._gamma, self._tau = last["shear_strain"], last["shear_stress"]
        liq = [r["step"] for r in rows if r.get("liquefied")]
        self.liquefied_at = liq[0] if liq else None

    def finished(self, k, steps):
        return self.reversals >= 2 * self.cycles or k >= steps

    def progress(self, k, steps):
        return max(self.reversals / (2 * self.cycles), k / steps)

    def highlights(self, rows):
        """Cycles run, the mean stress p's lowest and last value, and liquefaction."""
        from coupling.specimen import extremes
        last = rows[-1]
        return [f"{last['cycle']:.1f} cycles, " + extremes(rows, lambda r: r["p"] / 1e3, lambda r: r["step"],
                                                           "p (kPa)", "step", "%.1f", "%d", largest=False),
                f"liquefied at step {self.liquefied_at}" if self.liquefied_at is not None else "no liquefaction"]

    def summary(self, row):
        return (f"gamma {row['shear_strain']:+.5f}, tau {row['shear_stress'] / 1e3:+.2f} kPa, sigma_n "
                f"{row['normal_stress'] / 1e3:.2f} kPa, p {row['p'] / 1e3:.2f} kPa, cycle {row['cycle']:.1f}"
                + (f", liquefied since step {self.liquefied_at}" if self.liquefied_at is not None else ""))

    def micro_points(self, xy, deviatoric, void_ratio):
        """The Gauss point nearest the specimen's centre (the paper's N 390)."""
        centre = xy.mean(axis=0)
        return {"middle": int(np.argmin(np.sum((xy - centre) ** 2, axis=1)))}
