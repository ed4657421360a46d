"""The rigid strip footing (the original authors' ``footing.py``): bearing pressure against settlement.

A half-domain (symmetry at x = 0) of L x H = 0.6 x 0.4 m, y from -H up to the ground surface at 0; a rough
rigid footing of half-width B = 0.05 m on the surface (x <= B: ux = 0, uy pushed down by
``settlement_per_step`` each load step); the surcharge (Pa, compression positive) on the rest of the surface
as a follower pressure; the far side ux = 0; the bottom fixed.  No gravity, as in the authors' scene; the
RVEs are prepared at the surcharge, so the initial isotropic state is in equilibrium with it.  The mesh: six-node
triangles (P2, three Gauss points each) made by gmsh from parameters, refined towards the footing, or a
``.msh`` file with the physical groups ``bottom``, ``right``, ``surface``, ``footing`` and ``left``.

Response: settlement (m, positive down), its ratio to B, and the bearing pressure (Pa, compression positive):
the footing's vertical reaction over its current width.  :func:`coupling.comparisons.footing.prandtl_bearing` is weightless-soil theory
for the check: q_ult = q N_q, N_q = exp(pi tan phi) tan^2(pi/4 + phi/2).
"""
from dataclasses import dataclass, field

from coupling.conditions import Dirichlet, Pressure
from coupling.specimen import Specimen


FACES = ("bottom", "right", "surface", "footing", "left")


def footing_model(gmsh, half_width, length, depth, size_footing, size_far):
    """Build the half-domain in the gmsh model (rank 0): six-node triangles, physical groups FACES + soil."""
    geo = gmsh.model.geo
    pts = [geo.addPoint(0, -depth, 0), geo.addPoint(length, -depth, 0), geo.addPoint(length, 0, 0),
           geo.addPoint(half_width, 0, 0), geo.addPoint(0, 0, 0)]
    lines = [geo.addLine(pts[i], pts[(i + 1) % 5]) for i in range(5)]  # bottom, right, surface, footing, left
    surface = geo.addPlaneSurface([geo.addCurveLoop(lines)])
    geo.synchronize()
    for name, line in zip(FACES, lines):
        gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, [line]), name)
    gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, [surface]), "soil")
    dist = gmsh.model.mesh.field.add("Distance")
    gmsh.model.mesh.field.setNumbers(dist, "CurvesList", [lines[3]])
    gmsh.model.mesh.field.setNumber(dist, "NumPointsPerCurve", 50)
    grade = gmsh.model.mesh.field.add("Threshold")
    gmsh.model.mesh.field.setNumber(grade, "InField", dist)
    gmsh.model.mesh.field.setNumber(grade, "SizeMin", size_footing)
    gmsh.model.mesh.field.setNumber(grade, "SizeMax", size_far)
    gmsh.model.mesh.field.setNumber(grade, "DistMin", half_width)
    gmsh.model.mesh.field.setNumber(grade, "DistMax", 0.6 * length)
    gmsh.model.mesh.field.setAsBackgroundMesh(grade)
    for opt in ("Mesh.MeshSizeExtendFromBoundary", "Mesh.MeshSizeFromPoints", "Mesh.MeshSizeFromCurvature"):
        gmsh.option.setNumber(opt, 0)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(2)


@dataclass
class FootingSpecimen(Specimen):
    half_width: float = 0.05
    length: float = 0.6
    depth: float = 0.4
    surcharge: float = 2.0e4
    settlement_per_step: float = 2.5e-4
    size_footing: float = 0.025   # m, element size at the footing
    size_far: float = 0.15        # m, far from it
    mesh_file: str = None
    element = ("CG", 2)
    qdegree = 2
    _cache: dict = field(default_factory=dict, repr=False)

    def mesh(self, comm):
        """The mesh (built or read once; MeshError from :mod:`coupling.io.mesh_files` if it cannot be used)."""
        if "mesh" not in self._cache:
            from coupling.io import mesh_files
            if self.mesh_file:
                msh, faces = mesh_files.read_msh(self.mesh_file, comm, 2, FACES, self.geometry_degree)
            else:
                import gmsh
                gmsh.initialize()
                try:
                    gmsh.option.setNumber("General.Terminal", 0)
                    if comm.rank == 0:
                        footing_model(gmsh, self.half_width, self.length, self.depth, self.size_footing,
                                      self.size_far)
                    msh, faces = mesh_files.model_mesh(gmsh, comm, 2, FACES, self.geometry_degree)
                finally:
                    gmsh.finalize()
            self._cache.update(mesh=msh, faces=faces)
        return self._cache["mesh"]

    def boundaries(self):
        return dict(self._cache["faces"])

    @property
    def mesh_label(self):
        """How many cells, for the progress log (once the mesh is made)."""
        msh = self._cache.get("mesh")
        if msh is None:
            return None
        n = msh.comm.allreduce(msh.topology.index_map(2).size_local)
        return f"{n} six-node triangle" if msh.geometry.cmap.degree == 2 else f"{n} triangle"

    def dirichlet(self):
        return [Dirichlet("left", 0, 0.0), Dirichlet("right", 0, 0.0), Dirichlet("bottom", 0, 0.0),
                Dirichlet("bottom", 1, 0.0), Dirichlet("footing", 0, 0.0),
                Dirichlet("footing", 1, -self.settlement_per_step)]

    def loads(self):
        return [Pressure("surface", self.surcharge)]

    def response(self, solver):
        """Settlement (m, down positive) and bearing pressure (Pa) of the converged state."""
        settlement = -solver.boundary_mean("footing", 1)
        width = solver.boundary_length("footing")
        # the residual (internal minus external force) at the footing's nodes: its edge node, shared with the
        # surface, carries a share of the surcharge, which the internal force alone would count as bearing
        bearing = -solver.boundary_reaction("footing", 1) / width
        return dict(settlement=settlement, settlement_ratio=settlement / self.half_width, bearing_pressure=bearing,
                    bearing_ratio=bearing / self.surcharge, footing_width=width,
                    horizontal_force=solver.boundary_force("footing", 0))

    def highlights(self, rows):
        """The bearing pressure's peak and last value against the settlement."""
        from coupling.specimen import extremes
        return [extremes(rows, lambda r: r["bearing_pressure"] / 1e3, lambda r: 1000 * r["settlement"],
                         "bearing pressure (kPa)", "settlement (mm)", "%.1f", "%.2f")]

    def summary(self, row):
        return (f"settlement {1000 * row['settlement']:.2f} mm, "
                f"bearing pressure {row['bearing_pressure'] / 1e3:.1f} kPa "
                f"({row['bearing_ratio']:.2f} x the surcharge)")
