"""Biaxial compression of a dense sand specimen with a weak inclusion: where the shear band starts.

A W x H = 50 x 100 mm specimen between smooth rigid platens under 100 kPa on its sides, as in the biaxial demo,
but meshed by gmsh with an off-centre circular zone whose Gauss points hold loose RVEs; the rest is dense.  A
uniform specimen localises where round-off puts the band (which differs between MPI partitions); here the
band starts at the imperfection, as in experiments, so runs on any number of ranks and workers give the same
band.  Written with the public API only (coupling.api): the steps below are the whole method.

Usage: scripts/py demos/weak_inclusion.py [--mesh N] [--steps K] [--out DIR] [--workers W] [--overwrite]
[--no-micro]
(``--mesh N``: N elements across the width; the quick default N = 4, 106 triangles, 40 steps to 5 % axial strain).
"""
import argparse

import numpy as np
from mpi4py import MPI

from coupling.api import Farm, Outputs, RVEs, solve
from coupling.scenes.biaxial import BiaxialSpecimen
from coupling.io.mesh_files import model_mesh
from coupling.newton import NewtonOptions

WIDTH, HEIGHT = 0.05, 0.10                   # m
INCLUSION = dict(x=0.018, y=0.040, r=0.007)  # m: off-centre, low on the left
EDGES = ("bottom", "right", "top", "left")


# 1. The mesh: six-node triangles from gmsh, the specimen's edges and the inclusion as physical groups.
def specimen_model(gmsh, size):
    """The specimen in the gmsh model (rank 0): its edges and two surfaces, "inclusion" and "matrix"; element
    size ``size`` (m), half of it on the inclusion's edge."""
    occ = gmsh.model.occ
    box = occ.addRectangle(0, 0, 0, WIDTH, HEIGHT)
    disc = occ.addDisk(INCLUSION["x"], INCLUSION["y"], 0, INCLUSION["r"], INCLUSION["r"])
    occ.fragment([(2, box)], [(2, disc)])
    occ.synchronize()
    surfaces = [tag for _, tag in gmsh.model.getEntities(2)]
    area = np.pi * INCLUSION["r"] ** 2
    inside = [s for s in surfaces if abs(gmsh.model.occ.getMass(2, s) - area) < 1e-6 * area]
    for name, tags in (("inclusion", inside), ("matrix", [s for s in surfaces if s not in inside])):
        gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, tags), name)
    for name in EDGES:  # the specimen's edges, found by where their middles lie
        lines = [tag for _, tag in gmsh.model.getEntities(1) if on_edge(name, gmsh.model.occ.getCenterOfMass(1, tag))]
        gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, lines), name)
    rim = [tag for _, tag in gmsh.model.getBoundary([(2, s) for s in inside], oriented=False)]
    field = gmsh.model.mesh.field
    dist = field.add("Distance")
    field.setNumbers(dist, "CurvesList", rim)
    grade = field.add("Threshold")  # size / 2 on the rim, growing to size beyond a radius of it
    for key, value in (("InField", dist), ("SizeMin", size / 2), ("SizeMax", size), ("DistMin", 0.0),
                       ("DistMax", INCLUSION["r"])):
        field.setNumber(grade, key, value)
    field.setAsBackgroundMesh(grade)
    for option in ("Mesh.MeshSizeExtendFromBoundary", "Mesh.MeshSizeFromPoints", "Mesh.MeshSizeFromCurvature"):
        gmsh.option.setNumber(option, 0)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(2)


def on_edge(name, point, tol=1e-9):
    x, y = point[0], point[1]
    return {"bottom": abs(y) < tol, "top": abs(y - HEIGHT) < tol, "left": abs(x) < tol,
            "right": abs(x - WIDTH) < tol}[name]


# 2. The problem: the biaxial specimen (platens, side pressure, response columns) on this mesh, with a region.
class WeakInclusionSpecimen(BiaxialSpecimen):
    element = ("CG", 2)   # six-node triangles, three Gauss points each
    qdegree = 2

    def __init__(self, size, **kw):
        super().__init__(width=WIDTH, height=HEIGHT, **kw)
        self.size, self._built = size, None

    def mesh(self, comm):
        if self._built is None:
            import gmsh
            gmsh.initialize()
            gmsh.option.setNumber("General.Terminal", 0)
            if comm.rank == 0:
                specimen_model(gmsh, self.size)
            self._built = model_mesh(gmsh, comm, 2, EDGES, degree=2, regions=True)
            gmsh.finalize()
        return self._built[0]

    @property
    def mesh_label(self):
        return f"{self._built[0].comm.allreduce(self._built[0].topology.index_map(2).size_local)} six-node triangle"

    def boundaries(self):  # the edges, and the bottom-left corner, held horizontally (no rigid motion)
        tol = 1e-9 * WIDTH
        return dict(self._built[1], **{"point:bottom_centre": lambda x: np.isclose(x[1], 0.0, atol=tol)
                                       & np.isclose(x[0], 0.0, atol=tol)})

    def regions(self):
        msh, _, zones = self._built
        return {name: msh.topology.original_cell_index[cells] for name, cells in zones.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", type=int, default=4, help="elements across the width (half their size on the inclusion's edge)")
    ap.add_argument("--steps", type=int, default=40, help="load steps of 0.125 %% axial strain")
    ap.add_argument("--out", default="out/weak_inclusion", help="output folder")
    ap.add_argument("--workers", type=int, default=None, help="YADE processes per MPI rank")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    ap.add_argument("--no-micro", dest="micro", action="store_false", help="skip the micro output and pictures")
    args = ap.parse_args(argv)
    for name, value, low in (("--mesh", args.mesh, 2), ("--steps", args.steps, 1)):
        if value < low:
            ap.error(f"{name} must be at least {low}, got {value}")

    # 3. The RVEs: dense 100-disc packings everywhere, loose ones (the same discs, friction on while they were
    #    compacted) in the inclusion; prepared once at the confining pressure and kept in the cache.
    rves = RVEs(particles=100, pressure=1e5, regions={"inclusion": RVEs(particles=100, pressure=1e5, loose=True)})

    # 4. Run: 0.125 % axial strain per load step, the persistent YADE workers, the Newton loop at the small RVEs'
    #    stress noise; outputs (response.csv, fields.xdmf for ParaView, micro output) in --out.
    specimen = WeakInclusionSpecimen(WIDTH / args.mesh, strain_per_step=1.25e-3, pressure=1e5)
    specimen.mesh(MPI.COMM_WORLD)  # (made once, here: the run's first line names its cells)
    solve(specimen, args.steps, rves=rves, farm=Farm(workers=args.workers, dem_strain_rate=3e-5),
          newton=NewtonOptions(rtol=2e-2), outputs=Outputs(folder=args.out, overwrite=args.overwrite, micro=args.micro),
          title="biaxial compression with a weak inclusion")
    # 5. The band: OUT/fields.xdmf, colour by deviatoric_strain (the last step); OUT/render/ has it as pictures.


if __name__ == "__main__":
    main()
    MPI.COMM_WORLD.barrier()
