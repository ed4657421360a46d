"""The scenes' boundaries and conditions: every exterior facet of every mesh a demo builds belongs to exactly one
named boundary; the simple-shear box's walls and top prescribe one value at the top corners; the response's
means are weighted by the Gauss points' volumes."""
import importlib.util
import json

import numpy as np
import pytest

from conftest import ROOT, run_py


def demo_module(name):
    """A demo's module (its QUICK and PAPER tables), loaded without running it."""
    spec = importlib.util.spec_from_file_location(f"demo_{name}", ROOT / "demos" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def scene_specimens():
    """(label, specimen) for the meshes the demos build: quick defaults, --paper, single elements and the meshes
    the tests run (their sizes from the demos' own QUICK and PAPER tables)."""
    from coupling.scenes.biaxial import BiaxialSpecimen
    from coupling.scenes.cavity import CavitySpecimen
    from coupling.scenes.footing import FootingSpecimen
    from coupling.scenes.retaining_wall import RetainingWallSpecimen
    from coupling.scenes.simple_shear import SimpleShearSpecimen
    from coupling.scenes.triaxial import TriaxialSpecimen
    from coupling.scenes.undrained import SaturatedBiaxialSpecimen
    out = []
    for name, make, extra in (("biaxial", BiaxialSpecimen, [[1, 1], [1, 2]]),
                              ("undrained_biaxial", SaturatedBiaxialSpecimen, [[1, 1]]),
                              ("cyclic_simple_shear", SimpleShearSpecimen, [[1, 1]]),
                              ("retaining_wall", RetainingWallSpecimen, [[4, 2], [2, 2]]),
                              ("cavity_inflation", CavitySpecimen, [[1, 1]])):
        demo = demo_module(name)
        for label, mesh in [("quick", demo.QUICK["mesh"]), ("paper", demo.PAPER.get("mesh", demo.QUICK["mesh"]))] + [
                ("test", m) for m in extra]:
            keys = ("nr", "nt") if name == "cavity_inflation" else ("nx", "ny")
            out.append((f"{name} {label} {mesh}", make(**dict(zip(keys, mesh)))))
    tri = demo_module("triaxial")
    for label, mesh, element in (("quick", tri.QUICK["mesh"], ("CG", 1)), ("paper", tri.PAPER["mesh"], ("S", 2)),
                                 ("single element", [1, 1, 1], ("CG", 1))):
        out.append((f"triaxial {label} {mesh}", TriaxialSpecimen(nx=mesh[0], ny=mesh[1], nz=mesh[2], element=element)))
    footing = demo_module("footing")
    for label, sizes in (("quick", footing.QUICK_SIZES), ("paper", footing.PAPER_SIZES)):
        out.append((f"footing {label} {sizes}", FootingSpecimen(size_footing=sizes[0], size_far=sizes[1])))
    return out


def test_every_exterior_facet_of_every_demo_mesh_is_in_exactly_one_named_boundary():
    """A facet in no boundary is free (the retaining wall's base had none on the quick and test meshes, so the
    soil below the wall was free); one in two gets both conditions."""
    from dolfinx import mesh as dmesh
    from mpi4py import MPI
    from coupling.conditions import Boundaries
    failures = []
    for label, spec in scene_specimens():
        msh = spec.mesh(MPI.COMM_WORLD)
        markers = spec.boundaries()
        boundaries = Boundaries(msh, markers)
        fdim = msh.topology.dim - 1
        msh.topology.create_connectivity(fdim, msh.topology.dim)
        exterior = dmesh.exterior_facet_indices(msh.topology)
        count = np.zeros(msh.topology.index_map(fdim).size_local + msh.topology.index_map(fdim).num_ghosts, int)
        named = [n for n in markers if not n.startswith("point:")]
        for name in named:
            count[boundaries.facets[name]] += 1
            if len(boundaries.facets[name]) == 0:
                failures.append(f"{label}: boundary {name} has no facet")
        bad = exterior[count[exterior] != 1]
        if len(bad):
            failures.append(f"{label}: {len(bad)} of {len(exterior)} exterior facets in "
                            f"{sorted(set(count[bad].tolist()))} named boundaries")
        interior = np.setdiff1d(np.arange(len(count)), exterior)
        if count[interior].any():
            failures.append(f"{label}: interior facets named")
    assert not failures, "\n".join(failures)


def test_simple_shear_walls_and_top_prescribe_one_value_at_the_top_corners():
    """Under a top pressure the unstressed elastic double settles by 0.74 %: the sides' share of the top's
    increment at the top corners is then 1 (it was y / H, 0.9926, against the top's own) on 1 and 2 ranks, and
    the walls stay straight to the second order of a step (within 0.25 % of the top's displacement after five
    steps; with the old profile 0.5 %)."""
    for ranks in (0, 2):
        out = run_py(ROOT / "tests" / "simple_shear_check.py", mpi=ranks, timeout=300)
        r = json.loads([line for line in out.splitlines() if line.startswith("RESULT ")][-1][7:])
        assert min(r["settlement"]) > 5e-3, r["settlement"]
        assert max(r["corner_profile"]) < 1e-12, r["corner_profile"]
        assert max(r["corner_gaps"]) < 1e-9, r["corner_gaps"]
        assert max(r["wall_gaps"]) < 2.5e-3, r["wall_gaps"]


@pytest.mark.parametrize("grading", [None, 1.6])
def test_response_means_are_weighted_by_the_gauss_points_volumes(grading):
    """On the cavity's graded quarter annulus (rings finer towards the cavity): the mean of x^2 over the Gauss
    points against the closed form (r_out^2 + r_in^2) / 4 of the area mean; the unweighted mean over-weights
    the fine rings by far more than the tolerance."""
    from mpi4py import MPI
    from coupling.scenes.cavity import CavitySpecimen
    from coupling.farms.elastic import ElasticFarm
    from coupling.solver import MultiscaleSolver
    spec = CavitySpecimen(nr=6, nt=4, grading=grading)
    solver = MultiscaleSolver(spec.mesh(MPI.COMM_WORLD), spec.boundaries(), lambda gps: ElasticFarm(gps),
                              spec.dirichlet(), spec.loads(), element=spec.element, qdegree=spec.qdegree,
                              log=lambda *a, **k: None)
    x2 = solver.q.coordinates()[:, 0] ** 2
    exact = (spec.r_out ** 2 + spec.r_in ** 2) / 4
    weighted, plain = solver.gauss_mean(x2), float(np.mean(x2))
    solver.close()
    assert abs(weighted / exact - 1) < 1e-3, (weighted, exact)
    assert abs(plain / exact - 1) > 0.1, (plain, exact)
