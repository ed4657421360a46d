"""Write Gmsh files for tests/test_footing.py: ``mesh_files_make.py KIND PATH``.

KIND: ``footing`` (the footing half-domain with its physical groups, coarse), ``inverted`` (the same with one
triangle's nodes reversed), ``cubic`` (the same with 10-node triangles), ``linear`` (with 3-node triangles).
"""
import sys

import gmsh

from coupling.scenes.footing import footing_model

kind, path = sys.argv[1], sys.argv[2]
gmsh.initialize()
gmsh.option.setNumber("General.Terminal", 0)
footing_model(gmsh, 0.05, 0.6, 0.4, 0.05, 0.3)
if kind == "cubic":
    gmsh.model.mesh.setOrder(3)
if kind == "linear":
    gmsh.model.mesh.setOrder(1)
gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
gmsh.write(path)
gmsh.finalize()
if kind == "inverted":  # reverse the corner order of the first six-node triangle (element type 9)
    lines = open(path).read().split("\n")
    i = next(k for k, l in enumerate(lines) if l.startswith("2 ") and len(l.split()) == 4 and l.split()[2] == "9")
    first = lines[i + 1].split()
    tag, n = first[0], first[1:]
    n = [n[0], n[2], n[1], n[5], n[4], n[3]]  # corners 0 2 1, mid-edge nodes to match
    lines[i + 1] = " ".join([tag] + n)
    open(path, "w").write("\n".join(lines))
