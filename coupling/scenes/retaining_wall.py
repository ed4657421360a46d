"""The smooth rigid retaining wall (the original authors' ``retainingSmooth.py``): earth pressure against the
wall's displacement, active and passive.

A backfill of B x H = 0.4 x 0.2 m (x from 0 to B, y from 0 up to the surface at H); the wall is the right side
above the base (x = B, y >= H - wall_height; 0.17 m); the base below it, the left side and the bottom are fixed;
the wall is smooth (ux prescribed, uy free) and moved ``wall_per_step`` each step, away from the soil (+x,
active) or towards it (-x, passive); the surcharge (Pa, compression positive) on the surface as a follower
pressure; no gravity, as in the authors' scene.  The RVEs are prepared at the surcharge, so the initial
isotropic state is in equilibrium with it (earth-pressure coefficient 1 at rest).  The mesh: NX x NY
eight-node serendipity quadrilaterals with 2 x 2 Gauss points (the authors' elements), its rows graded so that
one lies at the wall's foot.

Response: the wall's displacement (m, positive away from the soil), its ratio to the wall height, the mean
earth pressure on the wall (Pa, compression positive: the backfill's horizontal traction on the wall over its
current length, :meth:`coupling.current_configuration.Measures.boundary_traction`) and the coefficient K = earth
pressure / surcharge.  (The smooth wall carries no shear: its vertical dofs are free.)  Rankine (weightless backfill with a uniform surcharge):
K_a = (1 - sin phi) / (1 + sin phi), K_p = 1 / K_a (:func:`coupling.comparisons.retaining_wall.rankine`).
"""
from dataclasses import dataclass, field

import numpy as np

from coupling.conditions import Dirichlet, Pressure
from coupling.specimen import Specimen, rectangle_mesh


MODES = ("active", "passive")


def graded_rows(y, height, base_height, ny):
    """Node heights y (m) of a uniform row spacing remapped so that a row lies at ``base_height``: ``nb`` rows
    below it (nb = ny base_height / height, rounded, at least 1) and ny - nb above."""
    nb = min(max(1, int(round(ny * base_height / height))), ny - 1)
    s = y / height * ny  # row index, fractional between rows
    return np.where(s <= nb, s / nb * base_height, base_height + (s - nb) / (ny - nb) * (height - base_height))


@dataclass
class RetainingWallSpecimen(Specimen):
    width: float = 0.4
    height: float = 0.2
    wall_height: float = 0.17
    nx: int = 40
    ny: int = 20
    surcharge: float = 2.0e4
    wall_per_step: float = 1.7e-4   # m, magnitude
    mode: str = "active"
    element = ("S", 2)
    qdegree = 2
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def base_height(self):
        return self.height - self.wall_height

    def mesh(self, comm):
        if "mesh" not in self._cache:
            msh = rectangle_mesh(comm, self.width, self.height, self.nx, self.ny, self.geometry_degree)
            x = msh.geometry.x
            x[:, 1] = graded_rows(x[:, 1], self.height, self.base_height, self.ny)
            self._cache["mesh"] = msh
        return self._cache["mesh"]

    @property
    def mesh_label(self):
        return f"{self.nx} x {self.ny} eight-node"

    def boundaries(self):
        w, h, yb = self.width, self.height, self.base_height
        tol = 1e-9 * w
        return {"left": lambda x: np.isclose(x[0], 0.0, atol=tol), "bottom": lambda x: np.isclose(x[1], 0.0, atol=tol),
                "surface": lambda x: np.isclose(x[1], h, atol=tol),
                # the facets of the right side below the wall's foot (their vertices up to it) and above it: every
                # facet in one; the foot's node is in both, and the wall's condition (listed last) moves it
                "base": lambda x: np.isclose(x[0], w, atol=tol) & (x[1] < yb + tol),
                "wall": lambda x: np.isclose(x[0], w, atol=tol) & (x[1] > yb - tol)}

    def dirichlet(self):
        sign = 1.0 if self.mode == "active" else -1.0
        return [Dirichlet("left", 0, 0.0), Dirichlet("left", 1, 0.0), Dirichlet("bottom", 0, 0.0),
                Dirichlet("bottom", 1, 0.0), Dirichlet("base", 0, 0.0), Dirichlet("base", 1, 0.0),
                Dirichlet("wall", 0, sign * self.wall_per_step)]

    def loads(self):
        return [Pressure("surface", self.surcharge)]

    def response(self, solver):
        """Wall displacement (m, away from the soil positive), earth pressure (Pa) and K of the converged
        state."""
        disp = solver.boundary_mean("wall", 0) - self.width
        length = solver.boundary_length("wall")
        # the traction of the backfill on the wall (its cells' residual on the wall's dofs): the cell below the foot,
        # between the fixed base and the moving foot, pushes on the foot's node too, but not on the wall
        pressure = -solver.boundary_traction("wall", 0) / length
        return dict(wall_displacement=disp, displacement_ratio=disp / self.wall_height, earth_pressure=pressure,
                    earth_pressure_coefficient=pressure / self.surcharge, wall_length=length)

    def highlights(self, rows):
        """K's extreme (lowest active, highest passive) and last value against the wall's displacement ratio."""
        from coupling.specimen import extremes
        return [extremes(rows, lambda r: r["earth_pressure_coefficient"], lambda r: 100 * r["displacement_ratio"],
                         f"K ({self.mode})", "wall displacement / height", "%.3f", "%.2f %%",
                         largest=self.mode == "passive")]

    def summary(self, row):
        return (f"wall displacement {1000 * row['wall_displacement']:+.2f} mm, earth pressure "
                f"{row['earth_pressure'] / 1e3:.1f} kPa (K = {row['earth_pressure_coefficient']:.3f})")
